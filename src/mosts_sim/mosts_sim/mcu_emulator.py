"""MCU emulator: the robot's microcontroller on a pseudo-terminal, for driver tests.

Speaks the MOSTS serial protocol with the driver's own codec (mosts_driver.codec),
drives the simulated plant (scvt_core.plant.Plant) in real time and converts its true
state to raw sensor codes with the driver's calibration (config/driver.yaml), so the
driver must get the SI values back exactly.

Behaves as PROTOCOL.md says the firmware must: HELLO after boot and on HELLO_REQUEST,
telemetry at a fixed period, ACKs on request (heartbeats always), and the 200 ms
command watchdog (shift HOLD, pivot OFF).

Fault knobs at run time (control socket or Python API): garbage bursts, bit flips,
dropped frames, delay, stall, reset (with a late hello), unplug (with replug). At
start-up (CLI / config): boot delay (late hello), firmware protocol version, encoder
offset (int32 wrap), telemetry rate.

Usage:
  mcu_emulator --port /tmp/mosts_mcu [--config config/mcu_emulator.yaml]
               [--control /tmp/mosts_mcu.ctl] [--boot-delay 2.0] ...
Control socket (Unix datagram, JSON): {"cmd": "drop", "count": 5} -> {"ok": true, ...};
commands: drop, flip, garbage, delay, stall, reset, unplug, stats, set_plant.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pty
import random
import select
import signal
import socket
import sys
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass

import yaml

from mosts_driver import protocol as P
from mosts_driver.codec import FrameDecoder, FrameEncoder
from mosts_driver.conversion import Calibration

__all__ = ['EmulatorOptions', 'McuEmulator', 'PtyPort', 'EmulatorRunner', 'KinematicPlant',
           'PlantAdapter', 'main']


# --- plant access ----------------------------------------------------------------------

class KinematicPlant:
    """Minimal stand-in with the Plant contract (constant speeds, HOLD freezes theta).

    For tests that need exactly known encoder motion (e.g. the int32 wrap); the
    emulator normally runs scvt_core.plant.Plant.
    """

    def __init__(self, input_speed=50.0, left_speed=10.0, right_speed=10.0,
                 variator_angle=0.2, voltage=12.0, current=3.0):
        self.t = 0.0
        self.input_angle = self.left_angle = self.right_angle = 0.0
        self.input_speed, self.left_speed, self.right_speed = input_speed, left_speed, right_speed
        self.variator_angle = variator_angle
        self.variator_velocity = 0.0
        self.voltage, self.current = voltage, current
        self.shift_mode, self.shifting_force = 1, 0.0
        self.pivot_direction = 0
        self.pivot_current = 0.0
        self.pivot_mode = P.PivotMode.DRIVE
        self.end_stop = False

    def set_shift_command(self, mode, shifting_force):
        self.shift_mode, self.shifting_force = int(mode), float(shifting_force)

    def set_pivot_command(self, direction):
        self.pivot_direction = int(direction)

    def step(self, dt):
        self.t += dt
        self.input_angle += self.input_speed * dt
        self.left_angle += self.left_speed * dt
        self.right_angle += self.right_speed * dt
        # a force moves the variator slowly (1 rad/s per N); HOLD locks it
        self.variator_velocity = 0.0 if self.shift_mode == 1 else self.shifting_force
        self.variator_angle += self.variator_velocity * dt
        self.pivot_current = 0.6 if self.pivot_direction else 0.0

    def reading(self) -> dict:
        return dict(input_angle=self.input_angle, left_angle=self.left_angle,
                    right_angle=self.right_angle, variator_angle=self.variator_angle,
                    voltage=self.voltage, current=self.current,
                    pivot_current=self.pivot_current, pivot_mode=int(self.pivot_mode),
                    end_stop=self.end_stop, pivot_motor_on=bool(self.pivot_direction))


class PlantAdapter:
    """What the robot's sensors measure, from a scvt_core.plant.Plant's true state
    (the driver's calibration turns it into codes, so no second quantisation)."""

    def __init__(self, plant):
        self.plant = plant
        self.gear_ratio = plant.params.vehicle.wheel_gear_ratio
        self.plant_step = plant.options.step

    def set_shift_command(self, mode, force):
        try:
            self.plant.set_shift_command(int(mode), float(force))
        except ValueError:
            pass                      # the plant applied HOLD itself

    def set_pivot_command(self, direction):
        try:
            self.plant.set_pivot_command(int(direction))
        except ValueError:
            pass                      # OFF applied

    def step(self, dt):
        n = max(1, int(round(dt / self.plant_step)))
        for _ in range(n):
            self.plant.step(dt / n)

    def reading(self) -> dict:
        s = self.plant.state
        G = self.gear_ratio
        return dict(input_angle=s.input_angle, left_angle=G * s.wheel_angle_left,
                    right_angle=G * s.wheel_angle_right, variator_angle=s.variator_angle,
                    voltage=s.armature_voltage, current=s.armature_current,
                    pivot_current=s.pivot_current, pivot_mode=int(s.pivot_mode),
                    end_stop=bool(s.end_stop),
                    pivot_motor_on=bool(s.pivot_motor_direction))


def make_plant(kind: str = 'sim'):
    if kind == 'kinematic':
        return KinematicPlant()
    from scvt_core.plant import Plant   # H-SIM's core
    from scvt_core.params import load_parameters
    return PlantAdapter(Plant(load_parameters()))


# --- the MCU ---------------------------------------------------------------------------

@dataclass
class EmulatorOptions:
    telemetry_period: float = 0.001        # [s]
    protocol_version: int = P.PROTOCOL_VERSION
    firmware_version: int = 0x0100
    boot_delay: float = 0.0                # silent time after (re)boot before the HELLO
    command_timeout: float = P.COMMAND_TIMEOUT
    encoder_offset: int = 0                # counts added to every encoder (wrap tests)
    # plant steps (telemetry frames) run at most per loop when the emulator process was
    # descheduled; the rest of the missed time is skipped: the emulated world pauses, the
    # MCU clock runs on (a real MCU never stalls; a burst would run the plant open loop
    # on the last command)
    max_catch_up: int = 50
    seed: int = 1


class McuEmulator:
    """Pure protocol engine of the emulated MCU: ``receive(bytes, now)`` and
    ``tick(now) -> bytes``; the runner moves the bytes through the pty."""

    def __init__(self, plant, calibration: Calibration, options: EmulatorOptions | None = None):
        self.plant = plant
        self.cal = calibration
        self.opt = options or EmulatorOptions()
        self.rng = random.Random(self.opt.seed)
        self.decoder = FrameDecoder(version=self.opt.protocol_version)
        self.injected = {'dropped': 0, 'flipped': 0, 'garbage_bursts': 0, 'stalls': 0,
                         'resets': 0, 'unplugs': 0, 'delayed': 0}
        self.rx = {'shift': 0, 'pivot': 0, 'heartbeat': 0, 'hello_request': 0, 'acks_sent': 0,
                   'watchdog_trips': 0, 'rejected': 0}
        self._pending = {'drop': 0, 'flip': 0, 'garbage': []}
        self._delay_until = 0.0
        self._delay_s = 0.0
        self._delayed: deque = deque()
        self._stall_until = 0.0
        self.last_shift: P.ShiftCommand | None = None
        self.shift_watchdog = True
        self.pivot_watchdog = True
        self._lock = threading.RLock()
        self.boot(0.0, self.opt.boot_delay)

    # boot / reset
    def boot(self, now: float, delay: float) -> None:
        with self._lock:
            self.encoder = FrameEncoder(version=self.opt.protocol_version)
            self.boot_id = self.rng.getrandbits(32)
            self.boot_time = now
            self.ready_at = now + delay
            self.hello_sent = False
            self.mcu_time_us = 0
            self.next_telemetry = None
            self.faults = 0
            self.t_shift = -math.inf
            self.t_pivot = -math.inf
            self.shift_mode, self.force, self.pivot_dir = P.ShiftMode.HOLD, 0.0, 0
            self.plant.set_shift_command(P.ShiftMode.HOLD, 0.0)
            self.plant.set_pivot_command(0)
            self.shift_watchdog = self.pivot_watchdog = True
            self._count_base = None
            self.skipped_time = 0.0            # [s] of real time the plant did not run
            self.skips = 0

    @property
    def booted(self) -> bool:
        return self.hello_sent

    # fault knobs ------------------------------------------------------------------
    def drop(self, count: int = 1):
        with self._lock:
            self._pending['drop'] += int(count)

    def flip(self, count: int = 1):
        with self._lock:
            self._pending['flip'] += int(count)

    def garbage(self, count: int = 1, length: int = P.MAX_ENCODED_FRAME + 16):
        with self._lock:
            self._pending['garbage'] += [int(length)] * int(count)

    def delay(self, seconds: float, duration: float, now: float | None = None):
        """Hold every outgoing byte back by ``seconds`` for ``duration`` (order kept)."""
        with self._lock:
            now = time.monotonic() if now is None else now
            self._delay_s = float(seconds)
            self._delay_until = now + float(duration)

    def stall(self, seconds: float, now: float | None = None):
        with self._lock:
            now = time.monotonic() if now is None else now
            self._stall_until = now + float(seconds)
            self.injected['stalls'] += 1

    def reset(self, boot_delay: float = 0.0, now: float | None = None):
        with self._lock:
            self.injected['resets'] += 1
            self.boot(time.monotonic() if now is None else now, boot_delay)

    # host -> MCU ----------------------------------------------------------------------
    def receive(self, data: bytes, now: float) -> bytes:
        out = bytearray()
        with self._lock:
            if now < self._stall_until or now < self.ready_at:
                return b''   # stalled or booting: bytes are lost
            for f in self.decoder.feed(data):
                out += self._on_frame(f, now)
        return self._through_delay(bytes(out), now)

    def _ack(self, f, result=P.AckResult.OK) -> bytes:
        self.rx['acks_sent'] += 1
        return self._emit(P.Ack(f.seq, f.msg_type, int(result)))

    def _on_frame(self, f, now) -> bytes:
        m = f.message
        if isinstance(m, P.HelloRequest):
            self.rx['hello_request'] += 1
            return self._hello(now)
        if not self.hello_sent:
            return b''
        if isinstance(m, P.Heartbeat):
            self.rx['heartbeat'] += 1
            return self._ack(f)
        want_ack = bool(getattr(m, 'flags', 0) & P.FLAG_ACK_REQUEST)
        if isinstance(m, P.ShiftCommand):
            self.rx['shift'] += 1
            self.last_shift = m
            self.t_shift = now
            result = P.AckResult.OK
            if m.mode == P.ShiftMode.FORCE and math.isfinite(m.shifting_force):
                self.shift_mode, self.force = P.ShiftMode.FORCE, m.shifting_force
            else:
                if m.mode == P.ShiftMode.FORCE:
                    result = P.AckResult.REJECTED_RANGE
                    self.faults |= P.Fault.COMMAND_REJECTED
                    self.rx['rejected'] += 1
                self.shift_mode, self.force = P.ShiftMode.HOLD, 0.0
            self.shift_watchdog = False
            self.plant.set_shift_command(self.shift_mode, self.force)
            return self._ack(f, result) if want_ack or result else b''
        if isinstance(m, P.PivotCommand):
            self.rx['pivot'] += 1
            self.t_pivot = now
            self.pivot_dir = int(m.direction)
            self.pivot_watchdog = False
            self.plant.set_pivot_command(self.pivot_dir)
            return self._ack(f) if want_ack else b''
        return self._ack(f, P.AckResult.UNKNOWN_TYPE)

    # MCU -> host ----------------------------------------------------------------------
    def _emit(self, msg) -> bytes:
        _, data = self.encoder.encode(msg)
        return data

    def _hello(self, now) -> bytes:
        self.hello_sent = True
        if self.next_telemetry is None:
            self.next_telemetry = now
        return self._emit(P.Hello(self.opt.protocol_version, self.opt.firmware_version,
                                  int(round(self.opt.telemetry_period * 1e6)), self.boot_id))

    def _watchdog(self, now) -> None:
        to = self.opt.command_timeout
        if now - self.t_shift > to and not self.shift_watchdog:
            self.shift_watchdog = True
            self.rx['watchdog_trips'] += 1
            self.shift_mode, self.force = P.ShiftMode.HOLD, 0.0
            self.plant.set_shift_command(P.ShiftMode.HOLD, 0.0)
        if now - self.t_pivot > to and not self.pivot_watchdog:
            self.pivot_watchdog = True
            self.pivot_dir = 0
            self.plant.set_pivot_command(0)

    def _counts(self, value: float) -> int:
        c = int(math.floor(value)) + self.opt.encoder_offset
        return ((c + 2**31) % 2**32) - 2**31       # int32, wrapping

    def _telemetry(self) -> P.Telemetry:
        r = self.plant.reading()
        cal = self.cal
        if self._count_base is None:     # counters start at 0 at every boot
            self._count_base = (cal.input_counts(r['input_angle']),
                                cal.output_counts(r['left_angle'], 'left'),
                                cal.output_counts(r['right_angle'], 'right'))
        b = self._count_base
        status = 0
        if self.shift_mode == P.ShiftMode.HOLD:
            status |= P.Status.SHIFT_HOLD
        if self.shift_watchdog:
            status |= P.Status.SHIFT_WATCHDOG
        if self.pivot_watchdog:
            status |= P.Status.PIVOT_WATCHDOG
        if r['pivot_motor_on']:
            status |= P.Status.PIVOT_MOTOR_ON
        if r['end_stop']:
            status |= P.Status.END_STOP
        status |= (int(r['pivot_mode']) & 0b11) << P.Status.PIVOT_MODE_SHIFT
        vraw = cal.variator_raw(r['variator_angle']) if math.isfinite(r['variator_angle']) \
            else 0
        vraw = max(-2**31, min(2**31 - 1, vraw))
        return P.Telemetry(
            self.mcu_time_us & 0xFFFFFFFF,
            self._counts(cal.input_counts(r['input_angle']) - b[0]),
            self._counts(cal.output_counts(r['left_angle'], 'left') - b[1]),
            self._counts(cal.output_counts(r['right_angle'], 'right') - b[2]),
            vraw, cal.motor_voltage_adc(r['voltage']), cal.motor_current_adc(r['current']),
            cal.pivot_current_adc(r['pivot_current']), status,
            self.pivot_dir, self.faults)

    def _corrupt(self, data: bytes) -> bytes:
        """One bit flipped inside the frame body (never creating or removing a
        delimiter, so exactly one frame is lost)."""
        b = bytearray(data)
        for _ in range(100):
            i = self.rng.randrange(1, len(b) - 1)
            bit = 1 << self.rng.randrange(8)
            if b[i] ^ bit:
                b[i] ^= bit
                return bytes(b)
        return bytes(b)

    def tick(self, now: float) -> bytes:
        """Advance the plant to ``now`` and return the bytes the MCU sends."""
        out = bytearray()
        with self._lock:
            if now < self.ready_at:
                return b''
            if not self.hello_sent:
                out += self._hello(now)       # boot complete: announce
            if now < self._stall_until:
                # MCU hung: no steps, no frames; its timer runs on
                if self.next_telemetry is not None and now > self.next_telemetry:
                    self.mcu_time_us += int(round((now - self.next_telemetry) * 1e6))
                self.next_telemetry = now
                return bytes(out)
            self._watchdog(now)
            period = self.opt.telemetry_period
            n = 0
            while self.next_telemetry is not None and self.next_telemetry <= now:
                self.plant.step(period)
                self.mcu_time_us += int(round(period * 1e6))
                self.next_telemetry += period
                n += 1
                if n >= self.opt.max_catch_up and self.next_telemetry <= now:
                    # overloaded host: skip ahead (the plant does not see that time, the
                    # MCU's clock does: a real MCU's timer never pauses, and the driver
                    # maps its stamps to host time from it; a clock that fell behind
                    # made every later state look old and stale)
                    skipped = now - self.next_telemetry + period
                    self.skipped_time += skipped
                    self.mcu_time_us += int(round(skipped * 1e6))
                    self.skips += 1
                    self.next_telemetry = now + period
                frame = self._emit(self._telemetry())
                if self._pending['drop'] > 0:
                    self._pending['drop'] -= 1
                    self.injected['dropped'] += 1
                    continue
                if self._pending['flip'] > 0:
                    self._pending['flip'] -= 1
                    self.injected['flipped'] += 1
                    frame = self._corrupt(frame)
                out += frame
                if self._pending['garbage']:
                    length = self._pending['garbage'].pop(0)
                    self.injected['garbage_bursts'] += 1
                    out += bytes(self.rng.randrange(1, 256) for _ in range(length)) + b'\x00'
        return self._through_delay(bytes(out), now)

    def _through_delay(self, out: bytes, now: float) -> bytes:
        """Every outgoing byte (telemetry, acks, hellos) passes here, so a delay keeps
        the order of the MCU's sequence numbers."""
        with self._lock:
            delaying = self._delay_s > 0 and now < self._delay_until
            if out and (delaying or self._delayed):
                release = now + self._delay_s if delaying else now
                if self._delayed:
                    release = max(release, self._delayed[-1][0])
                self._delayed.append((release, out))
                self.injected['delayed'] += 1
                out = b''
            if self._delayed and self._delayed[0][0] <= now:
                buf = bytearray(out)
                while self._delayed and self._delayed[0][0] <= now:
                    buf += self._delayed.popleft()[1]
                out = bytes(buf)
        return out

    def time_to_next(self, now: float) -> float:
        with self._lock:
            if now < self.ready_at:
                return min(0.01, self.ready_at - now)
            if now < self._stall_until:                  # hung: no busy loop
                return min(0.01, self._stall_until - now)
            due = [0.01]
            if self._delayed:
                due.append(self._delayed[0][0] - now)
            if self.next_telemetry is not None:
                due.append(self.next_telemetry - now)
            return max(0.0, min(due))

    def stats(self) -> dict:
        with self._lock:
            return {'injected': dict(self.injected), 'rx': dict(self.rx),
                    'rx_decoder': self.decoder.stats.as_dict(), 'booted': self.hello_sent,
                    'boot_id': self.boot_id, 'tx_seq': self.encoder.seq,
                    'shift_mode': int(self.shift_mode), 'shifting_force': self.force,
                    'pivot_direction': self.pivot_dir,
                    'shift_watchdog': self.shift_watchdog,
                    'skipped_time': self.skipped_time, 'skips': self.skips}


# --- the pseudo-terminal ------------------------------------------------------------

class PtyPort:
    """A pty whose slave is reachable under a stable symlink (like /dev/ttyACM0).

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

    def open(self) -> None:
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
        if not data or self.master < 0:
            return
        try:
            n = os.write(self.master, data)
            if n < len(data):
                self.tx_dropped += len(data) - n
        except BlockingIOError:
            self.tx_dropped += len(data)     # nobody reads: bytes go into the void
        except OSError:
            self.tx_dropped += len(data)

    def read(self) -> bytes:
        if self.master < 0:
            return b''
        try:
            return os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            return b''


class EmulatorRunner:
    """Real-time loop: pty <-> McuEmulator; optional control socket; unplug handling."""

    def __init__(self, emulator: McuEmulator, port_path: str, control_path: str | None = None):
        self.emu = emulator
        self.port = PtyPort(port_path)
        self.control_path = control_path
        self._ctl: socket.socket | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._replug_at: float | None = None
        self._replug_boot_delay = 0.0
        self._lock = threading.Lock()

    # API (thread-safe) -------------------------------------------------------------
    def unplug(self, duration: float, boot_delay: float = 0.0) -> None:
        with self._lock:
            self.port.close()
            self.emu.injected['unplugs'] += 1
            self._replug_at = time.monotonic() + float(duration)
            self._replug_boot_delay = boot_delay

    def start(self) -> 'EmulatorRunner':
        self._open()
        self._thread = threading.Thread(target=self._loop, name='mcu_emulator', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self._close()

    def run_forever(self) -> None:
        self._open()
        try:
            self._loop()
        finally:
            self._close()

    # internals ----------------------------------------------------------------------
    def _open(self) -> None:
        self.port.open()
        self.emu.boot(time.monotonic(), self.emu.opt.boot_delay)
        if self.control_path:
            try:
                os.unlink(self.control_path)
            except FileNotFoundError:
                pass
            self._ctl = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self._ctl.bind(self.control_path)
            self._ctl.setblocking(False)

    def _close(self) -> None:
        self.port.close()
        if self._ctl is not None:
            self._ctl.close()
            self._ctl = None
            try:
                os.unlink(self.control_path)
            except OSError:
                pass

    def _loop(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                if self._replug_at is not None and now >= self._replug_at:
                    self._replug_at = None
                    self.port.open()
                    self.emu.boot(now, self._replug_boot_delay)
                master = self.port.master
            fds = [fd for fd in (master, self._ctl.fileno() if self._ctl else -1) if fd >= 0]
            timeout = self.emu.time_to_next(now) if master >= 0 else 0.01
            try:
                ready, _, _ = select.select(fds, [], [], timeout) if fds else \
                    (time.sleep(timeout) or ([], [], []))
            except (OSError, ValueError):
                continue    # the port was closed under us (unplug)
            now = time.monotonic()
            with self._lock:
                if self.port.master >= 0 and self.port.master in ready:
                    data = self.port.read()
                    if data:
                        self.port.write(self.emu.receive(data, now))
                if self.port.master >= 0:
                    self.port.write(self.emu.tick(now))
            if self._ctl is not None and self._ctl.fileno() in ready:
                self._control()

    def _control(self) -> None:
        try:
            data, addr = self._ctl.recvfrom(65536)
        except (BlockingIOError, OSError):
            return
        try:
            req = json.loads(data.decode())
            reply = self.handle(req)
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
        if cmd == 'drop':
            e.drop(req.get('count', 1))
        elif cmd == 'flip':
            e.flip(req.get('count', 1))
        elif cmd == 'garbage':
            e.garbage(req.get('count', 1), req.get('length', P.MAX_ENCODED_FRAME + 16))
        elif cmd == 'delay':
            e.delay(req.get('seconds', 0.05), req.get('duration', 1.0))
        elif cmd == 'stall':
            e.stall(req.get('seconds', 0.5))
        elif cmd == 'reset':
            e.reset(req.get('boot_delay', 0.0))
        elif cmd == 'unplug':
            self.unplug(req.get('seconds', 0.5), req.get('boot_delay', 0.0))
        elif cmd == 'stats':
            pass
        else:
            return {'ok': False, 'error': f'unknown command {cmd!r}'}
        return {'ok': True, 'stats': e.stats(), 'tx_dropped': self.port.tx_dropped}


def control_request(control_path: str, request: dict, timeout: float = 2.0) -> dict:
    """Client side of the control socket (used by tests and from a shell)."""
    client = f'{control_path}.client.{os.getpid()}.{threading.get_ident()}'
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


# --- command line ------------------------------------------------------------------

def _default_config_dir() -> str:
    root = os.environ.get('MOSTS_ROOT')
    if root:
        return os.path.join(root, 'config')
    here = os.path.dirname(os.path.realpath(__file__))
    return os.path.normpath(os.path.join(here, '..', '..', '..', 'config'))


def _ros_section(path: str, node: str) -> dict:
    with open(path, 'r', encoding='utf-8') as fh:
        doc = yaml.safe_load(fh) or {}
    sec = (doc.get(node) or doc.get('/' + node) or {}).get('ros__parameters', {})
    flat = {}

    def walk(prefix, d):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(prefix + k + '.', v)
            else:
                flat[prefix + k] = v
    walk('', sec)
    return flat


def load_calibration(driver_config: str) -> Calibration:
    """The driver's calibration (config/driver.yaml): both ends share one table."""
    flat = _ros_section(driver_config, 'driver')
    return Calibration.from_flat({k: v for k, v in flat.items()
                                  if k.startswith('calibration.')})


def build_arg_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='mcu_emulator', description=__doc__.split('\n')[0])
    ap.add_argument('--config', help='config/mcu_emulator.yaml (mcu_emulator: ros__parameters:)')
    ap.add_argument('--driver-config', help='config/driver.yaml (calibration table)')
    ap.add_argument('--port', help='symlink path of the pty slave')
    ap.add_argument('--control', help='Unix datagram control socket path')
    ap.add_argument('--telemetry-rate', type=float, help='[Hz]')
    ap.add_argument('--protocol-version', type=int)
    ap.add_argument('--boot-delay', type=float, help='silent seconds before the HELLO')
    ap.add_argument('--encoder-offset', type=int)
    ap.add_argument('--plant', choices=('sim', 'kinematic'))
    ap.add_argument('--seed', type=int)
    ap.add_argument('--max-catch-up', type=int, dest='max_catch_up',
                    help='plant steps run at most per loop after a stall (the rest is skipped)')
    return ap


