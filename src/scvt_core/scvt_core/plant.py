"""Simulated MOSTS plant: pure-Python core (no rclpy), fixed-step RK4 (paper's integrator).

What it models (SI units, radians):

* Drive motor at a held armature voltage (12 V default), Table 2 constants
  (:class:`scvt_core.motor.MotorModel`): L di/dt = e - R i - K_b w, K_t i at the shaft;
  the equivalent inertia J_eq (0.01 kg m^2, paper) is the input side (motor + S-CVT).
* S-CVT kinematics eq. 1 (:func:`scvt_core.model.speed_ratio`) and torque eq. 2: the
  ideal transmission carries power without loss, T_c w_in = T_out w_out. The wheel side
  (vehicle mass reflected to the wheels, m r_w^2; in a pivot the yaw inertia
  I_z (2 r_w / b)^2) is coupled to the input while the contacts stick:

      n = tan(theta) (r_i/r_o) / G,  w_wheel = n w_in      (constraint)
      T_c = [n^2 I_w T_net + n J I_w n' theta_dot w_in - n J T_L] / (J + n^2 I_w)

  (T_net = K_t i - friction - spin loss; T_L the wheel load). The ratio change does no
  work (nonholonomic constraint), so the drivetrain conserves energy exactly.
* Traction limit: when a contact would carry more than T_max = r mu_s N
  (:func:`scvt_core.model.traction_check`), it slips: it then transmits the kinetic
  friction of eq. 4 (Stribeck), the input and wheel sides move separately, and the
  slip power F dV is a loss. They re-stick when the slip velocity crosses zero and
  the stick torque is within the limit (a plastic merge; its energy is counted as a loss).
* Shifting dynamics eq. 3 (:func:`scvt_core.model.shift_dynamics`) driven by the shift
  command. The contact forces F_i, F_o fed to eq. 3 (``force_model``):
    'contact' (default) the forces the contacts actually carry, T_c/r_i and T_out/r_o,
              inertial parts included: what scvt_core.estimator estimates from the
              motor current and the shaft speeds, so the controller's model and the plant
              agree. With an ideal transmission F_i cos(theta) = F_o sin(theta) while the
              contacts stick (phi = theta), and eq. 3 reduces to theta_ddot = a22 F_s / D.
    'paper'   the paper's reading of F_i, F_o as given external forces: F_i the motor's
              net driving force (K_t i - losses)/r_i, F_o the load's reaction
              -T_L/(G r_o), inertia excluded; equal to the contact forces in steady drive,
              and the open loop is the saddle of eq. 14 about phi. A controller fed with
              the contact-force estimate sees the vehicle's inertia as a disturbance.
  MODE_HOLD locks theta (theta_dot = 0). The mechanical range and the actuator's rate
  limit (scvt.variator_angle_min/max, scvt.variator_rate_max) are hard stops.
* Losses (each can be switched off; all off = the paper's ideal case): spin loss at the
  six contacts (:func:`scvt_core.spin_loss.input_loss_torque`) and bearing friction
  (motor.friction_torque), both as resisting torques at the input shaft.
* Vehicle: planar pose from the two wheel speeds (:mod:`scvt_core.vehicle`), load
  torque (paper constant or rolling resistance) plus road grade.
* Pivot device: the switch motor swings the output shaft between the end stops in
  pivot.switch_time; at an end stop its current rises towards the stall current and the
  device switches itself off when it crosses pivot.current_limit (end_stop flag, held
  for ``end_stop_hold`` = 0.1 s, then cleared; the mode stays). While
  the shaft is between the stops (MOVING) the wheels are disengaged from the S-CVT.
* Sensors as the hardware has them (:meth:`Plant.sensors`): int32 encoder counts of the
  input and the two output shafts, the variator angle (quantised), armature voltage and
  current, pivot-switch current, with optional seeded Gaussian noise (off by default).
* Watchdog: HOLD when no shift command arrived for ``command_timeout`` (200 ms) of
  simulated time; the pivot motor stops when no pivot command came for 200 ms.
"""
from __future__ import annotations

