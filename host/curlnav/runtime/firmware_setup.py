"""Firmware set-up at connect: the configuration's settings and motor calibration onto the board."""

from __future__ import annotations

from curlnav.runtime.request_link import RequestLink


class FirmwareSetupError(RuntimeError):
    """The firmware refused the configured settings or calibration."""


def configure_firmware(link: RequestLink, ttl_ms: int, telemetry_period_ms: int, calibration=None) -> list[str]:
    """Give the board the configuration's settings (SET_CONFIG, keeping what the file does not
    set) and, when given, the motor calibration (SET_CALIBRATION per branch, read back), each
    only if the board does not hold it already. Returns what was changed, for the events."""
    from curlnav.calibration.fit import CalibrationError
    from curlnav.calibration.sweep import read_calibration, request, upload
    from curlnav.protocol import Ack, Config, GetConfig, SetConfig

    changed = []
    try:
        have = request(link, GetConfig(), Config)
        fields = {f.name: getattr(have, f.name) for f in SetConfig.FIELDS}
        want = dict(fields, telemetry_period_ms=telemetry_period_ms, default_ttl_ms=ttl_ms)
        if want != fields:
            request(link, SetConfig(**want), Ack)
            changed.append(f"settings (telemetry every {telemetry_period_ms} ms, TTL {ttl_ms} ms)")
        if calibration:
            held = [(c.branch, c.c0, c.c1, c.c2, c.c3, c.deadband_pwm) for c in read_calibration(link)]
            given = [(m.branch, m.c0, m.c1, m.c2, m.c3, m.deadband_pwm) for m in calibration]
            if held != given:
                upload(link, calibration, save=False)
                changed.append("motor calibration")
    except CalibrationError as exc:
        raise FirmwareSetupError(f"firmware set-up: {exc}") from None
    return changed
