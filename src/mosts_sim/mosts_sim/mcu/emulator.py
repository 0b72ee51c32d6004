"""
The firmware model of the emulated MCU (pure Python, explicit clock, no I/O).

Speaks the MOSTS serial protocol with the driver's own codec (mosts_driver.codec),
drives the simulated plant (scvt_core.plant.Plant) in real time and turns its true state
into raw sensor codes with the driver's calibration (config/driver.yaml), so the driver
must get the SI values back.

Behaves as PROTOCOL.md says the firmware must: HELLO after boot and on HELLO_REQUEST,
telemetry at a fixed period (1 kHz: the MCU samples fast, the host filters), ACKs on
request (heartbeats always), and the command watchdogs (shift HOLD after 25 ms, pivot
OFF after 200 ms: protocol.SHIFT_COMMAND_TIMEOUT, PIVOT_COMMAND_TIMEOUT).
``receive(bytes, now) -> bytes`` and ``tick(now) -> bytes``; the pty runner
(mosts_sim.mcu.port) moves the bytes. Fault injection: mosts_sim.mcu.faults.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import random
import time

from mosts_driver import protocol as P
from mosts_driver.codec import FrameDecoder, FrameEncoder
from mosts_driver.conversion import Calibration

from .faults import FaultInjector

__all__ = ['EmulatorOptions', 'McuEmulator', 'KinematicPlant', 'PlantAdapter', 'make_plant']


# --- plant access ----------------------------------------------------------------------

class KinematicPlant:
    """
    Minimal stand-in with the Plant contract (constant speeds, HOLD freezes theta).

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
        return {'input_angle': self.input_angle, 'left_angle': self.left_angle,
                'right_angle': self.right_angle, 'variator_angle': self.variator_angle,
                'voltage': self.voltage, 'current': self.current,
                'pivot_current': self.pivot_current, 'pivot_mode': int(self.pivot_mode),
                'end_stop': self.end_stop, 'pivot_motor_on': bool(self.pivot_direction)}


class PlantAdapter:
    """
    What the robot's sensors measure, from a scvt_core.plant.Plant's true state.

    The driver's calibration turns it into codes, so no second quantisation.
    """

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
        return {'input_angle': s.input_angle, 'left_angle': G * s.wheel_angle_left,
                'right_angle': G * s.wheel_angle_right, 'variator_angle': s.variator_angle,
                'voltage': s.armature_voltage, 'current': s.armature_current,
                'pivot_current': s.pivot_current, 'pivot_mode': int(s.pivot_mode),
                'end_stop': bool(s.end_stop),
                'pivot_motor_on': bool(s.pivot_motor_direction)}


def make_plant(kind: str = 'sim'):
    if kind == 'kinematic':
        return KinematicPlant()
    if kind != 'sim':
        raise ValueError(f"plant must be 'sim' or 'kinematic', got {kind!r}")
    from scvt_core.params import load_parameters
    from scvt_core.plant import Plant
    return PlantAdapter(Plant(load_parameters()))


# --- the MCU ---------------------------------------------------------------------------

@dataclass
class EmulatorOptions:
    telemetry_period: float = 0.001        # [s]
    protocol_version: int = P.PROTOCOL_VERSION
    firmware_version: int = 0x0100
    boot_delay: float = 0.0                # silent time after (re)boot before the HELLO
    command_timeout: float = P.SHIFT_COMMAND_TIMEOUT
    pivot_command_timeout: float = P.PIVOT_COMMAND_TIMEOUT
    encoder_offset: int = 0                # counts added to every encoder (wrap tests)
    # plant steps (telemetry frames) run at most per tick when the emulator process was
    # descheduled; the rest of the missed time is skipped: the emulated world pauses, the
    # MCU clock runs on (a real MCU never stalls; a burst would run the plant open loop
    # on the last command)
    max_catch_up: int = 50
    seed: int = 1


