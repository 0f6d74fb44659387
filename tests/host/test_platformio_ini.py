"""platformio.ini: the fuses decoded bit by bit as the ATmega328P datasheet defines them (section
"Memory Programming", fuse tables), checked against what the firmware and the board assume; and
the file stays the one a user with the PlatformIO registry runs (no paths of this machine)."""

from __future__ import annotations

import configparser
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
INI = ROOT / "platformio.ini"


@pytest.fixture(scope="module")
def ini() -> configparser.ConfigParser:
    cp = configparser.ConfigParser(interpolation=None, inline_comment_prefixes=(";",))
    cp.read(INI, encoding="utf-8")
    return cp


def bit(value: int, n: int) -> int:
    return (value >> n) & 1


def fuse(ini: configparser.ConfigParser, name: str, section: str = "board_fuses") -> int:
    raw = ini.get("env:uno", f"{section}.{name}")
    assert re.fullmatch(r"0x[0-9A-Fa-f]{2}", raw), f"{section}.{name} = {raw!r} is not one hex byte"
    return int(raw, 16)


def test_extended_fuse_sets_brown_out_at_4v3(ini):
    efuse = fuse(ini, "efuse")
    # BODLEVEL[2:0] in bits 2..0 (1 = unprogrammed): 111 off, 110 1.8 V, 101 2.7 V, 100 4.3 V
    levels = {0b111: "off", 0b110: "1.8 V", 0b101: "2.7 V", 0b100: "4.3 V"}
    assert levels.get(efuse & 0b111) == "4.3 V"
    assert efuse | 0b111 == 0xFF, "bits 7..3 are unused and read as 1"
    # burning the bootloader with pio must not bring back the stock UNO's 2.7 V
    assert fuse(ini, "efuse", "board_bootloader") == efuse


def test_high_fuse_keeps_optiboot_and_isp(ini):
    hfuse = fuse(ini, "hfuse")
    assert bit(hfuse, 7) == 1, "RSTDISBL programmed: the reset pin becomes I/O and ISP is lost"
    assert bit(hfuse, 6) == 1, "DWEN programmed: debugWIRE takes the reset pin"
    assert bit(hfuse, 5) == 0, "SPIEN must stay programmed, or the chip cannot be reprogrammed over ISP"
    assert bit(hfuse, 4) == 1, "WDTON programmed: the watchdog could never be set up by the firmware"
    # BOOTSZ[1:0] = 11: a 256-word (512-byte) boot section, optiboot's, which is why the
    # board's upload limit is 32768 - 512 = 32256 bytes; BOOTRST programmed: reset runs it
    boot_words = {0b11: 256, 0b10: 512, 0b01: 1024, 0b00: 2048}[(hfuse >> 1) & 0b11]
    assert 32768 - 2 * boot_words == 32256
    assert bit(hfuse, 0) == 0, "BOOTRST unprogrammed: reset would skip the bootloader (no upload over USB)"


def test_low_fuse_gives_the_16_mhz_crystal_clock(ini):
    lfuse = fuse(ini, "lfuse")
    assert bit(lfuse, 7) == 1, "CKDIV8 programmed: the clock would be 2 MHz, not F_CPU = 16 MHz"
    assert bit(lfuse, 6) == 1, "CKOUT programmed: the clock would drive PB0 = D8, the left motor's IN2"
    assert lfuse & 0x0F == 0x0F, "CKSEL[3:0] = 1111: low-power crystal oscillator, 8-16 MHz"
    assert (lfuse >> 4) & 0b11 == 0b11, "SUT[1:0] = 11: crystal, slowly rising power"


def test_native_environment_tests_the_hardware_free_sources(ini):
    native = ini["env:native"]
    assert native["platform"] == "native"
    assert native["test_framework"] == "unity"
    src_filter = native["build_src_filter"].split()
    assert "-<src/board_avr.c>" in src_filter and "-<src/main.c>" in src_filter
    assert "-fsanitize=address,undefined" in native["build_flags"].split()
    assert ini["platformio"]["test_dir"] == "tests"
    assert sorted(p.parent.name for p in (ROOT / "tests").glob("**/test_*/test_*.c"))


def test_no_paths_of_this_machine():
    text = INI.read_text(encoding="utf-8")
    for needle in ("shared/vendor", ".tools", "/work/", "/usr/", "/home/", "PLATFORMIO_CORE_DIR"):
        assert needle not in text, f"platformio.ini names {needle!r}: it must work with the registry as it is"
