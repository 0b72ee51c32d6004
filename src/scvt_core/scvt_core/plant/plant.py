"""
The simulated robot, :class:`Plant`: a fixed-step RK4 of the drivetrain.

It composes the contact dynamics (:mod:`.dynamics`), the pivot switch (:mod:`.pivot`),
the sensors (:mod:`.state`) and the command watchdogs. What it models:
:mod:`scvt_core.plant`.
"""
from __future__ import annotations

import dataclasses
import math
import random

from scvt_core import model, spin_loss, vehicle
from scvt_core.hardware import HardwareSample
from scvt_core.motor import MotorModel
from scvt_core.params import MostsParams

from .dynamics import ContactDynamics, stage_function
from .options import (MODE_FORCE, MODE_HOLD, PIVOT_DRIVE, PIVOT_MOVING, PIVOT_PIVOT,
                      PlantOptions, SLIP_NONE)
from .pivot import PivotSwitch
from .state import measure, PlantState, Sensors

__all__ = ['Plant']

# the shared equations the RK4 calls (bound once: module attribute lookups per stage add up)
_shift_accelerations = model.shift_accelerations
_wheel_speeds_to_twist = vehicle.wheel_speeds_to_twist
_integrate_pose = vehicle.integrate_pose
_INF = math.inf
_SLIP_NONE = SLIP_NONE


