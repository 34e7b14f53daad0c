"""Transports: how rigctl reaches a bus — a serial device, or the twin in-process.

:func:`register` adds this package to pyserial's ``protocol_handler_packages`` so that
``serial.serial_for_url("rigsim://...")`` opens the in-process twin
(:mod:`rigctl.transport.protocol_rigsim`).  Importing :mod:`rigctl.transport` registers it.
"""

from __future__ import annotations

__all__ = ["register", "HANDLER_PACKAGE"]

HANDLER_PACKAGE = "rigctl.transport"


def register() -> None:
    """Make ``rigsim://`` URLs known to ``serial.serial_for_url`` (idempotent)."""
    import serial

    if HANDLER_PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(HANDLER_PACKAGE)


register()
