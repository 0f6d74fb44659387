"""The EEPROM image check behind `curlnav vuno --eeprom`: records as firmware/src/settings.c
seals them (version, length, payload, CRC-16 LE), the tail erased."""

from __future__ import annotations

import pytest

from curlnav.protocol.framing import crc16
from curlnav.sim.eeprom import (
    EEPROM_SIZE,
    IMAGE_END,
    RECORDS,
    EepromImageError,
    check_image,
    check_image_file,
)


def _sealed(payload_len: int, payload: bytes) -> bytes:
    head = bytes([2, payload_len]) + payload
    crc = crc16(head)
    return head + bytes([crc & 0xFF, crc >> 8])


def _image(resets: int = 3) -> bytearray:
    image = bytearray(b"\xff" * EEPROM_SIZE)
    name, at, length = RECORDS[0]
    image[at : at + 4 + length] = _sealed(length, resets.to_bytes(2, "little"))
    return image


def test_layout_matches_the_firmware():
    import re
    from pathlib import Path

    from curlnav.protocol.messages import Calibration, Config
    from curlnav.sim.eeprom import SETTINGS_VERSION

    header = (Path(__file__).resolve().parents[2] / "firmware/src/settings.h").read_text()
    assert int(re.search(r"#define SETTINGS_VERSION (\d+)u", header).group(1)) == SETTINGS_VERSION
    # settings.h: resets at 0 (2 bytes), then CONFIG, then 4 x CALIBRATION, 4 bytes around each
    config_at = 6
    calib_at = config_at + 4 + Config.LENGTH
    assert [(n, a, size) for n, a, size in RECORDS] == [
        ("resets", 0, 2),
        ("config", config_at, Config.LENGTH),
        ("calibration", calib_at, 4 * Calibration.LENGTH),
    ]
    assert IMAGE_END == calib_at + 4 + 4 * Calibration.LENGTH


def test_images_that_are_recognised():
    assert check_image(bytes(_image())) == ["resets"]
    assert check_image(b"\xff" * EEPROM_SIZE) == []  # erased: nothing to lose


@pytest.mark.parametrize(
    "change, why",
    [
        (lambda im: im.__setitem__(4, im[4] ^ 1), "CRC"),  # one flipped bit in the CRC
        (lambda im: im.__setitem__(500, 0), "erased"),  # written where firmware never does
        (lambda im: im.extend(b"\xff"), "bytes"),  # a different size
        (lambda im: im.__delitem__(slice(0, 24)), "bytes"),
    ],
)
def test_images_that_are_not(change, why):
    image = _image()
    change(image)
    with pytest.raises(EepromImageError, match=why):
        check_image(bytes(image))


def test_files(tmp_path):
    assert check_image_file(tmp_path / "new.bin") == "new"
    good = tmp_path / "good.bin"
    good.write_bytes(bytes(_image()))
    assert check_image_file(good) == "records resets"
    (tmp_path / "empty").write_bytes(b"")
    for path, why in (
        (tmp_path, "folder"),
        (tmp_path / "empty", "0 bytes"),
        (tmp_path / "no" / "x.bin", "does not exist"),
    ):
        with pytest.raises(EepromImageError, match=why):
            check_image_file(path)
