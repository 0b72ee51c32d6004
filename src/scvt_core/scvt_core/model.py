"""
The spherical CVT model of Kim, Park & Park (IJRR 2002): eqs. 1-3 and 11-14.

Pure Python (no rclpy). Every equation of the S-CVT lives here once; the plant, the
control law, the planner and the estimator import it. ``p`` is always a
:class:`scvt_core.params.ScvtParams`. SI units, radians.

Sign conventions (the paper's, see docs/scvt-model.md):

* θ (``theta``, the variator angle): 0 is neutral (output stopped), θ < 0 is reverse.
* ω_out / ω_in = (r_i / r_o) tan θ (eq. 1), T_out / T_in = (r_o / r_i) cot θ (eq. 2).
* F_i: the driving (tangential) force of the input discs on the sphere, T_in = F_i r_i.
  F_o: the reaction force of the output discs, T_out = F_o r_o, counted positive in the
  output discs' positive direction (the one they turn for θ > 0, ω_in > 0). In steady
  forward drive F_i = F_o tan θ, both positive; in reverse F_o < 0.
* Eq. 3: A [θ̈, ω̇]ᵀ = [F_s, F_i cos θ − F_o sin θ]ᵀ, ω the sphere's spin rate.

Scalar functions take and return plain floats (they run at 1 kHz in the loop and inside
the plant's RK4, where ``math`` beats tiny numpy arrays); ``speed_ratio``,
``torque_ratio`` and ``variator_angle_for_ratio`` also accept numpy arrays.
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from .params import ScvtParams

__all__ = [
    'speed_ratio', 'torque_ratio', 'variator_angle_for_ratio', 'ratio_limits',
    'clip_variator_angle', 'traction_limit', 'slip_check', 'TractionCheck',
    'traction_check', 'ShiftCoefficients', 'shift_coefficients', 'shift_matrix',
    'shift_determinant', 'shift_determinant_closed_form', 'sphere_load', 'shift_dynamics',
    'shift_accelerations',
    'shift_state_derivative', 'phase_angle', 'equilibrium_angle', 'force_magnitude',
    'jacobian', 'jacobian_eigenvalues', 'state_jacobian',
]


# bound once: these run at 1 kHz in the control law and 4x per plant step
_cos, _sin, _atan2 = math.cos, math.sin, math.atan2
_HALF_PI = math.pi / 2


def _is_scalar(x) -> bool:
    # float/int first: np.ndim costs ~1 us, this runs at 1 kHz in the planner
    return isinstance(x, (float, int)) or np.ndim(x) == 0


# --------------------------------------------------------------------------------------
# Kinematics and torque (eqs. 1-2)
# --------------------------------------------------------------------------------------

def speed_ratio(theta, p: ScvtParams):
    """Eq. 1: ω_out / ω_in = (r_i / r_o) tan θ. 0 at neutral, negative in reverse."""
    k = p.input_contact_radius / p.output_contact_radius
    if _is_scalar(theta):
        return k * math.tan(float(theta))
    return k * np.tan(np.asarray(theta, dtype=float))


def torque_ratio(theta, p: ScvtParams):
    """
    Eq. 2: T_out / T_in = (r_o / r_i) cot θ.

    Ideal (lossless) transmission: the product with :func:`speed_ratio` is 1. At neutral
    (θ = 0) the ratio is infinite: returned as ``inf`` (``copysign`` of θ's sign, so
    θ = -0.0 gives ``-inf``); no division error.
    """
    k = p.output_contact_radius / p.input_contact_radius
    if _is_scalar(theta):
        t = math.tan(float(theta))
        if t == 0.0:
            return math.copysign(math.inf, float(theta))
        return k / t
    t = np.tan(np.asarray(theta, dtype=float))
    with np.errstate(divide='ignore'):
        out = k / t
    zero = t == 0.0
    if np.any(zero):
        out = np.where(zero, np.copysign(np.inf, np.asarray(theta, dtype=float)), out)
    return out


def ratio_limits(p: ScvtParams) -> tuple[float, float]:
    """Speed ratios reachable within the variator's mechanical range (min < 0 < max)."""
    return speed_ratio(p.variator_angle_min, p), speed_ratio(p.variator_angle_max, p)


