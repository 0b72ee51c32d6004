"""Serial port transport (pyserial, exclusive), with errors that say what to do.

``read`` waits with select() (releases the GIL, never blocks longer than asked);
a read or write that fails raises :class:`TransportError` and the caller closes and
reconnects. ``close`` is idempotent and releases the descriptor and the lock.
"""
from __future__ import annotations

import errno
import os
import select
import time

import serial

__all__ = ['TransportError', 'SerialTransport', 'open_error_reason']


class TransportError(OSError):
    """The port failed; ``kind`` is 'not_found', 'permission', 'busy', 'io' or 'closed'."""

    def __init__(self, kind: str, reason: str):
        super().__init__(reason)
        self.kind = kind
        self.reason = reason

    def __str__(self):
        return self.reason


def open_error_reason(path: str, exc: BaseException) -> TransportError:
    err = getattr(exc, 'errno', None)
    if err is None and isinstance(exc.__cause__, OSError):
        err = exc.__cause__.errno
    text = str(exc)
    if err == errno.ENOENT or (err is None and 'No such file' in text):
        return TransportError('not_found', f'serial port {path} does not exist (wrong port? '
                                           'is the MCU plugged in / the emulator running?)')
    if err == errno.EACCES or (err is None and 'Permission denied' in text):
        return TransportError('permission', f'permission denied opening {path}: add the user '
                                            'to the dialout group (sudo usermod -aG dialout '
                                            '$USER) and log in again')
    if err in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EBUSY) or 'exclusively lock' in text:
        return TransportError('busy', f'serial port {path} is in use by another process')
    return TransportError('io', f'cannot open serial port {path}: {text}')


class SerialTransport:
    def __init__(self, path: str, baudrate: int = 921600, write_timeout: float = 0.05):
        self.path = path
        self.baudrate = baudrate
        self.write_timeout = write_timeout
        self._ser: serial.Serial | None = None

    @property
    def is_open(self) -> bool:
        return self._ser is not None

    def open(self) -> None:
        self.close()
        ser = serial.Serial()
        ser.port = self.path
        ser.baudrate = self.baudrate
        ser.timeout = 0
        ser.write_timeout = self.write_timeout
        ser.exclusive = True
        try:
            ser.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            try:
                ser.close()
            except Exception:  # noqa: BLE001 - nothing more to release
                pass
            raise open_error_reason(self.path, exc) from None
        self._ser = ser
        try:
            os.set_blocking(ser.fileno(), False)   # write() relies on it (pyserial does so)
            ser.reset_input_buffer()       # bytes queued before we opened are old
        except (serial.SerialException, OSError, ValueError) as exc:
            self.close()
            raise TransportError('io', f'{self.path}: {exc}') from None

    def fileno(self) -> int:
        if self._ser is None:
            raise TransportError('closed', f'{self.path} is not open')
        return self._ser.fileno()

    def read(self, timeout: float, wake_fd: int | None = None) -> bytes:
        """Bytes available within ``timeout`` s (b'' if none); wakes early on wake_fd."""
        if self._ser is None:
            raise TransportError('closed', f'{self.path} is not open')
        fd = self._ser.fileno()
        fds = [fd] if wake_fd is None else [fd, wake_fd]
        try:
            ready, _, _ = select.select(fds, [], [], max(0.0, timeout))
        except (OSError, ValueError) as exc:
            raise TransportError('io', f'{self.path}: select failed: {exc}') from None
        if fd not in ready:
            return b''
        try:
            data = os.read(fd, 4096)
        except BlockingIOError:
            return b''
        except OSError as exc:
            raise TransportError('io', f'{self.path}: read failed: {exc.strerror or exc} '
                                       '(device unplugged?)') from None
        if not data:
            raise TransportError('io', f'{self.path}: end of file (device unplugged?)')
        return data

    def write(self, data: bytes) -> None:
        """Write all of ``data``; TransportError if it cannot within ``write_timeout``.

        Not pyserial's write(): with a write timeout, pyserial 3.5 raises
        SerialTimeoutException after a *complete* os.write when the thread was merely
        descheduled (or waited for the GIL) past the timeout, which on a loaded host made
        the driver drop a healthy link. Here only bytes still unwritten at the deadline
        count as a timeout. The descriptor is non-blocking (pyserial opens it so)."""
        if self._ser is None:
            raise TransportError('closed', f'{self.path} is not open')
        fd = self._ser.fileno()
        view = memoryview(data)
        deadline = time.monotonic() + self.write_timeout
        while view:
            try:
                n = os.write(fd, view)
            except (BlockingIOError, InterruptedError):
                n = 0
            except OSError as exc:
                raise TransportError('io', f'{self.path}: write failed: '
                                           f'{exc.strerror or exc} (device unplugged?)') from None
            view = view[n:]
            if not view:
                return
            left = deadline - time.monotonic()
            if left <= 0:
                raise TransportError('io', f'{self.path}: write timed out ({len(view)} of '
                                           f'{len(data)} bytes not written)')
            try:
                select.select([], [fd], [], left)
            except InterruptedError:
                pass
            except (OSError, ValueError) as exc:
                raise TransportError('io', f'{self.path}: select failed: {exc}') from None

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # noqa: BLE001 - the fd is gone either way
                pass
