"""The robot runtime: configuration (config.py), the control cycle (cycle.py), the loop (loop.py),
the firmware's serial port (firmware_port.py), its request/reply use (request_link.py) and the
board's set-up at connect (firmware_setup.py)."""

from curlnav.runtime.config import ConfigError, RuntimeConfig, load_config
from curlnav.runtime.cycle import ControlCycle, WheelCommand

__all__ = ["ConfigError", "ControlCycle", "RuntimeConfig", "WheelCommand", "load_config"]