def variator_angle_for_ratio(ratio, p: ScvtParams, strict: bool = False):
    """
    Inverse of eq. 1: θ = atan(ratio · r_o / r_i). 0 → neutral, ratio < 0 → reverse.

    The result always lies in (-π/2, π/2). With ``strict=True`` a ratio the variator
    cannot reach (outside :func:`ratio_limits`) raises ``ValueError``; otherwise use
    :func:`clip_variator_angle`. A NaN or infinite ratio always raises ``ValueError``.
    """
    k = p.output_contact_radius / p.input_contact_radius
    if _is_scalar(ratio):
        r = float(ratio)
        if not math.isfinite(r):
            raise ValueError(f'speed ratio must be finite, got {r!r}')
        theta = math.atan(r * k)
        if strict and not p.variator_angle_min <= theta <= p.variator_angle_max:
            lo, hi = ratio_limits(p)
            raise ValueError(f'speed ratio {r:.6g} outside the reachable range '
                             f'[{lo:.6g}, {hi:.6g}] of the variator')
        return theta
    r = np.asarray(ratio, dtype=float)
    if not np.all(np.isfinite(r)):
        raise ValueError('speed ratio must be finite (NaN or inf in input)')
    theta = np.arctan(r * k)
    if strict and (np.any(theta < p.variator_angle_min) or np.any(theta > p.variator_angle_max)):
        lo, hi = ratio_limits(p)
        raise ValueError(f'speed ratio outside the reachable range [{lo:.6g}, {hi:.6g}]')
    return theta


def clip_variator_angle(theta: float, p: ScvtParams) -> float:
    """θ limited to the mechanical range [variator_angle_min, variator_angle_max]."""
    return min(max(float(theta), p.variator_angle_min), p.variator_angle_max)


# --------------------------------------------------------------------------------------
# Traction limit
# --------------------------------------------------------------------------------------

def traction_limit(p: ScvtParams, radius: float | None = None) -> float:
    """
    Largest torque one contact transmits without slipping: T_max = r µ_s N.

    ``radius`` is the disc's contact radius; default the smaller of r_i and r_o (the
    weakest disc contact). Paper example: 0.02 m · 0.1 · 981 N = 1.962 Nm.
    """
    r = min(p.input_contact_radius, p.output_contact_radius) if radius is None else radius
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f'contact radius must be finite and > 0, got {r!r}')
    return r * p.mu_static * p.normal_force


def slip_check(torque: float, p: ScvtParams, radius: float | None = None) -> tuple[bool, float]:
    """
    Check whether a contact carrying ``torque`` slips; return ``(slips, margin)``.

    margin = 1 − |T| / T_max: 1 unloaded, 0 at the limit, < 0 slipping. A NaN torque
    gives ``(False, nan)`` (unknown); an infinite one slips with margin -inf.
    """
    t_max = traction_limit(p, radius)
    t = float(torque)
    if math.isnan(t):
        return False, math.nan
    margin = 1.0 - abs(t) / t_max
    return margin < 0.0, margin


class TractionCheck(NamedTuple):
    """Traction at the contacts for one operating point (see :func:`traction_check`)."""

    slips: bool
    margin: float                 # of the most loaded contact; < 0 slips
    input_contact_torque: float   # |T| at the input-disc contact [Nm]
    output_contact_torque: float  # |T| at each output-disc contact [Nm]
    input_margin: float
    output_margin: float


def traction_check(input_force: float, output_force: float, p: ScvtParams,
                   output_contacts: int = 2) -> TractionCheck:
    """
    Slip check of an operating point given the contact forces of eq. 3.

    The input torque T_in = F_i r_i passes through the input-disc contact; the output
    torque T_out = F_o r_o is shared by ``output_contacts`` output discs (two: one per
    wheel, equal shares). Each is compared with its own T_max = r µ_s N.
    """
    if output_contacts < 1:
        raise ValueError('output_contacts must be >= 1')
    t_in = abs(float(input_force)) * p.input_contact_radius
    t_out = abs(float(output_force)) * p.output_contact_radius / output_contacts
    s_in, m_in = slip_check(t_in, p, p.input_contact_radius)
    s_out, m_out = slip_check(t_out, p, p.output_contact_radius)
    margins = [m for m in (m_in, m_out) if not math.isnan(m)]
    margin = min(margins) if margins else math.nan
    return TractionCheck(s_in or s_out, margin, t_in, t_out, m_in, m_out)


