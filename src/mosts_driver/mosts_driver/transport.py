"""
Serial port transport (pyserial, exclusive, non-blocking), with errors that say what to do.

Nothing here waits: ``read_available`` returns the bytes the port has now, ``write``
queues and writes what the device takes now (the rest at the next ``flush``). A read or
write that fails raises :class:`TransportError` and the caller closes and reconnects.
``close`` is idempotent and releases the descriptor and the lock.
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
    def __init__(self, path: str, baudrate: int = 921600, write_timeout: float = 0.05,
                 max_pending: int = 16384):
        self.path = path
        self.baudrate = baudrate
        self.write_timeout = write_timeout
        self.max_pending = max_pending
        self._ser: serial.Serial | None = None
        self._tx = bytearray()             # written, not yet taken by the device
        self._stuck_since: float | None = None

    @property
    def is_open(self) -> bool:
        return self._ser is not None

    def open(self) -> None:  # noqa: A003 - public API name
        self.close()
        ser = serial.Serial()
        ser.port = self.path
        ser.baudrate = self.baudrate
        ser.timeout = 0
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

    @property
    def pending(self) -> int:
        """Bytes written but not yet taken by the device."""
        return len(self._tx)

    def read_available(self, limit: int = 65536) -> bytes:
        """
        Return every byte the port has now, up to ``limit``; b'' if none. Never waits.

        The port is polled with a zero timeout before each read: with pyserial's
        VMIN = VTIME = 0 a read of an idle port and of a hung-up one both return no
        bytes, and only "readable but empty" tells the hang-up (device unplugged).
        """
        fd = self.fileno()
        chunks, n = [], 0
        while n < limit:
            try:
                ready, _, _ = select.select([fd], [], [], 0.0)
            except (OSError, ValueError) as exc:
                raise TransportError('io', f'{self.path}: select failed: {exc}') from None
            if not ready:
                break
            try:
                data = os.read(fd, min(4096, limit - n))
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                raise TransportError('io', f'{self.path}: read failed: {exc.strerror or exc} '
                                           '(device unplugged?)') from None
            if not data:
                raise TransportError('io', f'{self.path}: end of file (device unplugged?)')
            chunks.append(data)
            n += len(data)
        return b''.join(chunks)

    def write(self, data: bytes, now: float | None = None) -> None:
        """Queue ``data`` and write what the device takes now (:meth:`flush`)."""
        if self._ser is None:
            raise TransportError('closed', f'{self.path} is not open')
        if data:
            self._tx += data
        self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """
        Write queued bytes without waiting; the rest stays queued, in order, for the next call.

        TransportError when bytes made no progress for ``write_timeout`` seconds or more
        than ``max_pending`` bytes are queued (the device takes nothing: a dead link,
        reconnected by the caller). A write that goes out whole is never an error, however
        late the caller ran.
        """
        if self._ser is None:
            raise TransportError('closed', f'{self.path} is not open')
        if not self._tx:
            return
        now = time.monotonic() if now is None else now
        fd = self._ser.fileno()
        progressed = False
        while self._tx:
            try:
                n = os.write(fd, self._tx)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                raise TransportError('io', f'{self.path}: write failed: '
                                           f'{exc.strerror or exc} (device unplugged?)') from None
            if n <= 0:
                break
            del self._tx[:n]
            progressed = True
        if not self._tx:
            self._stuck_since = None
            return
        if progressed or self._stuck_since is None:
            self._stuck_since = now
        if len(self._tx) > self.max_pending:
            raise TransportError('io', f'{self.path}: write stalled: {len(self._tx)} bytes not '
                                       'written (transmit buffer full)')
        if now - self._stuck_since > self.write_timeout:
            raise TransportError('io', f'{self.path}: write stalled: {len(self._tx)} bytes not '
                                       f'written for {self.write_timeout:g} s')

    def close(self) -> None:
        self._tx.clear()
        self._stuck_since = None
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # noqa: BLE001 - the fd is gone either way
                pass
