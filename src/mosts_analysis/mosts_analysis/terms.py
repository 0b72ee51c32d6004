"""
Where a mission's electrical energy went: the energy terms of a window of a run.

Pure Python (numpy), no rclpy. Every integral is :func:`scvt_core.energy.integrate_energy`
(trapezoid over the samples' stamps, intervals longer than ``max_gap`` not bridged), fed
with the power of each term as "voltage" and 1 as "current" (or R_a i and i):

    raw       ∫|e_a i_a| dt                          (motor/state)
    load      T_L × ½ (left + right wheel rotation)  (vehicle.load_torque, the wheel joint
              positions of joint_states; without them ∫ ½ T_L (|ω_l| + |ω_r|) dt)
    copper    ∫ R_a i_a² dt
    spin      ∫ P_spin(θ, ω_in) dt                   (scvt_core.spin_loss on scvt/state):
              the model's estimate -- the run dissipated it only if the plant had its
              losses on (or on the hardware)
    friction  ∫ T_f(ω) ω dt                          (motor.friction_torque, the plant's law)
    flywheel  ½ J_eq (ω_end² − ω_start²)             the kinetic energy the input side
              stored (negative: it gave energy to the mission)
    left      raw − load − copper − flywheel: what the run dissipated otherwise (spin,
              friction, slip; compare it with the spin and friction estimates)
    residual  raw − the five terms (slip, the vehicle's kinetic energy, inductance, the
              model against the run)

and the flywheel's recharge: the energy a motor at the rated voltage V draws to bring
the input side back to its starting speed, (V / K_t) J_eq (ω_start − ω_end) (7.3 J per
rad/s with Table 2's motor), so ``raw + recharge`` is the mission's energy counted back
to the starting motor speed. A window is the samples from the first at or after its
start to the first at or after its end (windows that meet share no interval).
"""
from __future__ import annotations

import math

import numpy as np

from scvt_core import energy as energy_mod
from scvt_core import spin_loss
from scvt_core.motor import MotorModel

__all__ = ['sample_range', 'window_energy', 'value_at', 'flywheel', 'energy_terms',
           'sorted_finite', 'SPIN_FORM', 'SPIN_POINTS']

SPIN_FORM = 'polar'          # the plant's default spin-loss form
# most points the spin law is evaluated on per window (5 us each: a 22 s mission at
# 250 Hz takes one sample in 2); longer windows are evaluated on every k-th sample and
# the power interpolated linearly between (theta and the input speed vary over seconds)
SPIN_POINTS = 4000


def sample_range(t, ta: float, tb: float) -> slice:
    """Return the samples [first at or after ta, first at or after tb] of sorted stamps ``t``."""
    n = len(t)
    if n == 0:
        return slice(0, 0)
    a = min(int(np.searchsorted(t, ta, 'left')), n - 1)
    b = min(int(np.searchsorted(t, tb, 'left')), n - 1)
    return slice(a, max(a, b) + 1)


def window_energy(t, e, i, ta, tb, max_gap):
    """integrate_energy over the window's samples of sorted, cleaned series."""
    sl = sample_range(t, ta, tb)
    return energy_mod.integrate_energy(t[sl], e[sl], i[sl], max_gap=max_gap)


def _power_integral(t, p, max_gap) -> float:
    if len(t) < 2:
        return 0.0
    return energy_mod.integrate_energy(t, p, np.ones(len(t)), max_gap=max_gap).energy


