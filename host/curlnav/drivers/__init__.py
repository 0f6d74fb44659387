"""Drivers for the robot's sensors: Hokuyo URG-04LX (SCIP 2.0), Bosch BNO055 (UART), DWM1001 (UART).

Each driver class takes a port (a device path, a pty path or any pyserial URL), a baud rate, a
timeout and an optional logger, and raises only `DriverError` subclasses. `clock` stamps its
readings; `timer` runs its deadlines and waits (the wall clock unless a test gives its own).
"""

from curlnav.drivers.errors import (
    ChecksumError,
    DeviceDisconnected,
    DeviceStatusError,
    DeviceTimeout,
    DriverError,
    ProtocolError,
)

__all__ = [
    "ChecksumError",
    "DeviceDisconnected",
    "DeviceStatusError",
    "DeviceTimeout",
    "DriverError",
    "ProtocolError",
]