# --------------------------------------------------------------------------------------
# Shifting dynamics (eq. 3) and state form (eqs. 11-12)
# --------------------------------------------------------------------------------------

class ShiftCoefficients(NamedTuple):
    """Entries of A (eq. 3) and D = a11 a22 − a12 a21."""

    a11: float
    a12: float
    a21: float
    a22: float
    det: float


@functools.lru_cache(maxsize=64)
def shift_coefficients(p: ScvtParams) -> ShiftCoefficients:
    """a11 = 2(I_a+I_v+mε²)/ε, a12 = 2RI_v/ε², a21 = 2I_v/ε, a22 = I_s/R + 2RI_v/ε²."""
    eps, R = p.eccentric_distance, p.sphere_radius
    i_a, i_v, i_s, m = p.actuator_inertia, p.variator_inertia, p.sphere_inertia, p.variator_mass
    a11 = 2.0 * (i_a + i_v + m * eps * eps) / eps
    a12 = 2.0 * R * i_v / (eps * eps)
    a21 = 2.0 * i_v / eps
    a22 = i_s / R + 2.0 * R * i_v / (eps * eps)
    return ShiftCoefficients(a11, a12, a21, a22, a11 * a22 - a12 * a21)


def shift_matrix(p: ScvtParams) -> np.ndarray:
    """Return the 2x2 inertia matrix A of eq. 3 (units: kg m on row 1 col 1 etc.)."""
    c = shift_coefficients(p)
    return np.array([[c.a11, c.a12], [c.a21, c.a22]])


def shift_determinant(p: ScvtParams) -> float:
    """D = a11 a22 − a12 a21 computed from the entries of A."""
    return shift_coefficients(p).det


def shift_determinant_closed_form(p: ScvtParams) -> float:
    """Return the paper's printed D = 2 I_s (I_a+I_v+mε²)/(εR) + 4 R I_v (I_a+mε²)/ε³ (> 0)."""
    eps, R = p.eccentric_distance, p.sphere_radius
    i_a, i_v, i_s, m = p.actuator_inertia, p.variator_inertia, p.sphere_inertia, p.variator_mass
    return (2.0 * i_s * (i_a + i_v + m * eps * eps) / (eps * R)
            + 4.0 * R * i_v * (i_a + m * eps * eps) / eps ** 3)


def sphere_load(theta: float, input_force: float, output_force: float) -> float:
    """Right-hand side of the second row of eq. 3: F_i cos θ − F_o sin θ [N]."""
    return input_force * _cos(theta) - output_force * _sin(theta)


def shift_dynamics(theta: float, theta_dot: float, shifting_force: float,
                   input_force: float, output_force: float,
                   p: ScvtParams) -> tuple[float, float]:
    """
    Eq. 3 solved for the accelerations: returns ``(theta_ddot, omega_dot)``.

    θ̈ = (a22 F_s − a12 (F_i cos θ − F_o sin θ)) / D   (eq. 12)
    ω̇ = (a11 (F_i cos θ − F_o sin θ) − a21 F_s) / D
    ``theta_dot`` does not enter (no velocity terms in eq. 3); it is kept in the
    signature so the call reads like a state equation.
    """
    return shift_accelerations(theta, shifting_force, input_force, output_force,
                               shift_coefficients(p))