import dataclasses
import math
import random
from dataclasses import dataclass

from scvt_core import model, spin_loss, vehicle
from scvt_core.motor import MotorModel
from scvt_core.params import MostsParams

__all__ = ['PlantOptions', 'PlantState', 'Sensors', 'Plant', 'MODE_FORCE', 'MODE_HOLD',
           'PIVOT_DRIVE', 'PIVOT_PIVOT', 'PIVOT_MOVING', 'DIRECTION_OFF',
           'DIRECTION_TO_PIVOT', 'DIRECTION_TO_DRIVE', 'FORCE_MODELS', 'wrap_int32']

# Same numbers as scvt_msgs (ShiftCommand, PivotSwitchState, PivotSwitchCommand)
MODE_FORCE, MODE_HOLD = 0, 1
PIVOT_DRIVE, PIVOT_PIVOT, PIVOT_MOVING = 0, 1, 2
DIRECTION_OFF, DIRECTION_TO_PIVOT, DIRECTION_TO_DRIVE = 0, 1, -1
FORCE_MODELS = ('paper', 'contact')
_SLIP_NONE, _SLIP_OUTPUT, _SLIP_INPUT = 0, 1, 2
# the shared equations the RK4 calls (bound once: module attribute lookups per stage add up)
_shift_accelerations = model.shift_accelerations
_wheel_speeds_to_twist = vehicle.wheel_speeds_to_twist
_integrate_pose = vehicle.integrate_pose
_INF = math.inf


def wrap_int32(n: int) -> int:
    """Two's-complement wrap of an integer count to int32 (as an MCU counter wraps)."""
    return ((int(n) + 2 ** 31) % 2 ** 32) - 2 ** 31