def value_at(t, x, tx):
    """Return the first finite value of ``x`` at or after ``tx`` (else the last one before)."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    ok = np.isfinite(t) & np.isfinite(x)
    t, x = t[ok], x[ok]
    if not t.size:
        return float('nan')
    k = min(int(np.searchsorted(t, tx, 'left')), t.size - 1)
    return float(x[k])


def flywheel(params, w_start: float, w_end: float) -> dict:
    mp = params.motor
    ok = math.isfinite(w_start) and math.isfinite(w_end)
    return {'omega_start': w_start, 'omega_end': w_end,
            'joule_per_rad_s': energy_mod.flywheel_recharge(mp, 1.0, 0.0),
            'recharge': energy_mod.flywheel_recharge(mp, w_start, w_end),
            'kinetic_change': (0.5 * mp.equivalent_inertia * (w_end ** 2 - w_start ** 2)
                               if ok else float('nan'))}


def sorted_finite(t, *cols):
    """
    Return ``t`` and ``cols`` at the samples where all are finite, sorted by ``t``.

    Repeated stamps are dropped.
    """
    t = np.asarray(t, float)
    arrs = [np.asarray(c, float) for c in cols]
    ok = np.isfinite(t)
    for a in arrs:
        ok &= np.isfinite(a)
    idx = np.nonzero(ok)[0]
    idx = idx[np.argsort(t[idx], kind='stable')]
    tt = t[idx]
    keep = np.ones(tt.size, bool)
    keep[1:] = np.diff(tt) > 0
    idx = idx[keep]
    return (t[idx],) + tuple(a[idx] for a in arrs)


def _spin(run, params, ta, tb, max_gap):
    if run.scvt_t is None or run.variator_angle is None or run.input_speed is None:
        return float('nan'), 'no scvt/state (variator angle, input speed): no estimate'
    t, th, w = sorted_finite(run.scvt_t, run.variator_angle, run.input_speed)
    sl = sample_range(t, ta, tb)
    t, th, w = t[sl], th[sl], w[sl]
    if t.size < 2:
        return 0.0, ''
    sc = spin_loss.spin_constants(params.scvt)
    step = max(1, math.ceil(t.size / SPIN_POINTS))
    pick = np.unique(np.r_[np.arange(0, t.size, step), t.size - 1])
    p = np.array([spin_loss.spin_power_c(float(th[k]), float(w[k]), sc, SPIN_FORM)
                  for k in pick.tolist()])
    if step > 1:
        p = np.interp(t, t[pick], p)
    note = (f'spin power evaluated on one scvt/state sample in {step}, linear between'
            if step > 1 else '')
    return _power_integral(t, p, max_gap), note


def _load(run, params, ta, tb, max_gap):
    tl = params.vehicle.load_torque
    if run.joint_t is not None:
        t, pl, pr = sorted_finite(run.joint_t, run.left_wheel_position,
                                  run.right_wheel_position)
        sl = sample_range(t, ta, tb)
        if t[sl].size >= 2:
            rot_l = float(np.sum(np.abs(np.diff(np.unwrap(pl[sl])))))
            rot_r = float(np.sum(np.abs(np.diff(np.unwrap(pr[sl])))))
            return tl * 0.5 * (rot_l + rot_r), rot_l, rot_r, 'joint_states positions'
    if run.wheel_t is not None:
        t, wl, wr = sorted_finite(run.wheel_t, run.wheel_left, run.wheel_right)
        sl = sample_range(t, ta, tb)
        t, wl, wr = t[sl], wl[sl], wr[sl]
        rot_l = _power_integral(t, np.abs(wl), max_gap)
        rot_r = _power_integral(t, np.abs(wr), max_gap)
        return tl * 0.5 * (rot_l + rot_r), rot_l, rot_r, f'{run.wheel_source} speeds'
    return float('nan'), float('nan'), float('nan'), 'none'


def energy_terms(run, params, tc, ec, ic, wc, ta, tb, max_gap) -> dict:
    """
    Return the terms of the window [ta, tb] of ``run``.

    ``tc, ec, ic, wc``: the cleaned, sorted motor samples (stamps, voltage, current, speed).
    """
    sl = sample_range(tc, ta, tb)
    t, i, w = tc[sl], ic[sl], wc[sl]
    raw = energy_mod.integrate_energy(t, ec[sl], i, max_gap=max_gap).energy
    mp = params.motor
    copper = (energy_mod.integrate_energy(t, mp.armature_resistance * i, i,
                                          max_gap=max_gap).energy if t.size >= 2 else 0.0)
    if mp.friction_torque:
        model = MotorModel(mp)
        pf = np.array([model.friction_torque(float(x)) for x in w]) * w
        friction = _power_integral(t, pf, max_gap)
    else:
        friction = 0.0
    spin, spin_note = _spin(run, params, ta, tb, max_gap)
    load, rot_l, rot_r, load_source = _load(run, params, ta, tb, max_gap)
    fw = flywheel(params, value_at(tc, wc, ta), value_at(tc, wc, tb))
    terms = {'load': load, 'copper': copper, 'spin': spin, 'friction': friction,
             'flywheel': fw['kinetic_change']}
    known = [v for v in terms.values() if math.isfinite(v)]
    measured = [terms[k] for k in ('load', 'copper', 'flywheel')]
    notes = [spin_note] if spin_note else []
    if params.vehicle.road_grade:
        notes.append("the road grade's potential energy is not a term (in the residual)")
    return {'raw': raw, 'terms': terms,
            'left_for_losses': raw - sum(measured),
            'residual': raw - sum(known) if known else float('nan'),
            'estimates': ['spin', 'friction'], 'load_source': load_source,
            'wheel_rotation': {'left': rot_l, 'right': rot_r},
            'flywheel': fw,
            'energy_at_start_speed': raw + fw['recharge'],
            'notes': notes}