def main(args=None) -> int:
    argv = sys.argv[1:] if args is None else list(args)
    if '--ros-args' in argv:            # tolerate being started like a node
        argv = argv[:argv.index('--ros-args')]
    ns = build_arg_parser().parse_args(argv)
    cfg_dir = _default_config_dir()
    conf = {'port': '/tmp/mosts_mcu', 'control': '', 'telemetry_rate': 1000.0,
            'protocol_version': P.PROTOCOL_VERSION, 'boot_delay': 0.0, 'encoder_offset': 0,
            'plant': 'sim', 'seed': 1, 'firmware_version': 0x0100, 'max_catch_up': 50}
    cfg_path = ns.config or os.path.join(cfg_dir, 'mcu_emulator.yaml')
    try:
        if os.path.isfile(cfg_path):
            conf.update(_ros_section(cfg_path, 'mcu_emulator'))
        for k in ('port', 'control', 'telemetry_rate', 'protocol_version', 'boot_delay',
                  'encoder_offset', 'plant', 'seed', 'max_catch_up'):
            v = getattr(ns, k)
            if v is not None:
                conf[k] = v
        if not (math.isfinite(conf['telemetry_rate']) and 1.0 <= conf['telemetry_rate'] <= 5000):
            raise ValueError(f"telemetry_rate {conf['telemetry_rate']} outside [1, 5000] Hz")
        if not (isinstance(conf['max_catch_up'], int) and 1 <= conf['max_catch_up'] <= 10000):
            raise ValueError(f"max_catch_up {conf['max_catch_up']} outside [1, 10000] steps")
        cal = load_calibration(ns.driver_config or os.path.join(cfg_dir, 'driver.yaml'))
        plant = make_plant(conf['plant'])
    except Exception as exc:  # noqa: BLE001 - one clear line instead of a traceback
        print(f'mcu_emulator: {exc}', file=sys.stderr)
        return 2
    opt = EmulatorOptions(telemetry_period=1.0 / float(conf['telemetry_rate']),
                          protocol_version=int(conf['protocol_version']),
                          firmware_version=int(conf['firmware_version']),
                          boot_delay=float(conf['boot_delay']),
                          encoder_offset=int(conf['encoder_offset']), seed=int(conf['seed']),
                          max_catch_up=int(conf['max_catch_up']))
    emu = McuEmulator(plant, cal, opt)
    runner = EmulatorRunner(emu, conf['port'], conf['control'] or None)

    def _term(signum, frame):
        runner._stop.set()
    signal.signal(signal.SIGTERM, _term)
    signal.signal(signal.SIGINT, _term)
    print(f"mcu_emulator: port {conf['port']}, telemetry {conf['telemetry_rate']:g} Hz, "
          f"protocol v{opt.protocol_version}, boot delay {opt.boot_delay:g} s", flush=True)
    try:
        runner.run_forever()
    except KeyboardInterrupt:
        pass
    print('mcu_emulator: stopped', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