@dataclass(frozen=True)
class PlantOptions:
    step: float = 1e-3                  # RK4 step [s]
    losses: bool = False                # master switch; False = the paper's ideal case
    spin_loss: bool = True              # spin loss at the six contacts (if losses)
    bearing_friction: bool = True       # motor.friction_torque (if losses)
    spin_form: str = 'polar'            # scvt_core.spin_loss form
    traction_limit: bool = True         # slip above T_max = r mu_s N
    load_model: str = 'paper'           # vehicle.load_torque model
    force_model: str = 'contact'        # F_i, F_o fed to eq. 3 (see module docstring)
    voltage: float | None = None        # armature voltage [V]; None = motor.rated_voltage
    command_timeout: float = 0.2        # shift-command watchdog [s]
    pivot_command_timeout: float = 0.2  # pivot-command watchdog [s]
    # initial state
    initial_variator_angle: float = 0.0
    initial_motor_speed: float | None = None  # None = no-load steady state at `voltage`
    initial_pivot_mode: int = PIVOT_DRIVE
    # pivot switch: current time constant (motor electrical + mechanical) [s]. chosen
    pivot_current_tau: float = 0.03
    # how long pivot_switch/state reports end_stop after the current crossed the limit
    # (10 samples of the 100 Hz stream) [s]. chosen
    end_stop_hold: float = 0.1
    # sensors. Encoders: 512-line quadrature = 2048 counts/rev on the input and output
    # shafts; variator angle: 14-bit absolute encoder. chosen
    input_encoder_cpr: int = 2048
    output_encoder_cpr: int = 2048
    variator_angle_bits: int = 14
    current_noise: float = 0.0          # std dev [A]
    voltage_noise: float = 0.0          # std dev [V]
    angle_noise: float = 0.0            # std dev [rad]
    pivot_current_noise: float = 0.0    # std dev [A]
    seed: int = 0

    def __post_init__(self):
        def pos(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'PlantOptions.{name} must be finite and > 0, got {v!r}')

        for n in ('step', 'command_timeout', 'pivot_command_timeout', 'pivot_current_tau',
                  'end_stop_hold'):
            pos(n)
        if self.step > 0.01:
            raise ValueError(f'PlantOptions.step must be <= 10 ms (RK4 vs L/R = 0.85 ms), got {self.step}')
        for n in ('current_noise', 'voltage_noise', 'angle_noise', 'pivot_current_noise'):
            v = getattr(self, n)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'PlantOptions.{n} must be finite and >= 0, got {v!r}')
        if self.spin_form not in spin_loss.FORMS:
            raise ValueError(f'PlantOptions.spin_form must be one of {spin_loss.FORMS}')
        if self.load_model not in vehicle.LOAD_MODELS:
            raise ValueError(f'PlantOptions.load_model must be one of {vehicle.LOAD_MODELS}')
        if self.force_model not in FORCE_MODELS:
            raise ValueError(f'PlantOptions.force_model must be one of {FORCE_MODELS}')
        if self.voltage is not None and not (math.isfinite(self.voltage) and abs(self.voltage) <= 48):
            raise ValueError(f'PlantOptions.voltage must be finite, |V| <= 48, got {self.voltage}')
        if self.initial_pivot_mode not in (PIVOT_DRIVE, PIVOT_PIVOT):
            raise ValueError('PlantOptions.initial_pivot_mode must be PIVOT_DRIVE or PIVOT_PIVOT')
        for n in ('input_encoder_cpr', 'output_encoder_cpr', 'variator_angle_bits'):
            if not (isinstance(getattr(self, n), int) and getattr(self, n) > 0):
                raise ValueError(f'PlantOptions.{n} must be a positive integer')
        if self.initial_motor_speed is not None and not math.isfinite(self.initial_motor_speed):
            raise ValueError('PlantOptions.initial_motor_speed must be finite')
        if not math.isfinite(self.initial_variator_angle):
            raise ValueError('PlantOptions.initial_variator_angle must be finite')

    @property
    def ideal(self) -> bool:
        return not self.losses


@dataclass
class PlantState:
    """True state of the plant (SI). Energies are integrated by the same RK4."""
    t: float = 0.0
    variator_angle: float = 0.0
    variator_velocity: float = 0.0
    motor_speed: float = 0.0            # = S-CVT input speed [rad/s]
    armature_current: float = 0.0
    armature_voltage: float = 12.0
    input_angle: float = 0.0            # unwrapped [rad]
    output_speed_left: float = 0.0      # output shafts [rad/s] (= G * wheel speed)
    output_speed_right: float = 0.0
    wheel_speed_left: float = 0.0
    wheel_speed_right: float = 0.0
    wheel_angle_left: float = 0.0       # unwrapped [rad]
    wheel_angle_right: float = 0.0
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0
    yaw_rate: float = 0.0
    shift_mode: int = MODE_HOLD         # effective (after the watchdog)
    shifting_force: float = 0.0         # applied [N]
    watchdog: bool = True               # HOLD forced by missing commands
    at_angle_limit: bool = False
    input_force: float = 0.0            # F_i fed to eq. 3 [N]
    output_force: float = 0.0           # F_o fed to eq. 3 [N]
    input_torque: float = 0.0           # torque the input contact carries [Nm]
    output_torque: float = 0.0          # torque delivered to the output shafts (total) [Nm]
    motor_torque: float = 0.0           # K_t i [Nm]
    slip: bool = False
    traction_margin: float = 1.0
    pivot_mode: int = PIVOT_DRIVE
    pivot_position: float = 0.0         # 0 = drive end stop, 1 = pivot end stop
    pivot_motor_direction: int = 0
    pivot_current: float = 0.0
    end_stop: bool = False
    # energy accounts [J]
    electrical_energy: float = 0.0      # integral of e*i (signed)
    absolute_energy: float = 0.0        # integral of |e*i| (the paper's E)
    copper_loss: float = 0.0
    friction_loss: float = 0.0
    spin_loss: float = 0.0
    slip_loss: float = 0.0
    load_work: float = 0.0              # work against the wheel load (rolling, paper T_L)
    potential_energy: float = 0.0       # work against gravity on the grade
    impact_loss: float = 0.0            # re-stick merges / mode changes
    kinetic_energy: float = 0.0         # motor side + vehicle, now
    magnetic_energy: float = 0.0        # 1/2 L i^2, now


