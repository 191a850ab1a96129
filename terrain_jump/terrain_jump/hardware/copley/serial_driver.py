"""The serial link to a Copley drive: one ASCII command, one reply, with a deadline.

:class:`SerialLink` wraps a pyserial port opened exclusively (a second
process cannot talk to the same drive in between). A reply that does not come
within the timeout raises :class:`~.protocol.ReplyTimeoutError`; one that is
not a reply, :class:`~.protocol.GarbledReplyError`; ``e CODE``,
:class:`~.protocol.DriveErrorReply`. After a timeout or a garbled reply the
line may still carry a late answer, so the next command first drops whatever
is waiting.
"""

from __future__ import annotations

import threading
import time

import serial

from terrain_jump.hardware.copley import protocol
from terrain_jump.hardware.interface import HardwareError


class SerialPortError(HardwareError):
    """The serial port cannot be opened (missing, busy, not a serial device)."""


class SerialLink:
    """One open serial port to one drive. Calls are serialised by :attr:`lock`."""

    def __init__(self, port: str, *, baud: int = protocol.POWER_ON_BAUD,
                 reply_timeout_s: float = 0.2) -> None:
        self.port = port
        self.reply_timeout_s = reply_timeout_s
        self.lock = threading.Lock()
        self.bytes_sent = 0
        self.bytes_received = 0
        self._desync = False
        try:
            self._serial = serial.Serial(port, baudrate=baud, timeout=reply_timeout_s,
                                         write_timeout=1.0, exclusive=True)
        except serial.SerialException as exc:
            text = str(exc)
            if "lock" in text.lower():
                raise SerialPortError(
                    f"serial port {port} is busy: another process holds it ({text})") from None
            raise SerialPortError(f"cannot open serial port {port}: {text}") from None
        except (OSError, ValueError) as exc:
            raise SerialPortError(f"cannot open serial port {port}: {exc}") from None

    @property
    def baud(self) -> int:
        return int(self._serial.baudrate)

    def set_baud(self, baud: int) -> None:
        """Switch the host side of the line (after the drive said ``ok`` to r0x90)."""
        self._serial.baudrate = baud

    def close(self) -> None:
        try:
            self._serial.close()
        except (OSError, serial.SerialException):
            pass

    def command(self, line: bytes, *, timeout_s: float | None = None) -> protocol.Reply:
        """Send one command and return its parsed reply (raises on error, see module)."""
        with self.lock:
            return self._command_locked(line, timeout_s)

    def _command_locked(self, line: bytes, timeout_s: float | None) -> protocol.Reply:
        text = line.decode("ascii").strip()
        if self._desync:
            time.sleep(0.01)
            self._serial.reset_input_buffer()
            self._desync = False
        # The deadline covers the bytes' own time on the wire both ways.
        wire_s = protocol.transmission_s(len(line) + protocol.MAX_LINE_BYTES // 4, self.baud)
        self._serial.timeout = (self.reply_timeout_s if timeout_s is None else timeout_s) + wire_s
        try:
            self._serial.write(line)
            self.bytes_sent += len(line)
            raw = self._serial.read_until(protocol.LINE_END, protocol.MAX_LINE_BYTES)
        except (OSError, serial.SerialException) as exc:
            self._desync = True
            raise protocol.CopleyProtocolError(f"serial I/O failed on {self.port} during "
                                               f"{text!r}: {exc}") from None
        self.bytes_received += len(raw)
        if not raw.endswith(protocol.LINE_END):
            self._desync = True
            if raw:
                raise protocol.GarbledReplyError(f"garbled reply to {text!r}: {raw!r} (no line "
                                                 f"end within the timeout)")
            raise protocol.ReplyTimeoutError(
                f"no reply from the drive on {self.port} to {text!r} within "
                f"{self._serial.timeout:.3f} s")
        try:
            return protocol.parse_reply(raw[:-1], text)
        except protocol.GarbledReplyError:
            self._desync = True
            raise

    def try_command(self, line: bytes, *, timeout_s: float,
                    lock_timeout_s: float) -> protocol.Reply | None:
        """Like :meth:`command` if the line is free within ``lock_timeout_s``; None if
        another call holds it (the caller then decides, e.g. :meth:`blind_write`)."""
        if not self.lock.acquire(timeout=lock_timeout_s):
            return None
        try:
            return self._command_locked(line, timeout_s)
        finally:
            self.lock.release()

    def blind_write(self, line: bytes) -> None:
        """Write without waiting for the lock or a reply (an emergency stop)."""
        try:
            self._serial.write(line)
        except (OSError, serial.SerialException):
            pass
        self._desync = True
