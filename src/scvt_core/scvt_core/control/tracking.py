"""
The paper's tracking test (Figs. 9-10) and a closed-loop simulator of eq. 3.

Pure Python (numpy, no rclpy).
"""
from __future__ import annotations

import math
from typing import Callable, NamedTuple, Optional

import numpy as np

from .law import ShiftControlLaw
from .. import model
from ..params import ScvtParams

__all__ = ['paper_reference', 'PAPER_INITIAL_ANGLE', 'SimulationResult', 'simulate_shift',
           'settling_time']


PAPER_INITIAL_ANGLE = math.radians(42.0)


def paper_reference(t: float, phi: float) -> tuple[float, float, float]:
    """θ_d = (π/3) sin(π t/2 + φ) and its two derivatives (the '+φ' reading, see doc)."""
    w = math.pi / 2.0
    a = math.pi / 3.0
    s, c = math.sin(w * t + phi), math.cos(w * t + phi)
    return a * s, a * w * c, -a * w * w * s


class SimulationResult(NamedTuple):
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    omega: np.ndarray
    theta_d: np.ndarray
    error: np.ndarray
    shifting_force: np.ndarray
    saturated: np.ndarray
    diverged_at: float     # first time |θ| left (−π/2, π/2) (nan: never)


def simulate_shift(p: ScvtParams, law: Optional[ShiftControlLaw], t_end: float,
                   theta0: float, theta_dot0: float = 0.0,
                   input_force: float = 1.0, output_force: float = 1.0,
                   reference: Optional[Callable[[float], tuple]] = None,
                   dt: float = 1e-3, control_period: float | None = None) -> SimulationResult:
    """
    Integrate eq. 3 with RK4 at ``dt``; the law runs every ``control_period``.

    ``control_period`` > 0: zero-order hold, like the 1 kHz node (default ``dt``);
    ``control_period=0``: the law inside every RK4 stage (continuous-time law, as in
    the paper's simulation). ``law=None`` is open loop (F_s = 0). ``reference(t)``
    returns (θ_d, θ̇_d, θ̈_d); default the paper's with φ from the forces. Stops early
    if θ leaves (−π/2, π/2) (open-loop divergence).
    """
    phi = model.equilibrium_angle(input_force, output_force)
    if reference is None:
        def reference(t, _phi=phi):
            return paper_reference(t, _phi)
    cp = dt if control_period is None else control_period
    n = int(round(t_end / dt)) + 1
    if cp < 0 or not math.isfinite(cp):
        raise ValueError('control_period must be finite and >= 0')
    every = max(1, int(round(cp / dt))) if cp > 0 else 1
    t = np.arange(n) * dt
    out = {k: np.full(n, np.nan) for k in ('theta', 'theta_dot', 'omega', 'theta_d', 'fs')}
    sat = np.zeros(n, dtype=bool)
    th, thd, om = float(theta0), float(theta_dot0), 0.0
    fs, saturated = 0.0, False
    diverged = math.nan
    fi, fo = input_force, output_force
    continuous = cp == 0.0

    def f(tk, x1, x2):
        """(θ̈, ω̇) with the law evaluated at this stage (continuous) or held (ZOH)."""
        u = fs
        if continuous and law is not None:
            u = law.compute(x1, x2, fi, fo, *reference(tk)).shifting_force
        return model.shift_dynamics(x1, x2, u, fi, fo, p)

    for k in range(n):
        tk = t[k]
        ref = reference(tk)
        if law is not None and (continuous or k % every == 0):
            co = law.compute(th, thd, fi, fo, *ref)
            fs, saturated = co.shifting_force, co.saturated
        out['theta'][k], out['theta_dot'][k], out['omega'][k] = th, thd, om
        out['theta_d'][k], out['fs'][k] = ref[0], fs
        sat[k] = saturated
        if abs(th) >= math.pi / 2:
            diverged = tk
            break
        if k == n - 1:
            break
        # RK4 on (θ, θ̇, ω)
        h = 0.5 * dt
        a1, w1 = f(tk, th, thd)
        v2 = thd + h * a1
        a2, w2 = f(tk + h, th + h * thd, v2)
        v3 = thd + h * a2
        a3, w3 = f(tk + h, th + h * v2, v3)
        v4 = thd + dt * a3
        a4, w4 = f(tk + dt, th + dt * v3, v4)
        th += dt / 6.0 * (thd + 2.0 * v2 + 2.0 * v3 + v4)
        thd += dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        om += dt / 6.0 * (w1 + 2.0 * w2 + 2.0 * w3 + w4)
    err = out['theta'] - out['theta_d']
    return SimulationResult(t, out['theta'], out['theta_dot'], out['omega'], out['theta_d'],
                            err, out['fs'], sat, diverged)


def settling_time(t: np.ndarray, e: np.ndarray, fraction: float = 0.01,
                  relative_to: str = 'initial') -> float:
    """
    First time after which |e| stays ≤ fraction · |e_ref| (nan if never).

    ``relative_to``: 'initial' (|e(0)|) or 'peak' (max |e|).
    """
    e = np.asarray(e, dtype=float)
    ok = np.isfinite(e)
    t, e = np.asarray(t)[ok], e[ok]
    ref = abs(e[0]) if relative_to == 'initial' else float(np.max(np.abs(e)))
    if relative_to not in ('initial', 'peak'):
        raise ValueError("relative_to must be 'initial' or 'peak'")
    above = np.nonzero(np.abs(e) > fraction * ref)[0]
    if above.size == 0:
        return float(t[0])
    last = above[-1]
    return float(t[last + 1]) if last + 1 < t.size else math.nan
