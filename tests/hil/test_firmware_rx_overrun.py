"""The UART receive ring overflowing at 1 Mbaud: a burst of GET_STATUS requests, each of which
takes longer to answer than its 8 bytes take to arrive, fills the firmware's 64-byte ring. The
lost bytes are counted in STATUS.rx_overruns (the receive interrupt's loss path), no byte is
half-stored into a frame that then passes its CRC, and after a resync delimiter the link works."""

from __future__ import annotations

from curlnav.protocol import Drive, GetStatus, Status, encode
from curlnav.sim.vuno import REPO_ROOT, FirmwareLink, VirtualUno, q15


def test_a_full_receive_ring_counts_its_losses_and_recovers(harness):
    elf = REPO_ROOT / "build" / "firmware-baud1000000" / "curlnav.elf"
    assert elf.is_file(), f"{elf} is missing: make firmware-baud"
    with VirtualUno(elf, seed=2) as uno:
        uno.step(20)
        link = FirmwareLink(uno)
        link.hello()
        assert link.status().rx_overruns == 0
        burst = 40
        uno.write(b"".join(encode(GetStatus(), 1000 + i) for i in range(burst)))
        replies = [f for f in link.step(60) if isinstance(f.message, Status)]
        uno.write(b"\x00")  # end whatever the losses left half-received
        link.step(2)
        status = link.status()
        # bytes were lost (the ring was full), and counted; the firmware answered only part
        assert status.rx_overruns > 0
        assert 0 < len(replies) < burst
        # nothing the losses spliced together passed as a command
        assert status.invalid_commands == 0
        link.send(Drive(q15(0.5), q15(0.5), 300))
        link.step(20)
        pwm = uno.get("pwm")
        assert pwm["left_dir"] == "fwd" and pwm["right_dir"] == "fwd"
        assert link.status().rx_overruns == status.rx_overruns
