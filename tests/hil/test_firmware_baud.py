"""The firmware builds with the UART at the baud rates that are exact at 16 MHz (make
firmware-baud): the virtual UNO paces the line from the firmware's own UBRR0, so a frame
takes its real time at that rate, and the link must still work both ways."""

from __future__ import annotations

import pytest

from curlnav.protocol import Drive
from curlnav.sim.vuno import REPO_ROOT, FirmwareLink, VirtualUno, q15


@pytest.mark.parametrize("baud", [250000, 500000, 1000000])
def test_build_at_baud_answers_and_drives(harness, baud):
    elf = REPO_ROOT / "build" / f"firmware-baud{baud}" / "curlnav.elf"
    assert elf.is_file(), f"{elf} is missing: make firmware-baud"
    with VirtualUno(elf, seed=2) as uno:
        uno.step(20)
        link = FirmwareLink(uno)
        link.hello()
        link.send(Drive(q15(0.5), q15(-0.5), 300))
        link.step(50)
        pwm = uno.get("pwm")
        assert pwm["left_dir"] == "fwd" and pwm["right_dir"] == "rev"
        status = link.status()
        assert status.crc_errors == status.framing_errors == status.rx_overruns == 0
        # a DRIVE frame (13 COBS bytes + the delimiter, 11 bit times each in simavr) takes its time at
        # this rate: the frame-end timestamps of consecutive delimiters are that far apart
        first = uno.rx_delimiter_times().total
        link.send(Drive(q15(0.4), q15(-0.4), 300))
        link.send(Drive(q15(0.3), q15(-0.3), 300))
        link.step(20)
        d = uno.rx_delimiter_times(first)
        gap_cycles = d.cycles[-1] - d.cycles[-2]
        assert gap_cycles == pytest.approx(14 * 11 * 16e6 / baud, rel=0.02)