@dataclass
class Sensors:
    """What the hardware measures (and the MCU reports)."""
    t: float
    input_encoder: int                  # int32 counts, wrapping
    left_encoder: int                   # output shafts
    right_encoder: int
    variator_angle: float               # [rad], quantised (+ noise)
    armature_voltage: float
    armature_current: float
    pivot_current: float
    end_stop: bool
    pivot_mode: int
    pivot_motor_direction: int
    input_encoder_cpr: int = 2048
    output_encoder_cpr: int = 2048


def _stage_function(pl: 'Plant'):
    """The right-hand side of the RK4 for the parameters and options of plant ``pl``,
    with its constants bound as closure variables (the hot path: 4 calls per step; a
    closure reads them cheaper than the instance). The mode that is fixed during a step
    (engaged, frame, slip kind, HOLD, F_s, voltage) is read from the plant passed in
    (so a copy of a plant steps its own state). Returns ``derivs``:

        derivs(pl, i, w, th, thd, ww, want_outputs=False) ->
            (di, dw, dth, dthd, dww, P_el, |P_el|, P_copper, P_load, P_other)

    P_other = (P_friction, P_spin, P_slip, P_grade), or None where all four are 0 by
    configuration and mode (no losses, no grade, not slipping: the ideal case builds no
    tuple for them); with ``want_outputs`` also (T_m, T_c, T_out, F_i, F_o, cos th,
    sin th). dthd is then not evaluated (0.0): it depends on F_s, and step() evaluates it
    with the next step's command when it reuses these derivatives as its first stage."""
    m = pl.motor
    Kt, J, Ra, Kb, La = m.K_t, m.J, m.R_a, m.K_b, m.L_a
    k, G, TLmag, w_eps = pl._k, pl._G, pl._TLmag, pl._w_eps_load
    r_i, r_o, fric, spin, paper_forces = pl._r_i, pl._r_o, pl._friction, pl._spin, pl._paper_forces
    Iw_drive, Iw_pivot, Tgrade = pl._Iw_drive, pl._Iw_pivot, pl._Tgrade
    JIw_drive, JIw_pivot = J * Iw_drive, J * Iw_pivot
    neg_TLmag = -TLmag
    sp = pl._sp
    shift_c = pl._shift_c
    losses = bool(fric or spin)
    other = bool(losses or Tgrade)       # P_other needed whatever the slip state
    # (the constants of the branches the ideal, sticking case does not take: in tuples,
    # each closure variable costs every call)
    loss_c = (fric, spin, spin_loss.input_loss_torque_c,
              spin_loss.spin_constants(sp) if spin else None, pl._spin_form)
    # Stribeck friction of a slipping contact (eq. 4): N, 2 N, mu_k, mu_s - mu_k, V_str
    slip_c = (sp.normal_force, 2.0 * sp.normal_force, sp.mu_kinetic,
              sp.mu_static - sp.mu_kinetic, sp.stribeck_velocity)
    accel = model.shift_accelerations
    tanh, cos, sin = math.tanh, math.cos, math.sin

    def derivs(pl, i, w, th, thd, ww, want_outputs=False):
        Tm = Kt * i
        if losses:
            fric, spin, loss_torque, spin_c, spin_form = loss_c
            Tf = fric * tanh(w) if fric else 0.0
            Ts = loss_torque(th, w, spin_c, spin_form) if spin else 0.0
            Tnet = Tm - Tf - Ts
        else:
            Tf = Ts = 0.0
            Tnet = Tm                # = Tm - 0.0 - 0.0, exactly
        engaged = pl._mode_engaged
        if pl._frame_pivot:
            Iw, JIw, TLg = Iw_pivot, JIw_pivot, 0.0
        else:
            Iw, JIw, TLg = Iw_drive, JIw_drive, Tgrade
        TLc = neg_TLmag * tanh(ww / w_eps)           # = -TLmag * tanh(ww / w_eps)
        TL = TLc + TLg
        ct = cos(th)
        st = sin(th)
        kap = k * st / ct
        n = kap / G
        slip_kind = pl._slip_kind
        P_slip = 0.0
        if not engaged:
            Tc = Tout = 0.0
            dw = Tnet / J
            dww = TL / Iw
        elif slip_kind == _SLIP_NONE:
            dn = k / (ct * ct * G)
            nnI = n * n * Iw
            a = J + nnI
            kin = JIw * dn * thd * w
            Tc = (nnI * Tnet + n * kin - n * J * TL) / a
            Tout = (n * Iw * Tnet + kin - J * TL) / (G * a)
            dw = (Tnet - Tc) / J
            dww = n * dw + dn * thd * w
        else:
            N, N2, mu_k, dmu, v_str = slip_c
            if slip_kind == _SLIP_OUTPUT:
                dv = r_o * (kap * w - G * ww)
                F = N2 * (mu_k + dmu * math.exp(-(dv / v_str) ** 2))
                F = math.copysign(F, dv if dv != 0.0 else pl._slip_sign)
                Tout = r_o * F
                Tc = kap * Tout
            else:
                dv = r_i * (w - (G * ww / kap if kap != 0.0 else 0.0))
                F = N * (mu_k + dmu * math.exp(-(dv / v_str) ** 2))
                F = math.copysign(F, dv if dv != 0.0 else pl._slip_sign)
                Tc = r_i * F
                Tout = Tc / kap if kap != 0.0 else 0.0
            P_slip = F * dv
            dw = (Tnet - Tc) / J
            dww = (G * Tout + TL) / Iw
        V = pl._V
        di = (V - Ra * i - Kb * w) / La
        # forces of eq. 3
        if paper_forces:
            Fi = Tnet / r_i
            Fo = (-TL / (G * r_o)) if engaged else 0.0
        else:
            Fi = Tc / r_i
            Fo = Tout / r_o
        vi = V * i
        P_other = (Tf * w, Ts * w, P_slip, -TLg * ww) if (other or slip_kind) else None
        if want_outputs:
            return (di, dw, 0.0 if pl._hold else thd, 0.0, dww, vi, abs(vi), Ra * i * i,
                    -TLc * ww, P_other, Tm, Tc, Tout, Fi, Fo, ct, st)
        if pl._hold:
            return (di, dw, 0.0, 0.0, dww, vi, abs(vi), Ra * i * i, -TLc * ww, P_other)
        return (di, dw, thd, accel(th, pl._Fs, Fi, Fo, shift_c, ct, st)[0], dww, vi, abs(vi),
                Ra * i * i, -TLc * ww, P_other)

    return derivs


