"""
Spin loss of the S-CVT (paper §3, eqs. 4-10).

Pure Python (numpy/scipy), no rclpy.

* Friction law (4): µ(ΔV) = µ_k + (µ_s − µ_k) exp(−(ΔV/V_str)²), no viscous part.
* Hertz contact (5): c = 1.109 (P R / E)^(1/3) (sphere on a plane, two steel bodies).
* Pressure (8): p(r) = 3P / (2π c³) √(c² − r²).
* Relative velocity at a contact spinning at ω (6-7): ΔV_ξ = −η ω, ΔV_η = ξ ω.
* Spin moment (9), two readings (``form``):
    'polar'  exact: T = ∫₀ᶜ µ(ω r) p(r) r 2π r dr (the moment of the friction opposing
             the local slip velocity, which has magnitude ω r);
    'axis'   the paper's per-axis form: T = ∬ (|η| µ(|η|ω) + |ξ| µ(|ξ|ω)) p dξ dη
             (friction laws applied to each slip component separately).
  Closed forms (derived here, tested against the numerical integrals):
    polar: T = (3π/16) P c [µ_k + (µ_s − µ_k) · 2 e^{−x} I₁(x) / x],  x = (ω c / V_str)² / 2
    axis:  T = (3/4) P c µ_k + (3P/c³)(µ_s − µ_k) h,
           h = ½ [c² (1 − e^{−b c²}) / b − (1 − e^{−b c²}(1 + b c²)) / b²],  b = (ω/V_str)²
  For constant µ they reduce to (3π/16) µ P c and (3/4) µ P c; the printed "3Pc(...)" of
  eq. (10) is the axis form's constant.
* Six contacts (Fig. 8): two input discs, two output discs, two variators. As in the
  paper, each contact's spin rate is the rotational speed of the element in contact:
  input disc ω_in, output disc (r_i/r_o) tan θ ω_in (eq. 1), variator ω_v = R ω_s / ε
  with the sphere's spin ω_s = r_i ω_in / (R cos θ) (R ω_s cos θ = r_i ω_in).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from typing import NamedTuple

import numpy as np
from scipy.integrate import quad
from scipy.special import i1e

from .params import load_parameters, ScvtParams

__all__ = ['HERTZ_COEFFICIENT', 'hertz_radius', 'hertz_approach', 'friction_coefficient',
           'contact_pressure', 'spin_moment', 'spin_moment_numeric', 'spin_moment_constant_mu',
           'contact_spin_rates', 'spin_moments', 'total_spin_moment', 'input_loss_torque',
           'spin_power', 'sweep', 'FORMS', 'main', 'add_sweep_arguments', 'sweep_parameters',
           'summary_line', 'SpinConstants', 'spin_constants',
           'spin_moment_c', 'contact_spin_rates_c', 'spin_power_c', 'input_loss_torque_c']

HERTZ_COEFFICIENT = 1.109
FORMS = ('polar', 'axis')
CONTACTS = ('input_disc', 'output_disc', 'variator')   # each counted twice


def hertz_radius(normal_force: float, sphere_radius: float, youngs_modulus: float) -> float:
    """Eq. 5: contact radius c = 1.109 (P R / E)^(1/3) [m]."""
    if not (normal_force >= 0 and sphere_radius > 0 and youngs_modulus > 0):
        raise ValueError('hertz_radius needs P >= 0, R > 0, E > 0')
    return HERTZ_COEFFICIENT * (normal_force * sphere_radius / youngs_modulus) ** (1.0 / 3.0)


def hertz_approach(normal_force, sphere_radius, youngs_modulus):
    """Approach δ = c²/R of the Hertz contact [m] (≪ R; neglected as in the paper)."""
    c = hertz_radius(normal_force, sphere_radius, youngs_modulus)
    return c * c / sphere_radius


def friction_coefficient(dv, p: ScvtParams):
    """Eq. 4 coefficient µ(ΔV) (magnitude; the force opposes ΔV)."""
    return p.mu_kinetic + (p.spin_mu_static - p.mu_kinetic) * np.exp(
        -(np.asarray(dv) / p.stribeck_velocity) ** 2)


def contact_pressure(r, normal_force, c):
    """Eq. 8: p(r) = 3P/(2πc³) √(c² − r²) [Pa], zero outside the patch."""
    r = np.asarray(r, dtype=float)
    return 3.0 * normal_force / (2.0 * math.pi * c ** 3) * np.sqrt(
        np.clip(c * c - r * r, 0.0, None))


def _c(p: ScvtParams) -> float:
    return hertz_radius(p.normal_force, p.sphere_radius, p.youngs_modulus)


def spin_moment_constant_mu(mu: float, p: ScvtParams, form: str = 'polar') -> float:
    """Constant-µ limit: (3π/16) µ P c (polar) or (3/4) µ P c (axis)."""
    k = 3.0 * math.pi / 16.0 if form == 'polar' else 0.75
    return k * mu * p.normal_force * _c(p)


def spin_moment_numeric(spin_rate: float, p: ScvtParams, form: str = 'polar') -> float:
    """Spin moment of one contact by numerical integration of eq. 9 over the patch [Nm]."""
    w = abs(float(spin_rate))
    c, P = _c(p), p.normal_force
    if form == 'polar':
        def f(r):
            return (float(friction_coefficient(w * r, p)) * float(contact_pressure(r, P, c))
                    * 2.0 * math.pi * r * r)
        return quad(f, 0.0, c, limit=200, epsabs=0.0, epsrel=1e-10)[0]
    if form == 'axis':
        # double integral; inner over η for each ξ (2D quadrature, symmetric quarter x4)
        def inner(xi):
            h = math.sqrt(max(c * c - xi * xi, 0.0))

            def g(eta):
                pr = float(contact_pressure(math.hypot(xi, eta), P, c))
                return (eta * float(friction_coefficient(w * eta, p))
                        + xi * float(friction_coefficient(w * xi, p))) * pr
            return quad(g, 0.0, h, limit=100, epsrel=1e-9)[0]
        return 4.0 * quad(inner, 0.0, c, limit=100, epsrel=1e-9)[0]
    raise ValueError(f'unknown form {form!r}; expected one of {FORMS}')


class SpinConstants(NamedTuple):
    """
    What the closed forms need of a parameter set, computed once (:func:`spin_constants`).

    The Hertz radius (eq. 5, a cube root) and the friction and geometry constants.
    """

    c: float            # Hertz contact radius [m]
    mu_kinetic: float
    dmu: float          # spin_mu_static - mu_kinetic
    stribeck_velocity: float
    polar_k: float      # 3 pi / 16 P c (polar form)
    axis_k: float       # 3/4 P c mu_k (axis form)
    axis_h: float       # 3 P / c^3 dmu (axis form)
    c2: float           # c c
    c4_4: float         # c^4 / 4
    k: float            # r_i / r_o (eq. 1)
    r_i: float          # input contact radius [m]
    eccentric_distance: float


def spin_constants(p: ScvtParams) -> SpinConstants:
    """
    Compute the per-parameter-set constants of :func:`spin_moment`.

    The plant holds them: recomputing the Hertz radius for every contact of every RK4 stage
    costs more than the closed form.
    """
    c, P = _c(p), p.normal_force
    dmu = p.spin_mu_static - p.mu_kinetic
    return SpinConstants(
        c=c, mu_kinetic=p.mu_kinetic, dmu=dmu,
        stribeck_velocity=p.stribeck_velocity,
        polar_k=3.0 * math.pi / 16.0 * P * c, axis_k=0.75 * P * c * p.mu_kinetic,
        axis_h=3.0 * P / c ** 3 * dmu, c2=c * c, c4_4=c ** 4 / 4.0,
        k=p.input_contact_radius / p.output_contact_radius, r_i=p.input_contact_radius,
        eccentric_distance=p.eccentric_distance)


def spin_moment(spin_rate: float, p: ScvtParams, form: str = 'polar') -> float:
    """Spin moment of one contact spinning at ``spin_rate`` [rad/s], closed form [Nm]."""
    return spin_moment_c(abs(float(spin_rate)), spin_constants(p), form)


def spin_moment_c(w: float, sc: SpinConstants, form: str = 'polar') -> float:
    """
    Return :func:`spin_moment` of a spin rate ``w`` >= 0 (a float), from given constants.

    The constants ``sc`` = :func:`spin_constants` are given.
    """
    if form == 'polar':
        x = 0.5 * (w * sc.c / sc.stribeck_velocity) ** 2
        g = 1.0 if x < 1e-8 else 2.0 * float(i1e(x)) / x
        return sc.polar_k * (sc.mu_kinetic + sc.dmu * g)
    if form == 'axis':
        b = (w / sc.stribeck_velocity) ** 2
        c = sc.c
        bc2 = b * c * c
        if bc2 < 1e-8:
            h = sc.c4_4
        else:
            e = math.exp(-bc2)
            h = 0.5 * (sc.c2 * (1.0 - e) / b - (1.0 - e * (1.0 + bc2)) / (b * b))
        return sc.axis_k + sc.axis_h * h
    raise ValueError(f'unknown form {form!r}; expected one of {FORMS}')


def contact_spin_rates(theta: float, input_speed: float, p: ScvtParams) -> dict:
    """Spin rate of each kind of contact [rad/s] (the element's rotational speed)."""
    return dict(zip(CONTACTS, contact_spin_rates_c(theta, input_speed, spin_constants(p))))


def contact_spin_rates_c(theta: float, input_speed: float, sc: SpinConstants) -> tuple:
    """
    Return :func:`contact_spin_rates` as a tuple in the order of ``CONTACTS``.

    The constants ``sc`` = :func:`spin_constants` are given.
    """
    return (abs(input_speed),
            abs(sc.k * math.tan(theta) * input_speed),
            abs(sc.r_i * input_speed / (sc.eccentric_distance * math.cos(theta))))


def spin_moments(theta: float, input_speed: float, p: ScvtParams, form: str = 'polar') -> dict:
    """Spin moment of ONE contact of each kind [Nm] (each kind appears twice)."""
    sc = spin_constants(p)
    return {k: spin_moment_c(w, sc, form)
            for k, w in zip(CONTACTS, contact_spin_rates_c(theta, input_speed, sc))}


def total_spin_moment(theta: float, input_speed: float, p: ScvtParams,
                      form: str = 'polar') -> float:
    """Sum of the spin moments over the six contacts [Nm] (Fig. 8's total)."""
    return 2.0 * sum(spin_moments(theta, input_speed, p, form).values())


def spin_power(theta: float, input_speed: float, p: ScvtParams, form: str = 'polar') -> float:
    """Power dissipated by spin at the six contacts [W]: Σ T_k |ω_k|."""
    return spin_power_c(theta, input_speed, spin_constants(p), form)


def spin_power_c(theta: float, input_speed: float, sc: SpinConstants,
                 form: str = 'polar') -> float:
    """:func:`spin_power` with the constants ``sc`` = :func:`spin_constants` given."""
    w1, w2, w3 = contact_spin_rates_c(theta, input_speed, sc)
    # (the order and grouping of sum() over the three contacts)
    return 2.0 * (spin_moment_c(w1, sc, form) * w1 + spin_moment_c(w2, sc, form) * w2
                  + spin_moment_c(w3, sc, form) * w3)


def input_loss_torque(theta: float, input_speed: float, p: ScvtParams,
                      form: str = 'polar') -> float:
    """
    Return the spin loss as a resisting torque at the input shaft [Nm] (power / |ω_in|).

    It is signed against ω_in. Used by the plant; 0 at rest.
    """
    return input_loss_torque_c(theta, input_speed, spin_constants(p), form)


def input_loss_torque_c(theta: float, input_speed: float, sc: SpinConstants,
                        form: str = 'polar') -> float:
    """
    Return :func:`input_loss_torque` with the constants ``sc`` = :func:`spin_constants` given.

    The plant's RK4 stages call this.
    """
    if input_speed == 0.0:
        return 0.0
    return math.copysign(spin_power_c(theta, input_speed, sc, form) / abs(input_speed),
                         input_speed)


def sweep(p: ScvtParams, input_speed: float, thetas, form: str = 'polar') -> dict:
    rows = []
    for th in thetas:
        m = spin_moments(th, input_speed, p, form)
        rows.append({'theta': float(th), **{k: float(v) for k, v in m.items()},
                     'total': 2.0 * float(sum(m.values())),
                     'input_loss_torque': input_loss_torque(th, input_speed, p, form)})
    tot = np.array([r['total'] for r in rows])
    t_max = p.input_contact_radius * p.mu_static * p.normal_force
    return {'input_speed': input_speed, 'form': form, 'hertz_radius': _c(p), 'rows': rows,
            'total_max': float(tot.max()), 'total_mean': float(tot.mean()),
            'static_friction_torque': t_max,
            'mean_over_static_percent': 100.0 * float(tot.mean()) / t_max}


def add_sweep_arguments(ap: argparse.ArgumentParser) -> None:
    """Add the options of a Fig. 8 sweep (parameters, speed, form, angles, mu_kinetic)."""
    ap.add_argument('--params', default=None, help='parameter file (default config/mosts.yaml)')
    ap.add_argument('--input-speed-rpm', type=float, default=3000.0)
    ap.add_argument('--form', choices=FORMS, default='polar')
    ap.add_argument('--theta-max-deg', type=float, default=60.0)
    ap.add_argument('--points', type=int, default=61)
    ap.add_argument('--mu-kinetic', type=float, default=None, help='override scvt.mu_kinetic')


def sweep_parameters(a) -> ScvtParams:
    """Return the S-CVT parameters of parsed sweep options; ValueError names a bad one."""
    if a.points < 2 or not (math.isfinite(a.input_speed_rpm) and a.input_speed_rpm > 0) \
            or not (math.isfinite(a.theta_max_deg) and 0 < a.theta_max_deg < 90):
        raise ValueError('--points >= 2, --input-speed-rpm > 0 and 0 < --theta-max-deg < 90 '
                         'required')
    p = load_parameters(a.params).scvt
    if a.mu_kinetic is not None:
        p = dataclasses.replace(p, mu_kinetic=a.mu_kinetic)
    return p


def summary_line(res: dict) -> str:
    """Return the sweep's total spin moment beside the paper's Fig. 8 figures."""
    return (f'total max {res["total_max"]:.4f} Nm, mean {res["total_mean"]:.4f} Nm '
            f'({res["mean_over_static_percent"]:.2f} % of {res["static_friction_torque"]:.3f} '
            'Nm)   paper: ~0.076 max, 0.072 mean, 3.67 %')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog='spin_loss',
        description='Spin loss of the S-CVT (Fig. 8 analogue; its figure: mosts_analysis '
                    'plot_spin_loss).')
    add_sweep_arguments(ap)
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    try:
        p = sweep_parameters(a)
    except ValueError as exc:
        print(f'spin_loss: {exc}', file=sys.stderr)
        return 2
    w = a.input_speed_rpm * 2 * math.pi / 60
    thetas = np.radians(np.linspace(0.0, a.theta_max_deg, a.points))
    res = sweep(p, w, thetas, a.form)
    if a.json:
        print(json.dumps(res, indent=1))
    else:
        print(f'# spin moments at {a.input_speed_rpm:.0f} rpm, form={a.form}, '
              f'c={res["hertz_radius"] * 1e3:.3f} mm, mu_s={p.mu_static}, mu_k={p.mu_kinetic}')
        print(f'{"theta[deg]":>10} {"input":>9} {"output":>9} {"variator":>9} {"total6":>9} '
              f'{"T_in_loss":>9}')
        for r in res['rows'][::max(1, len(res['rows']) // 12)]:
            print(f'{math.degrees(r["theta"]):10.1f} {r["input_disc"]:9.5f} '
                  f'{r["output_disc"]:9.5f} '
                  f'{r["variator"]:9.5f} {r["total"]:9.5f} {r["input_loss_torque"]:9.5f}')
        print(summary_line(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
