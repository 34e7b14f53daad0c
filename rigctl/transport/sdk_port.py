"""``dynamixel_sdk.PortHandler`` for any pyserial URL, on the twin's virtual clock where there is one.

The SDK opens ``serial.Serial(port=...)`` directly, so pyserial URLs (``rigsim://``,
``socket://``, ``spy://``) do not work with it (REFERENCE.md §3).  :class:`URLPortHandler`
overrides ``setupPort`` — the one place the SDK makes its port — to call
``serial.serial_for_url``; device paths work as before.

On a ``rigsim://`` port the SDK's packet timeout runs on the virtual clock: every time the SDK
asks for the time (once per poll of its receive loop) the host declares :data:`POLL_S` of
waiting, so a missing reply times out after the SDK's usual timeout in *virtual* time — the same
number of polls on every run, whatever the machine's speed.
"""

from __future__ import annotations

import serial
from dynamixel_sdk import PortHandler

from . import register

__all__ = ["URLPortHandler", "POLL_S"]

#: Virtual time one poll of the SDK's receive loop costs on a rigsim:// port (s).
POLL_S = 1e-4


class URLPortHandler(PortHandler):
    """A PortHandler that opens `port_name` with ``serial.serial_for_url``.

    Parameters
    ----------
    port_name : str
        A device path (``/dev/ttyUSB0``, ``/dev/pts/3``) or a pyserial URL (``rigsim://``).
    """

    def __init__(self, port_name: str) -> None:
        register()
        super().__init__(port_name)

    @property
    def virtual(self) -> bool:
        """True when the port runs on a twin's virtual clock."""
        return self.ser is not None and hasattr(self.ser, "clock") and hasattr(self.ser, "twin")

    def setupPort(self, cflag_baud) -> bool:  # noqa: N802 - the SDK's name
        if self.is_open:
            self.closePort()
        self.ser = serial.serial_for_url(
            self.port_name, baudrate=self.baudrate, bytesize=serial.EIGHTBITS, timeout=0
        )
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def getCurrentTime(self) -> float:  # noqa: N802 - the SDK's name
        if self.virtual:
            self.ser.sleep(POLL_S)
            return self.ser.clock * 1000.0
        return super().getCurrentTime()
