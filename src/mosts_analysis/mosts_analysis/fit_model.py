"""
The model current of a recorded run, from the plant's equations.

What the plant's equations say the armature current was, from the recorded motor speed,
variator angle and wheel speeds.

Pure Python (numpy/scipy). Two predictions of the same recorded current, each from the
plant's own models (no copy of an equation here):

* mechanical, the torque balance at the input shaft while the contacts stick:

      K_t i = J_eq dω/dt + T_f(ω) + T_spin(θ, ω) + P_wheels / ω

  T_f: :meth:`scvt_core.motor.MotorModel.friction_torque` (motor.friction_torque);
  T_spin: :func:`scvt_core.spin_loss.input_loss_torque_c` (the six contacts, scvt.
  spin_mu_static, mu_kinetic, stribeck_velocity); P_wheels: the power the wheel side
  draws, :func:`scvt_core.planning.predictor.wheel_power` with the wheel inertia of the
  switch's mode (:func:`~scvt_core.planning.predictor.mode_wheel_inertia`) and the load
  vehicle.load_torque (the ideal transmission carries it: T_c ω = P_wheels);
* electrical: L_a di/dt = e_a − R_a i − K_b ω, i.e. i = (e_a − L_a di/dt − K_b ω) / R_a
  (:meth:`~scvt_core.motor.MotorModel.steady_state_current` at e_a − L_a di/dt).

The series are put on one uniform grid (the median motor/state interval), smoothed and
differentiated by one Savitzky-Golay filter (order 4, ``smooth`` seconds: 40 ms by
default, 11 samples at 250 Hz), so the recorded current and the model see the same
filter. Samples are left out of the mechanical
balance where it does not hold: a contact slipping (scvt/state slip), the wheel side
not following the ratio (ω_out ≠ (r_i/r_o) tan θ ω: the pivot switch between its end
stops, a slip the flag missed), gaps in the recording, and a filter's width around
each of them. The mode (drive or pivot) is read from the wheels' directions.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from scipy.signal import savgol_filter
from scvt_core import spin_loss, vehicle
from scvt_core.motor import MotorModel
from scvt_core.planning.predictor import Mode, mode_wheel_inertia, wheel_power

from .terms import sorted_finite

__all__ = ['FitError', 'FitData', 'prepare', 'mechanical_current', 'electrical_current',
           'spin_torque', 'MIN_SAMPLES', 'MIN_DURATION']

MIN_SAMPLES = 200             # valid samples the mechanical balance needs at least
MIN_DURATION = 2.0            # [s] of recording
# the wheel side follows the ratio: |ω_out − k tan θ ω| within this [rad/s] + 3 %
RATIO_TOLERANCE = 0.5


class FitError(ValueError):
    """The run cannot be fitted; the message says why."""


@dataclass
class FitData:
    """A run on a uniform grid, smoothed; masks say where each balance holds."""

    t: np.ndarray
    voltage: np.ndarray
    current: np.ndarray           # smoothed recorded current [A]
    current_raw: np.ndarray       # recorded current on the grid [A]
    di_dt: np.ndarray
    omega: np.ndarray             # motor (input) speed [rad/s]
    domega: np.ndarray
    theta: np.ndarray
    wheel: np.ndarray             # right wheel speed (the plant's wheel coordinate) [rad/s]
    dwheel: np.ndarray
    pivot: np.ndarray             # bool: the wheels counter-rotate
    mech: np.ndarray              # bool: samples of the mechanical balance
    elec: np.ndarray              # bool: samples of the electrical balance
    dt: float
    smooth: float
    excluded: dict = field(default_factory=dict)   # reason -> samples left out
    notes: list = field(default_factory=list)


def _grid_series(t_src, x_src, tg, max_gap):
    """
    Interpolate ``x`` on the grid ``tg`` (linear) and tell where the grid is valid.

    Returns ``x`` on the grid, and where the grid is farther than ``max_gap`` from any sample (a
    gap: not valid).
    """
    x = np.interp(tg, t_src, x_src)
    k = np.clip(np.searchsorted(t_src, tg), 1, t_src.size - 1)
    near = np.minimum(np.abs(tg - t_src[k - 1]), np.abs(t_src[k] - tg))
    return x, near <= max_gap


def _dilate(mask_bad, half):
    if half <= 0 or not mask_bad.any():
        return mask_bad
    k = np.ones(2 * half + 1)
    return np.convolve(mask_bad.astype(float), k, mode='same') > 0


def prepare(run, params, smooth: float = 0.04, max_gap: float = 0.05,
            slip=None) -> FitData:
    """
    Return the series of ``run`` (:class:`mosts_analysis.run.RunData`) the fit needs.

    Raises FitError with the reason if they cannot be had. ``slip``: (stamps [s], flags) of
    scvt/state's slip flag.
    """
    if run.motor_t is None or len(run.motor_t) == 0:
        raise FitError('no motor/state samples: the fit needs the armature current, '
                       'voltage and motor speed')
    t, v, i, w = sorted_finite(run.motor_t, run.voltage, run.current, run.motor_speed)
    dropped = len(run.motor_t) - t.size
    if t.size < 3:
        raise FitError(f'motor/state has {t.size} usable samples (finite, increasing '
                       f'stamps) of {len(run.motor_t)}: nothing to fit')
    if run.scvt_t is None or run.variator_angle is None:
        raise FitError('no scvt/state (variator angle, output shaft speeds): the spin loss '
                       'and the load cannot be told from the current without them')
    ts, th, lo, ro = sorted_finite(run.scvt_t, run.variator_angle, run.left_output_speed,
                                   run.right_output_speed)
    if ts.size < 3:
        raise FitError(f'scvt/state has {ts.size} usable samples: nothing to fit')
    ta, tb = max(t[0], ts[0]), min(t[-1], ts[-1])
    if tb - ta < MIN_DURATION:
        raise FitError(f'the recording is {max(tb - ta, 0.0):.2f} s long (motor/state and '
                       f'scvt/state together); the fit needs at least {MIN_DURATION:g} s')
    dt = float(np.median(np.diff(t)))
    if not (dt > 0 and math.isfinite(dt)):
        raise FitError('motor/state stamps do not advance')
    win = max(5, int(round(smooth / dt)) | 1)
    n = int(math.floor((tb - ta) / dt)) + 1
    if n < max(MIN_SAMPLES, 2 * win + 1):
        raise FitError(f'{n} samples in the recording; the fit needs at least '
                       f'{max(MIN_SAMPLES, 2 * win + 1)}')
    tg = ta + dt * np.arange(n)
    gap = max(max_gap, 1.5 * dt)
    vg, ok1 = _grid_series(t, v, tg, gap)
    ig, _ = _grid_series(t, i, tg, gap)
    wg, _ = _grid_series(t, w, tg, gap)
    thg, ok2 = _grid_series(ts, th, tg, gap)
    log, _ = _grid_series(ts, lo, tg, gap)
    rog, _ = _grid_series(ts, ro, tg, gap)
    sm = {'window_length': win, 'polyorder': 4, 'mode': 'interp'}
    d1 = {'window_length': win, 'polyorder': 4, 'deriv': 1, 'delta': dt, 'mode': 'interp'}
    G = params.vehicle.wheel_gear_ratio
    wheel = savgol_filter(rog / G, **sm)
    left = savgol_filter(log / G, **sm)
    d = FitData(t=tg, voltage=savgol_filter(vg, **sm), current=savgol_filter(ig, **sm),
                current_raw=ig, di_dt=savgol_filter(ig, **d1), omega=savgol_filter(wg, **sm),
                domega=savgol_filter(wg, **d1), theta=savgol_filter(thg, **sm), wheel=wheel,
                dwheel=savgol_filter(rog / G, **d1), pivot=(left * wheel < 0),
                mech=np.ones(n, bool), elec=np.ones(n, bool), dt=dt, smooth=win * dt)
    if dropped:
        d.notes.append(f'{dropped} motor/state samples not finite or out of order: dropped')
    half = win // 2 + 1
    gaps = ~(ok1 & ok2)
    k = params.scvt.input_contact_radius / params.scvt.output_contact_radius
    expect = k * np.tan(thg) * wg
    off_ratio = np.abs(rog - expect) > RATIO_TOLERANCE + 0.03 * np.abs(expect)
    slip = _slip_mask(slip, tg)
    edges = np.zeros(n, bool)
    edges[:half], edges[-half:] = True, True
    bad_e = _dilate(gaps, half) | edges
    d.elec = ~bad_e
    for name, bad in (('gap in the recording', gaps), ('contact slipping', slip),
                      ('wheel side off the ratio (switch between end stops, slip)', off_ratio)):
        b = _dilate(bad, half) & d.mech
        if b.any():
            d.excluded[name] = int(b.sum())
        d.mech &= ~b
    d.mech &= ~edges
    if d.mech.sum() < MIN_SAMPLES:
        raise FitError(f'{int(d.mech.sum())} samples where the contacts stick and the wheel '
                       f'side follows the ratio; the fit needs at least {MIN_SAMPLES} '
                       f'(left out: {d.excluded or "none"})')
    return d


def _slip_mask(slip, tg):
    """Grid samples next to a recorded slip (scvt/state's slip flag, when given)."""
    if slip is None or len(slip[0]) == 0:
        return np.zeros(tg.size, bool)
    ts = np.asarray(slip[0], float)
    flag = np.asarray(slip[1], bool)
    order = np.argsort(ts, kind='stable')
    ts, flag = ts[order], flag[order]
    k = np.clip(np.searchsorted(ts, tg), 0, ts.size - 1)
    km = np.clip(k - 1, 0, ts.size - 1)
    return flag[k] | flag[km]


def spin_torque(d: FitData, scvt_params, form: str = 'polar', sel=None) -> np.ndarray:
    """T_spin(θ, ω) at the input shaft of the samples ``sel`` (default all) [Nm]."""
    sc = spin_loss.spin_constants(scvt_params)
    f = spin_loss.input_loss_torque_c
    th = d.theta if sel is None else d.theta[sel]
    w = d.omega if sel is None else d.omega[sel]
    return np.array([f(a, b, sc, form) for a, b in zip(th.tolist(), w.tolist())])


def friction_torque(d: FitData, motor_params, sel=None) -> np.ndarray:
    """T_f(ω) [Nm] (motor.friction_torque, the plant's smoothed Coulomb law)."""
    m = MotorModel(motor_params)
    w = d.omega if sel is None else d.omega[sel]
    return np.array([m.friction_torque(x) for x in w.tolist()])


def wheel_torque(d: FitData, params, inertia: bool = True, load: bool = True,
                 sel=None) -> np.ndarray:
    """
    Return P_wheels / ω [Nm], the wheel side's torque seen at the input shaft.

    It is the wheel side's load and (``inertia``) its acceleration seen at the input shaft; the
    grade's torque in drive mode.
    """
    vp = params.vehicle
    if not load:
        params = params.replace(vehicle={'load_torque': 0.0})
    jd, jp = mode_wheel_inertia(Mode.DRIVE, vp), mode_wheel_inertia(Mode.PIVOT, vp)
    sel = slice(None) if sel is None else sel
    ww, aw, piv, w = d.wheel[sel], d.dwheel[sel], d.pivot[sel], d.omega[sel]
    p = np.array([wheel_power(a, (b if inertia else 0.0), params, (jp if c else jd))
                  for a, b, c in zip(ww.tolist(), aw.tolist(), piv.tolist())])
    grade = vehicle.grade_torque(vp)
    if grade:
        p = p - np.where(piv, 0.0, grade * ww)
    return p / w


def mechanical_current(d: FitData, params, form: str = 'polar', sel=None) -> np.ndarray:
    """Return the current the torque balance at the input shaft asks for [A]."""
    mp = params.motor
    s = d.mech if sel is None else sel
    torque = (mp.equivalent_inertia * d.domega[s] + friction_torque(d, mp, s)
              + spin_torque(d, params.scvt, form, s) + wheel_torque(d, params, sel=s))
    return torque / mp.torque_constant


def electrical_current(d: FitData, motor_params, sel=None) -> np.ndarray:
    """Return the current the armature circuit carries at the recorded voltage and speed [A]."""
    m = MotorModel(motor_params)
    s = d.elec if sel is None else sel
    return m.steady_state_current(d.voltage[s] - m.L_a * d.di_dt[s], d.omega[s])