class Plant(ContactDynamics):
    """The simulated robot. ``step()`` advances one RK4 step of ``options.step``."""

    def __init__(self, params: MostsParams | None = None, options: PlantOptions | None = None):
        self.params = params or MostsParams.default()
        self.options = options or PlantOptions()
        self._setup()
        self.reset()

    # ------------------------------------------------------------------ configuration
    def _setup(self):
        p, o = self.params, self.options
        sp, vp = p.scvt, p.vehicle
        self.motor = MotorModel(p.motor)
        self._V = p.motor.rated_voltage if o.voltage is None else float(o.voltage)
        self._k = sp.input_contact_radius / sp.output_contact_radius
        self._G = vp.wheel_gear_ratio
        self._Iw_drive = vehicle.wheel_inertia(vp)
        self._Iw_pivot = vp.yaw_inertia * (2.0 * vp.wheel_radius / vp.track_width) ** 2
        self._TLmag = (vp.load_torque if o.load_model == 'paper' else vehicle.rolling_torque(vp))
        self._Tgrade = vehicle.grade_torque(vp)
        self._w_eps_load = vehicle.load_smoothing_speed()
        self._friction = p.motor.friction_torque if (o.losses and o.bearing_friction) else 0.0
        self._spin = bool(o.losses and o.spin_loss)
        self._slip_enabled = o.traction_limit
        self._Tmax_in = model.traction_limit(sp, sp.input_contact_radius)
        self._Tmax_out = 2.0 * model.traction_limit(sp, sp.output_contact_radius)  # two discs
        self._rng = random.Random(o.seed)
        self._sp = sp
        self._vp = vp
        self._r_i, self._r_o = sp.input_contact_radius, sp.output_contact_radius
        self._spin_form = o.spin_form
        self._paper_forces = o.force_model == 'paper'
        self._angle_q = 2.0 * math.pi / (2 ** o.variator_angle_bits)
        self._shift_c = model.shift_coefficients(sp)
        self._theta_min, self._theta_max = sp.variator_angle_min, sp.variator_angle_max
        self._rate_max = sp.variator_rate_max
        self._fs_max = sp.shifting_force_max
        self._h = o.step
        self._shift_timeout = o.command_timeout + 1e-12
        self._magnetic_energy = self.motor.magnetic_energy
        self._half_J = 0.5 * self.motor.J
        self._half_Iw_drive, self._half_Iw_pivot = 0.5 * self._Iw_drive, 0.5 * self._Iw_pivot
        self._pivot = PivotSwitch(p.pivot, o)
        # the RK4 right-hand side (derivatives and stage powers), constants bound
        self._derivs = stage_function(self)

    def set_voltage(self, voltage: float) -> None:
        """Armature voltage [V] (held by the supply)."""
        if not (isinstance(voltage, (int, float)) and math.isfinite(voltage)
                and abs(voltage) <= 48):
            raise ValueError(f'armature voltage must be finite, |V| <= 48, got {voltage!r}')
        self._V = float(voltage)

    # ------------------------------------------------------------------ state
    def reset(self, variator_angle: float | None = None, variator_velocity: float = 0.0,
              motor_speed: float | None = None, x: float = 0.0, y: float = 0.0,
              yaw: float = 0.0, pivot_mode: int | None = None) -> None:
        """Back to the initial state (from the options), with optional overrides."""
        o = self.options
        self.state = PlantState(armature_voltage=self._V)
        self._t_shift_cmd = -math.inf
        self._cmd_mode, self._cmd_force = MODE_HOLD, 0.0
        self._pivot.reset()
        pm = o.initial_pivot_mode if pivot_mode is None else pivot_mode
        if pm not in (PIVOT_DRIVE, PIVOT_PIVOT):
            raise ValueError('pivot_mode must be PIVOT_DRIVE (0) or PIVOT_PIVOT (1)')
        s = self.state
        s.pivot_mode = pm
        s.pivot_position = 1.0 if pm == PIVOT_PIVOT else 0.0
        self._frame_pivot = pm == PIVOT_PIVOT
        self._slip_kind = _SLIP_NONE
        self._slip_sign = 1.0
        self._ww = 0.0
        self._hold, self._Fs, self._mode_engaged = True, 0.0, True
        self._cache = None
        th0 = o.initial_variator_angle if variator_angle is None else variator_angle
        w0 = self.running_speed(th0) if o.initial_motor_speed is None else o.initial_motor_speed
        self.set_state(th0, variator_velocity, w0 if motor_speed is None else motor_speed,
                       x, y, yaw)

    def running_speed(self, variator_angle: float = 0.0) -> float:
        """
        Return the motor's steady speed at the held voltage with the wheels at rest.

        No load but the losses that are on (bearing friction, the spin loss at this variator
        angle). The motor always runs, so a mission starts from it.
        """
        w = self.motor.steady_state_speed(self._V, self._friction)
        if not self._spin:
            return w
        sc = spin_loss.spin_constants(self.params.scvt)
        for _ in range(20):     # the spin torque changes slowly with the speed: converges
            t = spin_loss.input_loss_torque_c(variator_angle, w, sc, self._spin_form)
            w_next = self.motor.steady_state_speed(self._V, self._friction + t)
            if abs(w_next - w) < 1e-9:
                break
            w = w_next
        return w_next

    def set_state(self, variator_angle: float, variator_velocity: float, motor_speed: float,
                  x: float, y: float, yaw: float) -> None:
        """
        Set theta, theta_dot, motor speed and pose (service plant/set_state).

        The wheels take the speed the ratio gives (contacts sticking); the current its steady
        value.
        """
        vals = {'variator_angle': variator_angle, 'variator_velocity': variator_velocity,
                'motor_speed': motor_speed, 'x': x, 'y': y, 'yaw': yaw}
        for k, v in vals.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f'set_state: {k} must be a finite number, got {v!r}')
        sp = self.params.scvt
        if not sp.variator_angle_min <= variator_angle <= sp.variator_angle_max:
            raise ValueError(f'set_state: variator_angle {variator_angle} outside '
                             f'[{sp.variator_angle_min}, {sp.variator_angle_max}]')
        if abs(variator_velocity) > sp.variator_rate_max:
            raise ValueError(f'set_state: |variator_velocity| > {sp.variator_rate_max}')
        if abs(motor_speed) > 2.0 * self.motor.no_load_speed(max(abs(self._V), 1.0)):
            raise ValueError(f'set_state: motor_speed {motor_speed} beyond twice the '
                             'no-load speed')
        s = self.state
        self._cache = None
        s.variator_angle, s.variator_velocity = float(variator_angle), float(variator_velocity)
        s.motor_speed = float(motor_speed)
        s.x, s.y = float(x), float(y)
        s.yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        self._slip_kind = _SLIP_NONE
        self._ww = self._n(s.variator_angle) * s.motor_speed if self._engaged() else 0.0
        # current with di/dt = 0 at this speed (no electrical transient at the start)
        s.armature_current = self.motor.steady_state_current(self._V, s.motor_speed)
        self._mode_engaged = self._engaged()
        self._update_outputs(self._derivs(self, s.armature_current, s.motor_speed,
                                          s.variator_angle, s.variator_velocity, self._ww,
                                          True))
        self._stored0 = s.kinetic_energy + s.magnetic_energy
        self._energy0 = (s.electrical_energy, s.copper_loss, s.friction_loss, s.spin_loss,
                         s.slip_loss, s.impact_loss, s.load_work, s.potential_energy)

    # ------------------------------------------------------------------ commands
    @property
    def last_shift_command_time(self) -> float:
        """
        Return the simulated time [s] the last shift command was taken (-inf: none yet).

        The watchdog holds once ``command_timeout`` has passed since.
        """
        return self._t_shift_cmd

    def set_shift_command(self, mode: int, shifting_force: float = 0.0) -> None:
        """
        Take a ShiftCommand: MODE_FORCE with F_s [N] or MODE_HOLD.

        F_s is saturated to scvt.shifting_force_max. Bad input raises ValueError and puts the
        actuator in HOLD.
        """
        f = shifting_force
        if mode == MODE_FORCE and type(f) is float and -_INF < f < _INF:
            # fast path (a finite float force, the 1 kHz loop's case) of the tests below
            fmax = self._fs_max
            # = min(max(f, -fmax), fmax), without the builtin calls
            self._cmd_force = -fmax if -fmax > f else (fmax if fmax < f else f)
            self._cmd_mode = mode
            self._t_shift_cmd = self.state.t
            return
        if mode not in (MODE_FORCE, MODE_HOLD):
            self._cmd_mode = MODE_HOLD
            raise ValueError(f'shift command: unknown mode {mode!r} (HOLD applied)')
        if mode == MODE_FORCE:
            if not ((type(shifting_force) is float          # fast path of the same test
                     or (not isinstance(shifting_force, bool)
                         and isinstance(shifting_force, (int, float))))
                    and math.isfinite(shifting_force)):
                self._cmd_mode = MODE_HOLD
                raise ValueError(f'shift command: shifting_force must be finite, got '
                                 f'{shifting_force!r} (HOLD applied)')
            fmax = self._fs_max
            f = float(shifting_force)
            # = min(max(f, -fmax), fmax), without the builtin calls
            self._cmd_force = -fmax if -fmax > f else (fmax if fmax < f else f)
        else:
            self._cmd_force = 0.0
        self._cmd_mode = mode
        self._t_shift_cmd = self.state.t

    def set_pivot_command(self, direction: int) -> None:
        """
        Take a PivotSwitchCommand direction: +1 to pivot, -1 to drive, 0 off.

        Bad input raises ValueError and turns the switch motor off.
        """
        self._pivot.command(direction, self.state)

    def _engaged(self) -> bool:
        return self.state.pivot_mode != PIVOT_MOVING

    # ------------------------------------------------------------------ integration
    def step(self, dt: float | None = None) -> PlantState:
        """Advance one RK4 step of ``dt`` (default options.step) and return the state."""
        if dt is None:
            h = self._h                  # options.step, checked by PlantOptions
        else:
            h = float(dt)
            if not (math.isfinite(h) and 0 < h <= 0.01):
                raise ValueError(f'step: dt must be in (0, 0.01] s, got {dt!r}')
        s = self.state
        # the shift command after the watchdog (HOLD when none came for command_timeout)
        if s.t - self._t_shift_cmd > self._shift_timeout:
            mode, Fs, wd = MODE_HOLD, 0.0, True
        else:
            mode, Fs, wd = self._cmd_mode, self._cmd_force, False
        hold = self._hold = mode == MODE_HOLD
        self._Fs = Fs
        s.shift_mode, s.shifting_force, s.watchdog = mode, (0.0 if hold else Fs), wd
        pm0 = self._pivot.step(s, h)        # the mode before the step if the switch ran
        if pm0 is not None and s.pivot_mode != PIVOT_MOVING:
            self._pivot_engage(pm0)
        engaged = self._mode_engaged = s.pivot_mode != PIVOT_MOVING     # = self._engaged()
        i, w, th, thd, ww = (s.armature_current, s.motor_speed, s.variator_angle,
                             s.variator_velocity, self._ww)
        w0 = w
        if hold:
            thd = 0.0
        f = self._derivs
        slip0 = self._slip_kind
        frame = self._frame_pivot
        V = self._V
        dv0 = self._slip_velocity(w, th, ww) if slip0 else 0.0
        h2 = 0.5 * h
        c = self._cache
        if c is not None and c[0] == (i, w, th, thd, ww, engaged, frame, slip0, V):
            # first stage = the end of the last step (only theta_ddot depends on F_s / HOLD)
            (di1, dw1, _, _, dww1, a0, a1, a2, a6, ao,
             _, _, _, Fi1, Fo1, ct1, st1) = c[1]
            dth1 = thd
            dthd1 = 0.0 if hold else _shift_accelerations(th, Fs, Fi1, Fo1, self._shift_c,
                                                          ct1, st1)[0]
        else:
            di1, dw1, dth1, dthd1, dww1, a0, a1, a2, a6, ao = f(self, i, w, th, thd, ww)
        # (the stage speeds w_k, ww_k are kept: the shaft angles integrate them below)
        (di2, dw2, dth2, dthd2, dww2, b0, b1, b2, b6, bo) = f(
            self, i + h2 * di1, w_2 := w + h2 * dw1, th + h2 * dth1, thd + h2 * dthd1,
            ww_2 := ww + h2 * dww1)
        (di3, dw3, dth3, dthd3, dww3, c0, c1, c2, c6, co) = f(
            self, i + h2 * di2, w_3 := w + h2 * dw2, th + h2 * dth2, thd + h2 * dthd2,
            ww_3 := ww + h2 * dww2)
        (di4, dw4, dth4, dthd4, dww4, d0, d1, d2, d6, do) = f(
            self, i + h * di3, w_4 := w + h * dw3, th + h * dth3, thd + h * dthd3,
            ww_4 := ww + h * dww3)
        h6 = h / 6.0
        i += h6 * (di1 + 2.0 * di2 + 2.0 * di3 + di4)
        w += h6 * (dw1 + 2.0 * dw2 + 2.0 * dw3 + dw4)
        th += h6 * (dth1 + 2.0 * dth2 + 2.0 * dth3 + dth4)
        thd += h6 * (dthd1 + 2.0 * dthd2 + 2.0 * dthd3 + dthd4)
        dq_w = h6 * (ww + 2.0 * ww_2 + 2.0 * ww_3 + ww_4)
        ww += h6 * (dww1 + 2.0 * dww2 + 2.0 * dww3 + dww4)
        dq_in = h6 * (w0 + 2.0 * w_2 + 2.0 * w_3 + w_4)
        # actuator hard stops: mechanical range and rate limit (inelastic)
        at_limit = False
        if hold:
            thd = 0.0
        if th > self._theta_max:
            th, thd, at_limit = self._theta_max, min(thd, 0.0), True
        elif th < self._theta_min:
            th, thd, at_limit = self._theta_min, max(thd, 0.0), True
        s.at_angle_limit = at_limit
        rate_max = self._rate_max
        if thd > rate_max or -thd > rate_max:            # = abs(thd) > rate_max
            thd = math.copysign(rate_max, thd)
        # contact mode bookkeeping (between steps; the RK4 stages keep the mode fixed)
        if engaged:
            if self._slip_kind == _SLIP_NONE:
                n = self._n(th)
                ww_c = n * w
                if ww != ww_c:   # RK4 drift off the constraint (or a hard stop): project
                    # the wheel-side kinetic energy the projection takes away
                    half_Iw = self._half_Iw_pivot if frame else self._half_Iw_drive  # = _iw()/2
                    s.impact_loss += half_Iw * (ww * ww - (n * w) ** 2)
                    ww = ww_c
            else:
                w, ww = self._restick(w, th, ww, dv0)
        s.t += h
        s.armature_current, s.motor_speed = i, w
        s.variator_angle, s.variator_velocity = th, thd
        self._ww = ww
        s.input_angle += dq_in
        # wheels and pose
        sign_l = -1.0 if frame else 1.0
        s.wheel_angle_right += dq_w
        s.wheel_angle_left += sign_l * dq_w
        v_mean, r_mean = _wheel_speeds_to_twist(sign_l * dq_w / h, dq_w / h, self._vp)
        s.x, s.y, s.yaw = _integrate_pose(s.x, s.y, s.yaw, v_mean, r_mean, h)
        s.electrical_energy += h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        s.absolute_energy += h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        s.copper_loss += h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        s.load_work += h6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
        # (an account whose stage powers are all exactly 0.0 in this configuration or step
        # -- no friction, no spin loss, no slip, no grade -- would only add 0.0; the stages
        # then give no P_other)
        if ao is not None:
            if self._friction:
                s.friction_loss += h6 * (ao[0] + 2.0 * bo[0] + 2.0 * co[0] + do[0])
            if self._spin:
                s.spin_loss += h6 * (ao[1] + 2.0 * bo[1] + 2.0 * co[1] + do[1])
            if slip0:
                s.slip_loss += h6 * (ao[2] + 2.0 * bo[2] + 2.0 * co[2] + do[2])
            if self._Tgrade:
                s.potential_energy += h6 * (ao[3] + 2.0 * bo[3] + 2.0 * co[3] + do[3])
        slip1 = self._slip_kind
        out = f(self, i, w, th, thd, ww, True)
        self._update_outputs(out)
        self._cache = ((i, w, th, thd, ww, engaged, frame, slip1, V), out)
        # slip onset (decided on the state at the end of the step, applied next step)
        if engaged and slip1 == _SLIP_NONE and self._slip_enabled:
            Tc, Tout = abs(s.input_torque), abs(s.output_torque)
            if Tc > self._Tmax_in or Tout > self._Tmax_out:
                self._start_slip(Tc, Tout)
                # report what the slipping contact really carries (friction, not the demand)
                out = f(self, i, w, th, thd, ww, True)
                self._update_outputs(out)
                self._cache = ((i, w, th, thd, ww, engaged, frame,
                                self._slip_kind, V), out)
        return s

    def advance(self, duration: float) -> PlantState:
        """Integrate ``duration`` seconds in steps of options.step."""
        n = int(round(duration / self.options.step))
        for _ in range(n):
            self.step()
        return self.state

    # ------------------------------------------------------------------ sensors
    def sensors(self) -> Sensors:
        """Return what the hardware measures, with the options' seeded noise."""
        return measure(self.state, self.options, self._rng, self._G, self._angle_q)

    def hardware_sample(self, stamp: float) -> HardwareSample:
        """
        Return what the simulated hardware interface publishes for the current state.

        Stamped ``stamp`` [s]: the sensor values where the hardware has sensors (armature
        voltage and current, pivot-switch current: one :meth:`sensors` reading, with the
        options' noise), the true state elsewhere.
        """
        s, m = self.state, self.sensors()
        d = s.pivot_motor_direction
        return HardwareSample(
            stamp=float(stamp), variator_angle=s.variator_angle,
            variator_velocity=s.variator_velocity, input_speed=s.motor_speed,
            left_output_speed=s.output_speed_left, right_output_speed=s.output_speed_right,
            armature_voltage=m.armature_voltage, armature_current=m.armature_current,
            input_angle=s.input_angle, left_wheel_angle=s.wheel_angle_left,
            right_wheel_angle=s.wheel_angle_right, left_wheel_speed=s.wheel_speed_left,
            right_wheel_speed=s.wheel_speed_right, x=s.x, y=s.y, yaw=s.yaw,
            linear_velocity=s.v, yaw_rate=s.yaw_rate, pivot_mode=s.pivot_mode,
            pivot_motor_on=d != 0, pivot_direction=d, pivot_current=m.pivot_current,
            end_stop=s.end_stop, slip=s.slip, input_force=s.input_force,
            output_force=s.output_force, traction_margin=s.traction_margin)

    # ------------------------------------------------------------------ energy balance
    def energy_balance(self) -> dict:
        """Terms of  E_el = dKE + dE_mag + losses + load work + potential  [J]."""
        s = self.state
        e0 = self._energy0
        out = {'electrical': s.electrical_energy - e0[0],
               'stored': s.kinetic_energy + s.magnetic_energy - self._stored0,
               'copper': s.copper_loss - e0[1], 'friction': s.friction_loss - e0[2],
               'spin': s.spin_loss - e0[3], 'slip': s.slip_loss - e0[4],
               'impact': s.impact_loss - e0[5], 'load': s.load_work - e0[6],
               'potential': s.potential_energy - e0[7]}
        out['residual'] = out['electrical'] - sum(v for k, v in out.items() if k != 'electrical')
        return out

    def copy_state(self) -> PlantState:
        return dataclasses.replace(self.state)
