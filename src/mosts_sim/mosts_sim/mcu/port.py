"""
The emulated MCU's serial port, its byte loop and its fault-control socket.

A pseudo-terminal under a stable path, the loop that moves bytes between it and the firmware
model, and the fault-control socket.

No threads. :meth:`EmulatorRunner.pump` does one pass without waiting (a test calls it
in its own loop, beside the driver's link); :meth:`EmulatorRunner.run_forever` is the
emulator process: ``pump``, then wait in select() until the next frame is due or a byte
arrives.

Control socket (Unix datagram, JSON): ``{"cmd": "drop", "count": 5}`` ->
``{"ok": true, "stats": {...}, "tx_dropped": n}``; commands drop, flip, garbage, delay,
stall, reset, unplug, stats.
"""
from __future__ import annotations

import json
import os
import pty
import select
import socket
import time
import tty

from mosts_driver import protocol as P

from .emulator import McuEmulator

__all__ = ['PtyPort', 'EmulatorRunner', 'control_request']


class PtyPort:
    """
    A pty whose slave is reachable under a stable symlink (like /dev/ttyACM0).

    The emulator keeps its own slave descriptor open (the master never sees EIO
    while no host is connected); unplug closes both and removes the link.
    """

    def __init__(self, link_path: str):
        self.link_path = link_path
        self.master = self._slave = -1
        self.slave_name = ''
        self.tx_dropped = 0

    @property
    def is_open(self) -> bool:
        return self.master >= 0

    def open(self) -> None:  # noqa: A003 - the port's API, like a serial port's open()
        self.close()
        master, slave = pty.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.master, self._slave = master, slave
        self.slave_name = os.ttyname(slave)
        tmp = self.link_path + '.tmp'
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        os.symlink(self.slave_name, tmp)
        os.replace(tmp, self.link_path)

    def close(self) -> None:
        try:
            if os.path.islink(self.link_path):
                os.unlink(self.link_path)
        except OSError:
            pass
        for fd in (self.master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self._slave = -1

    def write(self, data: bytes) -> None:
        """
        Write ``data`` to the pty without ever waiting.

        What the pty does not take is dropped and counted (a real MCU's full transmit buffer
        drops bytes too).
        """
        if not data or self.master < 0:
            return
        try:
            n = os.write(self.master, data)
            if n < len(data):
                self.tx_dropped += len(data) - n
        except OSError:                      # BlockingIOError: nobody reads
            self.tx_dropped += len(data)

    def read(self) -> bytes:
        if self.master < 0:
            return b''
        try:
            return os.read(self.master, 4096)
        except OSError:                      # BlockingIOError: nothing there
            return b''


class EmulatorRunner:
    """pty <-> McuEmulator in real time; optional control socket; unplug and replug."""

    def __init__(self, emulator: McuEmulator, port_path: str, control_path: str | None = None,
                 clock=time.monotonic):
        self.emu = emulator
        self.port = PtyPort(port_path)
        self.control_path = control_path
        self.clock = clock
        self._ctl: socket.socket | None = None
        self._replug_at: float | None = None
        self._replug_boot_delay = 0.0
        self.stopping = False

    # lifecycle ------------------------------------------------------------------------
    def open(self) -> 'EmulatorRunner':  # noqa: A003 - the runner's API, as PtyPort.open
        """Create the pty (the MCU boots) and the control socket."""
        self.port.open()
        self.emu.boot(self.clock(), self.emu.opt.boot_delay)
        if self.control_path:
            try:
                os.unlink(self.control_path)
            except FileNotFoundError:
                pass
            self._ctl = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self._ctl.bind(self.control_path)
            self._ctl.setblocking(False)
        return self

    def close(self) -> None:
        self.port.close()
        if self._ctl is not None:
            self._ctl.close()
            self._ctl = None
            try:
                os.unlink(self.control_path)
            except OSError:
                pass

    def unplug(self, duration: float, boot_delay: float = 0.0) -> None:
        """Pull the cable for ``duration`` s; the MCU reboots when it is back."""
        self.port.close()
        self.emu.injected['unplugs'] += 1
        self._replug_at = self.clock() + float(duration)
        self._replug_boot_delay = boot_delay

    # the loop -------------------------------------------------------------------------
    def pump(self, now: float | None = None) -> None:
        """One pass, never waiting: replug when due, bytes in, frames out, control."""
        now = self.clock() if now is None else now
        if self._replug_at is not None and now >= self._replug_at:
            self._replug_at = None
            self.port.open()
            self.emu.boot(now, self._replug_boot_delay)
        if self.port.is_open:
            data = self.port.read()
            while data:
                self.port.write(self.emu.receive(data, now))
                data = self.port.read() if self.port.is_open else b''
            self.port.write(self.emu.tick(now))
        if self._ctl is not None:
            self._control()

    def wait_time(self, now: float) -> float:
        """How long the loop may wait for a byte before something else is due."""
        if not self.port.is_open:
            return 0.01 if self._replug_at is None else min(0.01, max(0.0,
                                                                      self._replug_at - now))
        return self.emu.time_to_next(now)

    def run_forever(self) -> None:
        """Run the emulator process: pump, wait, until ``stopping`` is set (a signal)."""
        self.open()
        try:
            while not self.stopping:
                now = self.clock()
                fds = [fd for fd in (self.port.master,
                                     self._ctl.fileno() if self._ctl else -1) if fd >= 0]
                timeout = self.wait_time(now)
                try:
                    if fds:
                        select.select(fds, [], [], timeout)
                    else:
                        time.sleep(timeout)
                except (OSError, ValueError, InterruptedError):
                    pass           # the port was closed under the wait (unplug) or a signal
                self.pump()
        finally:
            self.close()

    # control socket -------------------------------------------------------------------------
    def _control(self) -> None:
        while True:
            try:
                data, addr = self._ctl.recvfrom(65536)
            except OSError:                  # BlockingIOError: no request
                return
            try:
                reply = self.handle(json.loads(data.decode()))
            except Exception as exc:  # noqa: BLE001 - report any bad request to the client
                reply = {'ok': False, 'error': f'{type(exc).__name__}: {exc}'}
            if addr:
                try:
                    self._ctl.sendto(json.dumps(reply).encode(), addr)
                except OSError:
                    pass

    def handle(self, req: dict) -> dict:
        cmd = req.get('cmd')
        e = self.emu
        now = self.clock()
        if cmd == 'drop':
            e.drop(req.get('count', 1))
        elif cmd == 'flip':
            e.flip(req.get('count', 1))
        elif cmd == 'garbage':
            e.garbage(req.get('count', 1), req.get('length', P.MAX_ENCODED_FRAME + 16))
        elif cmd == 'delay':
            e.delay(req.get('seconds', 0.05), req.get('duration', 1.0), now)
        elif cmd == 'stall':
            e.stall(req.get('seconds', 0.5), now)
        elif cmd == 'reset':
            e.reset(req.get('boot_delay', 0.0), now)
        elif cmd == 'unplug':
            self.unplug(req.get('seconds', 0.5), req.get('boot_delay', 0.0))
        elif cmd != 'stats':
            return {'ok': False, 'error': f'unknown command {cmd!r}'}
        return {'ok': True, 'stats': e.stats(), 'tx_dropped': self.port.tx_dropped}


def control_request(control_path: str, request: dict, timeout: float = 2.0,
                    reply: bool = True) -> dict | None:
    """
    Send a request to the control socket and return the answer (the client side).

    For tests, benchmarks, a shell. With ``reply=False`` return None at once (the request goes
    from an unbound socket, which gets no answer: a caller that must not wait, such as a
    spinning executor).
    """
    if not reply:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
            s.sendto(json.dumps(request).encode(), control_path)
        return None
    client = f'{control_path}.client.{os.getpid()}.{time.monotonic_ns()}'
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        try:
            os.unlink(client)
        except FileNotFoundError:
            pass
        s.bind(client)
        s.settimeout(timeout)
        s.sendto(json.dumps(request).encode(), control_path)
        data, _ = s.recvfrom(65536)
        return json.loads(data.decode())
    finally:
        s.close()
        try:
            os.unlink(client)
        except OSError:
            pass