class Plant:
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
        self._pp = p.pivot
        self._pivot_timeout = o.pivot_command_timeout + 1e-12
        self._shift_timeout = o.command_timeout + 1e-12
        self._pivot_gain = min(1.0, o.step / o.pivot_current_tau)
        self._end_stop_hold = o.end_stop_hold
        self._magnetic_energy = self.motor.magnetic_energy
        self._half_J = 0.5 * self.motor.J
        self._half_Iw_drive, self._half_Iw_pivot = 0.5 * self._Iw_drive, 0.5 * self._Iw_pivot
        # the RK4 right-hand side (derivatives and stage powers), constants bound
        self._derivs = _stage_function(self)

    def set_voltage(self, voltage: float) -> None:
        """Armature voltage [V] (held by the supply)."""
        if not (isinstance(voltage, (int, float)) and math.isfinite(voltage) and abs(voltage) <= 48):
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
        self._t_pivot_cmd = -math.inf
        self._pivot_cmd = DIRECTION_OFF
        self._pivot_latched = 0          # direction whose end stop cut the motor off
        self._t_end_stop = -math.inf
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
        w0 = (self.motor.steady_state_speed(self._V, self._friction)
              if o.initial_motor_speed is None else o.initial_motor_speed)
        th0 = o.initial_variator_angle if variator_angle is None else variator_angle
        self.set_state(th0, variator_velocity, w0 if motor_speed is None else motor_speed,
                       x, y, yaw)

    def set_state(self, variator_angle: float, variator_velocity: float, motor_speed: float,
                  x: float, y: float, yaw: float) -> None:
        """Set theta, theta_dot, motor speed and pose (service plant/set_state). The wheels
        take the speed the ratio gives (contacts sticking); the current its steady value."""
        vals = dict(variator_angle=variator_angle, variator_velocity=variator_velocity,
                    motor_speed=motor_speed, x=x, y=y, yaw=yaw)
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
            raise ValueError(f'set_state: motor_speed {motor_speed} beyond twice the no-load speed')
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
        self._update_outputs(self._derivs(self, s.armature_current, s.motor_speed, s.variator_angle,
                                          s.variator_velocity, self._ww, True))
        self._stored0 = s.kinetic_energy + s.magnetic_energy
        self._energy0 = (s.electrical_energy, s.copper_loss, s.friction_loss, s.spin_loss,
                         s.slip_loss, s.impact_loss, s.load_work, s.potential_energy)

    # ------------------------------------------------------------------ commands
    @property
    def last_shift_command_time(self) -> float:
        """Simulated time [s] the last shift command was taken (-inf: none yet); the
        watchdog holds once ``command_timeout`` has passed since."""
        return self._t_shift_cmd

    def set_shift_command(self, mode: int, shifting_force: float = 0.0) -> None:
        """ShiftCommand: MODE_FORCE with F_s [N] (saturated to scvt.shifting_force_max) or
        MODE_HOLD. Bad input raises ValueError and puts the actuator in HOLD."""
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
        """PivotSwitchCommand direction: +1 to pivot, -1 to drive, 0 off."""
        if direction not in (DIRECTION_OFF, DIRECTION_TO_PIVOT, DIRECTION_TO_DRIVE):
            self._pivot_cmd = DIRECTION_OFF
            raise ValueError(f'pivot command: unknown direction {direction!r} (OFF applied)')
        if direction != DIRECTION_OFF and direction != self._pivot_latched:
            # a new swing: the latched end-stop flag of the last one clears at once
            self.state.end_stop = False
        self._pivot_cmd = int(direction)
        self._t_pivot_cmd = self.state.t

    # ------------------------------------------------------------------ helpers
    def _engaged(self) -> bool:
        return self.state.pivot_mode != PIVOT_MOVING

    def _n(self, th):
        return self._k * math.tan(th) / self._G

    # ------------------------------------------------------------------ integration
    def step(self, dt: float | None = None) -> PlantState:
        """One RK4 step (default options.step). Returns the state."""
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
        self._pivot_step(h)
        engaged = self._mode_engaged = s.pivot_mode != PIVOT_MOVING     # = self._engaged()
        i, w, th, thd, ww = s.armature_current, s.motor_speed, s.variator_angle, s.variator_velocity, self._ww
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
        E = None     # (the stage powers are integrated into the energy accounts below)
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
                dv1 = self._slip_velocity(w, th, ww)
                if dv1 == 0.0 or (dv0 > 0) != (dv1 > 0) or abs(dv1) < 1e-7:
                    w, ww = self._merge(w, ww, th, E)
                    self._slip_kind = _SLIP_NONE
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
                self._slip_kind = (_SLIP_INPUT if Tc / self._Tmax_in > Tout / self._Tmax_out
                                   else _SLIP_OUTPUT)
                # direction of the friction while the slip velocity is still zero: that of
                # the torque the sticking contact could not carry
                self._slip_sign = math.copysign(1.0, s.input_torque if self._slip_kind == _SLIP_INPUT
                                                else s.output_torque)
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

    def _slip_velocity(self, w, th, ww):
        sp = self.params.scvt
        kap = self._k * math.tan(th)
        if self._slip_kind == _SLIP_INPUT:
            return sp.input_contact_radius * (w - (self._G * ww / kap if kap else 0.0))
        return sp.output_contact_radius * (kap * w - self._G * ww)

    def _iw(self):
        return self._Iw_pivot if self._frame_pivot else self._Iw_drive

    def _merge(self, w, ww, th, E):
        """Plastic re-stick: conserve (J w + n I_w ww) along the constraint."""
        J, Iw, n = self.motor.J, self._iw(), self._n(th)
        ke0 = 0.5 * J * w * w + 0.5 * Iw * ww * ww
        w1 = (J * w + n * Iw * ww) / (J + n * n * Iw)
        ww1 = n * w1
        ke1 = 0.5 * J * w1 * w1 + 0.5 * Iw * ww1 * ww1
        self.state.impact_loss += ke0 - ke1
        return w1, ww1

    def _update_outputs(self, out):
        s = self.state
        s.armature_voltage = self._V
        s.motor_torque = out[10]
        s.input_torque = Tc = out[11]
        s.output_torque = Tout = out[12]
        s.input_force = out[13]
        s.output_force = out[14]
        ww = self._ww
        G = self._G
        # (sign_l * ww with sign_l = -1.0 in the pivot frame, +1.0 else: exact)
        if self._frame_pivot:
            wl, half_Iw = -ww, self._half_Iw_pivot            # = self._iw() / 2
        else:
            wl, half_Iw = ww, self._half_Iw_drive
        s.wheel_speed_right = ww
        s.wheel_speed_left = wl
        s.output_speed_right = G * ww
        s.output_speed_left = G * wl
        s.v, s.yaw_rate = _wheel_speeds_to_twist(wl, ww, self._vp)
        s.slip = slip = self._slip_kind != _SLIP_NONE
        if s.pivot_mode != PIVOT_MOVING:     # = self._engaged()
            # 1 - |T|/T_max of the most loaded contact (model.traction_check's margin;
            # the two output discs share T_out, limits from model.traction_limit)
            m_in, m_out = abs(Tc) / self._Tmax_in, abs(Tout) / self._Tmax_out
            margin = 1.0 - (m_out if m_out > m_in else m_in)        # = max(m_in, m_out)
            # slipping: the contact carries only kinetic friction; report the margin < 0
            s.traction_margin = -abs(margin) if slip else margin
        else:
            s.traction_margin = 1.0
        s.kinetic_energy = self._half_J * s.motor_speed ** 2 + half_Iw * ww ** 2
        s.magnetic_energy = self._magnetic_energy(s.armature_current)

    # ------------------------------------------------------------------ pivot device
    def _pivot_step(self, h):
        s = self.state
        t = s.t
        if t - self._t_pivot_cmd > self._pivot_timeout:
            self._pivot_cmd = DIRECTION_OFF
        d = self._pivot_cmd
        latched = self._pivot_latched
        if d != latched:
            latched = self._pivot_latched = 0 if d != 0 else latched
        on = d != 0 and latched != d
        pos = s.pivot_position
        # first-order current: gain min(1, h / tau), computed once for the default step
        a = self._pivot_gain if h == self._h else min(1.0, h / self.options.pivot_current_tau)
        pc = s.pivot_current
        if on:
            pp = self._pp
            at_stop = (d > 0 and pos >= 1.0) or (d < 0 and pos <= 0.0)
            if at_stop:
                target = pp.stall_current
            else:
                target = pp.running_current
                pos = pos + d * h / pp.switch_time
                if pos > 1.0 - 1e-9:
                    pos = 1.0
                elif pos < 1e-9:
                    pos = 0.0
                s.pivot_position = pos
                s.end_stop = False
            s.pivot_current = pc = pc + (target - pc) * a
            if pc >= pp.current_limit and target == pp.stall_current:
                s.end_stop = True
                self._t_end_stop = t
                self._pivot_latched = d      # the device cuts its motor at the current limit
                on = False
            elif s.end_stop and t - self._t_end_stop > self._end_stop_hold:
                s.end_stop = False
        else:
            s.pivot_current = pc + (0.0 - pc) * a        # target 0
            if s.end_stop and t - self._t_end_stop > self._end_stop_hold:
                # the flag reports the crossing for end_stop_hold, then clears: a stale
                # flag must not be mistaken for the end stop of the next swing
                s.end_stop = False
            s.pivot_motor_direction = 0
            # the position did not move: the mode and the frame are those the last call
            # (or reset()) derived from it, nothing below would change
            return
        s.pivot_motor_direction = d if on else 0
        old_engaged = s.pivot_mode != PIVOT_MOVING
        if pos <= 0.0:
            s.pivot_mode = pm = PIVOT_DRIVE
        elif pos >= 1.0:
            s.pivot_mode = pm = PIVOT_PIVOT
        else:
            s.pivot_mode = pm = PIVOT_MOVING
        if pm != PIVOT_MOVING:
            new_frame = pm == PIVOT_PIVOT
            if new_frame != self._frame_pivot:
                # the wheel coordinate changes meaning: whatever motion is left is lost
                s.impact_loss += 0.5 * self._iw() * self._ww ** 2
                self._ww = 0.0
                self._frame_pivot = new_frame
            if not old_engaged:
                # engaging: stick if the speeds match, else slip until they do
                n = self._n(s.variator_angle)
                if abs(n * s.motor_speed - self._ww) > 1e-6:
                    self._slip_kind = _SLIP_OUTPUT if self._slip_enabled else _SLIP_NONE
                    if not self._slip_enabled:
                        E = None
                        s.motor_speed, self._ww = self._merge(s.motor_speed, self._ww,
                                                              s.variator_angle, E)

    # ------------------------------------------------------------------ sensors
    def sensors(self) -> Sensors:
        """What the hardware measures, with the options' seeded noise."""
        s, o = self.state, self.options
        g = self._rng.gauss
        G = self._G

        def counts(angle, cpr):
            return wrap_int32(math.floor(angle / (2.0 * math.pi) * cpr))

        ang = s.variator_angle + (g(0.0, o.angle_noise) if o.angle_noise else 0.0)
        ang = round(ang / self._angle_q) * self._angle_q
        return Sensors(
            t=s.t,
            input_encoder=counts(s.input_angle, o.input_encoder_cpr),
            left_encoder=counts(G * s.wheel_angle_left, o.output_encoder_cpr),
            right_encoder=counts(G * s.wheel_angle_right, o.output_encoder_cpr),
            variator_angle=ang,
            armature_voltage=s.armature_voltage + (g(0.0, o.voltage_noise) if o.voltage_noise else 0.0),
            armature_current=s.armature_current + (g(0.0, o.current_noise) if o.current_noise else 0.0),
            pivot_current=s.pivot_current + (g(0.0, o.pivot_current_noise) if o.pivot_current_noise else 0.0),
            end_stop=s.end_stop, pivot_mode=s.pivot_mode,
            pivot_motor_direction=s.pivot_motor_direction,
            input_encoder_cpr=o.input_encoder_cpr, output_encoder_cpr=o.output_encoder_cpr)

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
