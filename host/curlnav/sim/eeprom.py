"""The virtual UNO's EEPROM image file: what the firmware keeps there, and how to tell one.

The ATmega328P has 1024 bytes of EEPROM. The firmware (firmware/src/settings.h) keeps three
records at its start, back to back, each `version | length | payload | CRC-16 LE` with the
protocol's CRC over version, length and payload: the reset counter (2 bytes), the CONFIG
payload and the four CALIBRATION payloads. It never writes beyond them, so the rest of the
image stays erased (0xFF). A file is taken for an image only when it has that size, that
erased tail and at least one record that checks (or is wholly erased): `curlnav vuno --eeprom`
writes the image back at exit, so anything else must never be written over.
"""

from __future__ import annotations

import os
from pathlib import Path

from curlnav.protocol.framing import crc16
from curlnav.protocol.messages import Calibration, Config

EEPROM_SIZE = 1024  # ATmega328P
SETTINGS_VERSION = 3  # firmware/src/settings.h (the records' layout below)
CALIB_BRANCHES = 4
# (name, offset, payload length), as settings.h lays them out
RECORDS: tuple[tuple[str, int, int], ...] = (("resets", 0, 2),)
RECORDS += (("config", RECORDS[-1][1] + 4 + RECORDS[-1][2], Config.LENGTH),)
RECORDS += (("calibration", RECORDS[-1][1] + 4 + RECORDS[-1][2], CALIB_BRANCHES * Calibration.LENGTH),)
IMAGE_END = RECORDS[-1][1] + 4 + RECORDS[-1][2]


class EepromImageError(ValueError):
    """The file is not an EEPROM image of the virtual UNO (the message says why)."""


def valid_records(image: bytes) -> list[str]:
    """The names of the records whose version, length and CRC hold."""
    good = []
    for name, at, length in RECORDS:
        rec = image[at : at + 4 + length]
        # any settings version: an image an older firmware saved is an image all the same
        if len(rec) < 4 + length or rec[0] in (0x00, 0xFF) or rec[1] != length:
            continue
        stored = rec[2 + length] | (rec[3 + length] << 8)
        if crc16(rec[: 2 + length]) == stored:
            good.append(name)
    return good


def check_image(image: bytes) -> list[str]:
    """The valid records of an image, or EepromImageError saying why it is not one."""
    if len(image) != EEPROM_SIZE:
        raise EepromImageError(f"{len(image)} bytes, not the {EEPROM_SIZE} of an EEPROM image")
    if any(b != 0xFF for b in image[IMAGE_END:]):
        raise EepromImageError(f"bytes beyond {IMAGE_END} are not erased (0xFF): not written by the firmware")
    good = valid_records(image)
    if not good and any(b != 0xFF for b in image[:IMAGE_END]):
        raise EepromImageError("no settings record with a valid CRC")
    return good


def check_image_file(path: str | os.PathLike) -> str:
    """Check a file given as `--eeprom FILE` before the harness may read it and write it back.

    A file that does not exist yet is fine (an erased EEPROM, saved there at exit) if its
    folder exists; an existing one must be an image (check_image). Returns a short description
    ("new", "erased", "records resets, config") or raises EepromImageError naming the problem."""
    p = Path(path)
    if p.is_dir():
        raise EepromImageError("is a folder, not an EEPROM image file")
    if not p.exists():
        folder = p.parent if str(p.parent) else Path(".")
        if not folder.is_dir():
            raise EepromImageError(f"folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            raise EepromImageError(f"cannot create it in {folder} (permission denied)")
        return "new"
    if not p.is_file():
        raise EepromImageError("is not a regular file")
    try:
        size = p.stat().st_size
        if size != EEPROM_SIZE:  # do not read a large file whole to find that out
            raise EepromImageError(f"{size} bytes, not the {EEPROM_SIZE} of an EEPROM image")
        image = p.read_bytes()
    except OSError as exc:
        raise EepromImageError(exc.strerror or str(exc)) from None
    if not os.access(p, os.W_OK):
        raise EepromImageError("permission denied (the image is written back at exit)")
    good = check_image(image)
    return f"records {', '.join(good)}" if good else "erased"


__all__ = [
    "EEPROM_SIZE",
    "EepromImageError",
    "IMAGE_END",
    "RECORDS",
    "check_image",
    "check_image_file",
    "valid_records",
]
