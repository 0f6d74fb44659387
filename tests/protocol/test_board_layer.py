"""Static checks of what the firmware's layers may say: the board layer names registers, not
protocol values; SPEC.md's reply table names only the NACK errors the firmware sends."""

from __future__ import annotations

import re

from curlnav.sim.vuno import REPO_ROOT

SRC = REPO_ROOT / "firmware" / "src"


def test_board_layer_knows_no_protocol():
    for name in ("board_avr.c", "board_map.h", "board.h"):
        text = (SRC / name).read_text()
        assert not re.search(r"\bCNP_\w+", text), f"{name} uses a protocol name"
        assert "proto/" not in text, f"{name} includes the protocol"


def test_pwm_scale_is_derived_from_pwm_top():
    text = (SRC / "board_avr.c").read_text()
    assert "52363" not in text and "PWM_TOP" in text


def test_spec_lists_busy_only_where_the_firmware_sends_it():
    app = (SRC / "app.c").read_text()
    spec = (REPO_ROOT / "protocol" / "SPEC.md").read_text()
    rows = {m[1]: m[2] for m in re.finditer(r"^\| ([A-Z_, ]+) \| (.*) \|$", spec, re.M)}
    busy = {req for req, reply in rows.items() if "busy" in reply}
    assert busy == {"SAVE_CALIBRATION"}, busy
    # the one place the firmware answers busy is the SAVE_CALIBRATION case of on_frame
    sends = [m.start() for m in re.finditer(r"CNP_NACK_ERROR_BUSY", app)]
    assert len(sends) == 1
    case = app.rfind("case CNP_MSG_", 0, sends[0])
    assert app.startswith("case CNP_MSG_SAVE_CALIBRATION", case)


def test_ring_indices_are_published_after_a_compiler_barrier():
    """The data of a ring shared with an ISR is written (read) before its index is published:
    without a barrier the compiler may move the plain access past the volatile store."""
    for name, publish in (
        ("txq.c", "ring_head = head;"),
        ("board_avr.c", "rx_tail = (uint8_t)"),
    ):
        text = (SRC / name).read_text()
        at = text.index(publish)
        before = text[:at].rstrip().splitlines()[-1]
        assert "board_barrier();" in before, f"{name}: no barrier before '{publish}'"
    # the receive ISR is assembly: its byte is stored in the ring before the head is published
    text = (SRC / "board_avr.c").read_text()
    isr = text[text.index("ISR(USART_RX_vect, ISR_NAKED)") :]
    isr = isr[: isr.index("\n}\n")]
    store, publish = isr.index('"st   Z, r25'), isr.index('"sts  %[head], r24')
    assert store < publish, "board_avr.c: the RX ISR publishes rx_head before storing the byte"