class McuEmulator:
    """
    Protocol engine of the emulated MCU.

    ``receive(bytes, now)`` and ``tick(now) -> bytes``.
    """

    def __init__(self, plant, calibration: Calibration, options: EmulatorOptions | None = None):
        self.plant = plant
        self.cal = calibration
        self.opt = options or EmulatorOptions()
        self.rng = random.Random(self.opt.seed)
        self.injector = FaultInjector(self.rng)
        self.decoder = FrameDecoder(version=self.opt.protocol_version)
        self.rx = {'shift': 0, 'pivot': 0, 'heartbeat': 0, 'hello_request': 0, 'acks_sent': 0,
                   'watchdog_trips': 0, 'rejected': 0}
        self.last_shift: P.ShiftCommand | None = None
        self.shift_watchdog = True
        self.pivot_watchdog = True
        self.boot(0.0, self.opt.boot_delay)

    @property
    def injected(self) -> dict:
        return self.injector.injected

    # boot / reset
    def boot(self, now: float, delay: float) -> None:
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

    # fault knobs (mosts_sim.mcu.faults) -------------------------------------------------
    def drop(self, count: int = 1):
        self.injector.drop(count)

    def flip(self, count: int = 1):
        self.injector.flip(count)

    def garbage(self, count: int = 1, length: int = P.MAX_ENCODED_FRAME + 16):
        self.injector.garbage(count, length)

    def delay(self, seconds: float, duration: float, now: float | None = None):
        """Hold every outgoing byte back by ``seconds`` for ``duration`` (order kept)."""
        self.injector.delay(seconds, duration, time.monotonic() if now is None else now)

    def stall(self, seconds: float, now: float | None = None):
        self.injector.stall(seconds, time.monotonic() if now is None else now)

    def reset(self, boot_delay: float = 0.0, now: float | None = None):
        self.injector.injected['resets'] += 1
        self.boot(time.monotonic() if now is None else now, boot_delay)

    # host -> MCU ----------------------------------------------------------------------
    def receive(self, data: bytes, now: float) -> bytes:
        if self.injector.stalled(now) or now < self.ready_at:
            return b''   # stalled or booting: bytes are lost
        out = bytearray()
        for f in self.decoder.feed(data):
            out += self._on_frame(f, now)
        return self.injector.through_delay(bytes(out), now)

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
        if now - self.t_shift > self.opt.command_timeout and not self.shift_watchdog:
            self.shift_watchdog = True
            self.rx['watchdog_trips'] += 1
            self.shift_mode, self.force = P.ShiftMode.HOLD, 0.0
            self.plant.set_shift_command(P.ShiftMode.HOLD, 0.0)
        if now - self.t_pivot > self.opt.pivot_command_timeout and not self.pivot_watchdog:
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

    def tick(self, now: float) -> bytes:
        """Advance the plant to ``now`` and return the bytes the MCU sends."""
        out = bytearray()
        if now < self.ready_at:
            return b''
        if not self.hello_sent:
            out += self._hello(now)       # boot complete: announce
        if self.injector.stalled(now):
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
            out += self.injector.telemetry(self._emit(self._telemetry()))
        return self.injector.through_delay(bytes(out), now)

    def time_to_next(self, now: float) -> float:
        """How long nothing is due (the runner waits at most this long)."""
        if now < self.ready_at:
            return min(0.01, self.ready_at - now)
        if self.injector.stalled(now):                     # hung: no busy loop
            return min(0.01, self.injector.stall_until - now)
        due = [0.01]
        release = self.injector.next_release()
        if release is not None:
            due.append(release - now)
        if self.next_telemetry is not None:
            due.append(self.next_telemetry - now)
        return max(0.0, min(due))

    def stats(self) -> dict:
        last = self.last_shift
        return {'injected': dict(self.injected), 'rx': dict(self.rx),
                'rx_decoder': self.decoder.stats.as_dict(), 'booted': self.hello_sent,
                'boot_id': self.boot_id, 'tx_seq': self.encoder.seq,
                'shift_mode': int(self.shift_mode), 'shifting_force': self.force,
                'last_shift': (None if last is None else
                               {'mode': int(last.mode), 'force': last.shifting_force}),
                'pivot_direction': self.pivot_dir,
                'shift_watchdog': self.shift_watchdog,
                'skipped_time': self.skipped_time, 'skips': self.skips}
