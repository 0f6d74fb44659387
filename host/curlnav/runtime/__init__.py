"""The robot runtime: configuration (config.py), the control cycle (cycle.py), the loop (loop.py),
the firmware's serial port (firmware_port.py), its request/reply use (request_link.py) and the
board's set-up at connect (firmware_setup.py)."""

from typing import TYPE_CHECKING

from curlnav.runtime.config import ConfigError, RuntimeConfig, load_config

if TYPE_CHECKING:
    from curlnav.runtime.cycle import ControlCycle, WheelCommand

__all__ = ["ConfigError", "ControlCycle", "RuntimeConfig", "WheelCommand", "load_config"]


def __getattr__(name: str):
    # The control cycle brings in the planners and their compiled kernels (numba, a second to
    # import): loaded when asked for, so the tools that only talk to the board (curlnav monitor,
    # doctor) start without them.
    if name in ("ControlCycle", "WheelCommand"):
        from curlnav.runtime import cycle

        return getattr(cycle, name)
    raise AttributeError(f"module 'curlnav.runtime' has no attribute {name!r}")