def shift_accelerations(theta: float, shifting_force: float, input_force: float,
                        output_force: float, c: ShiftCoefficients,
                        cos_theta: float | None = None,
                        sin_theta: float | None = None) -> tuple[float, float]:
    """
    Evaluate :func:`shift_dynamics` with the coefficients ``c`` = :func:`shift_coefficients`.

    The plant's RK4 stages hold them, and looking them up by the (hashed) parameter set
    costs more than the equation. A caller that already has cos θ and sin θ (the plant's
    stages do) may pass both; they must be ``math.cos(theta)`` and ``math.sin(theta)``.
    """
    a11, a12, a21, a22, det = c      # one unpack: cheaper than five field lookups
    if cos_theta is None or sin_theta is None:
        cos_theta, sin_theta = _cos(theta), _sin(theta)
    b2 = input_force * cos_theta - output_force * sin_theta
    inv_d = 1.0 / det
    return ((a22 * shifting_force - a12 * b2) * inv_d,
            (a11 * b2 - a21 * shifting_force) * inv_d)


def shift_state_derivative(x1: float, x2: float, shifting_force: float,
                           input_force: float, output_force: float,
                           p: ScvtParams) -> tuple[float, float]:
    """Eqs. 11-12: (ẋ1, ẋ2) for x1 = θ, x2 = θ̇."""
    theta_ddot, _ = shift_dynamics(x1, x2, shifting_force, input_force, output_force, p)
    return x2, theta_ddot


# --------------------------------------------------------------------------------------
# Equilibrium (13) and Jacobian (14)
# --------------------------------------------------------------------------------------

def force_magnitude(input_force: float, output_force: float) -> float:
    """ρ = √(F_i² + F_o²)."""
    return math.hypot(input_force, output_force)


def phase_angle(input_force: float, output_force: float) -> float:
    """
    atan2(F_i, F_o): the exact phase of F_o sin θ − F_i cos θ = ρ sin(θ − φ).

    Equal to :func:`equilibrium_angle` when F_o ≥ 0 (the forward-drive case, and the
    paper's); when F_o < 0 it lies in (π/2, π] or (−π, −π/2) outside the variator range.
    """
    return math.atan2(input_force, output_force)


def equilibrium_angle(input_force: float, output_force: float) -> float:
    """
    Eq. 13: φ = atan(F_i / F_o), the variator angle where F_i cos θ = F_o sin θ.

    Computed from atan2(F_i, F_o) folded into (−π/2, π/2], so it is defined for F_o = 0
    (φ = ±π/2) and F_i = F_o = 0 (φ = 0, no load: every angle is an equilibrium), and
    the sign follows the paper's reverse convention (F_o < 0, F_i > 0 → φ < 0).
    """
    if input_force == 0.0 and output_force == 0.0:
        return 0.0
    phi = _atan2(input_force, output_force)
    if phi > _HALF_PI:
        phi -= math.pi
    elif phi <= -_HALF_PI:
        phi += math.pi
    return phi


def state_jacobian(theta: float, input_force: float, output_force: float,
                   p: ScvtParams) -> np.ndarray:
    """∂(ẋ1, ẋ2)/∂(x1, x2) of eqs. 11-12 at any θ (F_s fixed)."""
    c = shift_coefficients(p)
    # ẋ2 = (a12/D)(F_o sin x1 − F_i cos x1) + (a22/D) F_s
    d = c.a12 / c.det * (output_force * math.cos(theta) + input_force * math.sin(theta))
    return np.array([[0.0, 1.0], [d, 0.0]])


def jacobian(input_force: float, output_force: float, p: ScvtParams) -> np.ndarray:
    """
    Eq. 14: Jacobian at the equilibrium θ = φ, θ̇ = 0, F_s = 0.

    [[0, 1], [(a12/D) ρ, 0]] for F_o ≥ 0 (a saddle: eigenvalues ±√((a12/D) ρ)). With
    F_o < 0 the in-range equilibrium has −ρ there (a centre), see :func:`phase_angle`.
    """
    return state_jacobian(equilibrium_angle(input_force, output_force),
                          input_force, output_force, p)


def jacobian_eigenvalues(input_force: float, output_force: float,
                         p: ScvtParams) -> np.ndarray:
    """Eigenvalues of :func:`jacobian` (complex array, ascending real part)."""
    ev = np.linalg.eigvals(jacobian(input_force, output_force, p).astype(complex))
    return ev[np.argsort(ev.real)]
