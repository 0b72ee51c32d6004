"""
The energy model of a plan (pure Python).

It is what the least-energy optimisation (:mod:`scvt_core.planning.optimal`) minimises and
its report (:mod:`scvt_core.planning.optimal_report`) shows.

The drive motor at the held voltage turns the wheels through the ideal S-CVT (the
computed-torque model of :class:`~scvt_core.planning.predictor.MotorSpeedPredictor`,
steady-state current) and, with ``losses``, also carries the spin loss of the six
contacts at the variator angle the ratio needs (:mod:`scvt_core.spin_loss`) and the motor
friction (motor.friction_torque), as the plant does with ``PlantOptions(losses=True)``::

    domega_m/dt = motor_accel(omega_m, w, alpha, mode) - T_spin(theta, omega_m) / J_eq
    theta = variator_angle_for_ratio(G w / omega_m)     (0 while the wheels stand)
    i = (V - K_b omega_m) / R_a,   E = int |V i| dt     (energy.integrate_energy)

(w, alpha: the reference wheel's speed and acceleration; a switch period or a wait
has the wheels at rest and the variator at neutral.) RK4 on a uniform grid in each plan
segment. With the current never reversing, the energy splits exactly (in continuous
time) into

    E = copper + load work + spin + friction - flywheel
    copper = int R_a i^2 dt,  load work = int P_wheels dt (predictor.wheel_power: the
    load torque times the wheel rotation, plus the vehicle's kinetic energy, 0 from rest
    to rest), spin = int T_spin omega_m dt (of which ``spin_neutral`` at theta = 0),
    flywheel = J_eq (omega_start^2 - omega_end^2) / 2, the motor's kinetic energy the
    plan leaves spent at its end.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from .predictor import Mode, MotorSpeedPredictor, variator_reference, wheel_power
from .. import model
from ..energy import integrate_energy
from ..params import MostsParams

__all__ = ['EnergyModel', 'SegmentEnergy', 'PlanEnergy', 'TERMS']

# the energy terms of SegmentEnergy / PlanEnergy [J]
TERMS = ('energy', 'copper', 'load', 'spin', 'spin_neutral', 'friction', 'flywheel')


@dataclass
class SegmentEnergy:
    """One plan segment in the model: samples at its grid points and its energy terms."""

    index: int
    t: np.ndarray                   # plan time [s]
    omega: np.ndarray               # motor speed [rad/s]
    theta: np.ndarray               # variator angle the ratio needs [rad]
    wheel_speed: np.ndarray         # reference wheel [rad/s]
    current: np.ndarray             # [A]
    terms: dict = field(default_factory=dict)   # TERMS [J]


@dataclass
class PlanEnergy:
    """A plan in the model: its segments, the terms summed, the motor speed range."""

    segments: list
    losses: bool
    omega_start: float

    def total(self, term: str = 'energy') -> float:
        return float(sum(s.terms[term] for s in self.segments))

    @property
    def terms(self) -> dict:
        return {k: self.total(k) for k in TERMS}

    @property
    def omega_end(self) -> float:
        return float(self.segments[-1].omega[-1])

    @property
    def omega_min(self) -> float:
        return float(min(s.omega.min() for s in self.segments))

    @property
    def omega_max(self) -> float:
        return float(max(s.omega.max() for s in self.segments))


class EnergyModel:
    """
    Motor speed and electrical energy of wheel-speed profiles (module docstring).

    ``losses``: the spin loss (form ``spin_form`` of :mod:`scvt_core.spin_loss`) and the
    motor friction, as the plant's ``PlantOptions(losses=True)``.
    """

    def __init__(self, params: MostsParams, losses: bool = True, spin_form: str = 'polar',
                 voltage: float | None = None):
        # (spin_loss, and scipy with it, loads when a model is made: the nodes that
        # import the planning package never need it otherwise)
        from .. import spin_loss
        self._spin_loss = spin_loss
        if spin_form not in spin_loss.FORMS:
            raise ValueError(f'spin_form must be one of {spin_loss.FORMS}, got {spin_form!r}')
        self.params = params
        self.losses = bool(losses)
        self.spin_form = spin_form
        self.predictor = MotorSpeedPredictor(params, voltage, friction=self.losses)
        self.motor = self.predictor.motor
        self.voltage = self.predictor.voltage
        self._spin = spin_loss.spin_constants(params.scvt) if self.losses else None
        self._G = params.vehicle.wheel_gear_ratio

    # the right-hand side ------------------------------------------------------------
    def theta(self, motor_speed: float, wheel_speed: float) -> float:
        """Variator angle that turns the wheels at ``wheel_speed`` (eq. 1 inverted)."""
        if wheel_speed == 0.0:
            return 0.0
        return model.variator_angle_for_ratio(self._G * wheel_speed / motor_speed,
                                              self.params.scvt)

    def spin_torque(self, theta: float, motor_speed: float) -> float:
        """Spin loss as a torque at the input shaft [Nm] (0 without losses)."""
        if self._spin is None:
            return 0.0
        return self._spin_loss.input_loss_torque_c(theta, motor_speed, self._spin,
                                                   self.spin_form)

    def accel(self, motor_speed: float, wheel_speed: float, wheel_accel: float,
              mode: Mode) -> float:
        """domega_m/dt [rad/s^2]."""
        a = self.predictor.motor_accel(motor_speed, wheel_speed, wheel_accel, mode)
        if self._spin is None:
            return a
        th = self.theta(motor_speed, wheel_speed)
        return a - self.spin_torque(th, motor_speed) / self.motor.J

    def idle_speed(self) -> float:
        """Return the steady motor speed with the wheels at rest (the plant starts from it)."""
        from scipy.optimize import brentq      # (loaded when a plan is optimised)
        hi = self.motor.no_load_speed(self.voltage) * (1.0 + 1e-9) + 1e-6
        f = lambda w: self.accel(w, 0.0, 0.0, Mode.DRIVE)   # noqa: E731
        if f(hi) >= 0.0:
            return hi
        return float(brentq(f, 0.2 * hi, hi, xtol=1e-9))

    def references(self, mode: Mode, omega, wheel_speed, wheel_accel, wheel_jerk):
        """
        Return the (theta_d, theta_dot_d, theta_ddot_d) arrays at the motor speeds ``omega``.

        They are the references the mission runner gives the shift controller (its
        predictor's motor acceleration, :func:`~scvt_core.planning.predictor.variator_reference`).
        """
        pred, p = self.predictor, self.params
        out = []
        for w, v, a, j in zip(np.asarray(omega, dtype=float).tolist(),
                              np.asarray(wheel_speed, dtype=float).tolist(),
                              np.asarray(wheel_accel, dtype=float).tolist(),
                              np.asarray(wheel_jerk, dtype=float).tolist()):
            _, dw, ddw = pred.predict(w, (v, a, j), mode)
            out.append(variator_reference(v, a, w, dw, p, wheel_jerk=j, motor_jerk=ddw))
        return np.asarray(out, dtype=float).reshape(-1, 3).T

    # integration --------------------------------------------------------------------
    def integrate(self, omega0: float, h: float, wheel_speed, wheel_accel, mode: Mode):
        """
        Return the motor speed at the n + 1 grid points of an RK4 with step ``h``.

        The wheel sequences are sampled at the points and the half steps (2n + 1 samples).
        """
        ws, wa = list(map(float, wheel_speed)), list(map(float, wheel_accel))
        if len(ws) != len(wa) or len(ws) % 2 != 1:
            raise ValueError('wheel samples must be 2n + 1 (points and half steps)')
        f = self.accel
        w = float(omega0)
        out = [w]
        hh = 0.5 * h
        for k in range(0, len(ws) - 1, 2):
            k1 = f(w, ws[k], wa[k], mode)
            k2 = f(w + hh * k1, ws[k + 1], wa[k + 1], mode)
            k3 = f(w + hh * k2, ws[k + 1], wa[k + 1], mode)
            k4 = f(w + h * k3, ws[k + 2], wa[k + 2], mode)
            w = w + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if not math.isfinite(w) or w <= 0.0:
                raise ValueError(f'the motor stalls (speed {w!r} rad/s)')
            out.append(w)
        return np.asarray(out)

    def energy(self, t: np.ndarray, omega: np.ndarray) -> float:
        """Return int |V i| dt over the grid (energy.integrate_energy, every interval bridged)."""
        i = self.motor.steady_state_current(self.voltage, omega)
        span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
        return integrate_energy(t, np.full(len(t), self.voltage), i,
                                max_gap=max(span, 1e-9) * 2.0).energy

    @staticmethod
    def grid(duration: float, step: float):
        """(n, h): the steps of a segment of ``duration`` with steps of at most ``step``."""
        n = max(1, int(math.ceil(duration / step - 1e-9)))
        return n, duration / n

    def segment(self, seg, omega0: float, step: float, terms: bool = True) -> SegmentEnergy:
        """Plan segment ``seg`` (a PlanSegment) from motor speed ``omega0``."""
        n, h = self.grid(seg.duration, step)
        tau = np.linspace(0.0, seg.duration, 2 * n + 1)
        if seg.profile is not None:
            _, v, a, _ = seg.profile.evaluate(tau)
        else:
            v = a = np.zeros_like(tau)
        omega = self.integrate(omega0, h, v, a, seg.mode)
        return self.account(seg.index, seg.t_start + tau[::2], omega, v[::2], a[::2],
                            seg.mode, terms)

    def account(self, index: int, t, omega, wheel_speed, wheel_accel, mode: Mode,
                terms: bool = True) -> SegmentEnergy:
        """Return the samples and (``terms``) every energy term of a segment; else the energy."""
        theta = np.array([self.theta(w, v) for w, v in zip(omega, wheel_speed)])
        m = self.motor
        i = m.steady_state_current(self.voltage, omega)
        out = {'energy': self.energy(t, omega)}
        if terms:
            trap = np.trapezoid
            spin = np.array([self.spin_torque(th, w) for th, w in zip(theta, omega)])
            spin0 = np.array([self.spin_torque(0.0, w) for w in omega])
            fric = (np.array([m.friction_torque(w) for w in omega]) if self.losses
                    else np.zeros_like(omega))
            jw, lm = self.predictor.inertia[mode], self.predictor.load_model
            load = np.array([wheel_power(float(v), float(a), self.params, jw, lm)
                             for v, a in zip(wheel_speed, wheel_accel)])
            out.update(
                copper=float(trap(m.copper_loss(i), t)), load=float(trap(load, t)),
                spin=float(trap(spin * omega, t)), spin_neutral=float(trap(spin0 * omega, t)),
                friction=float(trap(fric * omega, t)),
                flywheel=0.5 * m.J * float(omega[0] ** 2 - omega[-1] ** 2))
        return SegmentEnergy(index, np.asarray(t), omega, theta, np.asarray(wheel_speed),
                             i, out)

    def plan(self, plan, step: float, omega0: float | None = None,
             terms: bool = True) -> PlanEnergy:
        """Every segment of ``plan`` in turn, from ``omega0`` (default the idle speed)."""
        return self.segments(plan.segments, step, omega0, terms)

    def segments(self, segments, step: float, omega0: float | None = None,
                 terms: bool = True) -> PlanEnergy:
        """Plan segments ``segments`` in turn, from ``omega0`` (default the idle speed)."""
        w0 = w = self.idle_speed() if omega0 is None else float(omega0)
        segs = []
        for seg in segments:
            r = self.segment(seg, w, step, terms)
            segs.append(r)
            w = float(r.omega[-1])
        return PlanEnergy(segs, self.losses, w0)
