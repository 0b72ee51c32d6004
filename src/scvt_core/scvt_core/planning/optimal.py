"""
Least-energy wheel-speed profiles of a mission's runs and turns (pure Python, numpy/scipy).

The problem. A run or turn whose mission entry says ``profile: least_energy`` keeps the
duration T and the rotation D of its sine move (paper §5.3) and gets the rest-to-rest
wheel-speed shape of least electrical energy E = int |e i| dt (counted back to the
starting motor speed, see below), in the energy model of
:mod:`scvt_core.planning.optimal_model` (the computed-torque motor model, copper loss
R i^2, the spin loss and motor friction when ``losses``). The switch periods and the
waits stay as planned. Limits, each a constraint of the optimisation:

- rim speed <= the mission's (or the entry's) max_speed; |rim acceleration| <= the
  mission's max_acceleration and the traction limit T_max = r mu_s N of the output discs
  (:func:`~scvt_core.planning.predictor.traction_acceleration_limit`), as the sine plan;
- the wheel never turns back (speed >= 0 in the direction of the move);
- the motor speed within the band [motor_speed_min_rpm, motor_speed_max_rpm] of the
  mission's limits (the paper's 6500-7000 rpm), in the energy model;
- the variator angle within max_variator_fraction of its range;
- the shift controller's bandwidth: the references the mission runner gives it
  (:func:`~scvt_core.planning.predictor.variator_reference` at the model's motor speed)
  keep |theta_dot_d| <= rate_fraction variator_rate_max and |theta_ddot_d| <=
  omega_n^2 max_tracking_error (omega_n of the loop's gains, case A: 10 rad/s): the
  reference acceleration a loop of that bandwidth follows within max_tracking_error
  even with no feed-forward of it (e = theta_ddot_d / omega_n^2 in steady state).

The method. The speed shape is a quintic B-spline of tau/T
(:class:`~scvt_core.planning.profile.SplineProfile`, ``coefficients`` of them, the four
end ones 0 so that speed and acceleration start and end at 0, the others >= 0 so that
the wheel never turns back, their integral fixed so that the move covers D). The runs
and turns are optimised one after the other, in time order, each from the motor speed the
plan before it leaves, by SLSQP (scipy.optimize.minimize): the objective is the move's
own energy plus what its end motor speed is worth to the rest of the mission,
g omega_end (g = dE_rest/d omega_end, by finite difference of the rest of the plan: a
slower motor draws more current later). E is counted back to the starting motor speed
(``count_back``, default: + energy.flywheel_recharge, the batch's headline figure), so a
plan that leaves the motor slower at its end pays for the flywheel's recharge; with
``count_back=False`` E ends with the mission (the last move then has g = 0, and a motor
that ends slower, the flywheel's energy spent and owed to the next mission, counts as a
saving). The start is the spline closest to the sine move (non-negative least
squares). A move keeps its sine profile when no admissible shape costs less. At the end
both plans are evaluated on the fine ``check_step`` grid: when the optimised plan is not
cheaper in total, every move goes back to the sine.

A run or turn whose sine move breaks one of these limits (the motor band, say) and for
which no admissible shape is found is refused with a :class:`MissionError` that names the
entry and the limit.

    python -m scvt_core.planning.optimal config/missions/paper.yaml [--ideal] [--raw]
        [--json]

prints the report (:mod:`scvt_core.planning.optimal_report`).
"""
from __future__ import annotations

from collections import OrderedDict
import dataclasses
from dataclasses import dataclass
import math
import time

import numpy as np

from .mission import MissionError
from .optimal_limits import (check_move, LIMIT_NAMES, move_limits, MoveLimits, N_LINEAR,
                             point_margins, RPM)
from .optimal_model import EnergyModel
from .plan import Plan
from .profile import ProfileKind, SineProfile, SPLINE_DEGREE, spline_knots, SplineProfile
from ..control import CASE_A, Gains
from ..energy import flywheel_recharge

__all__ = ['OptimalConfig', 'MoveResult', 'OptimalResult', 'optimise_plan', 'main']

_FEASIBLE_TOL = 1e-6         # normalised constraint margin still taken as met
_CHECK_TOL = 1e-3            # ... on the check grid (the optimisation grid is coarser)
# [J] a shape must save more than this to replace the sine: the model's error on the
# optimisation grid is of the order of 10 mJ per move (against the check grid)
_GAIN_TOL = 0.05
_SENSITIVITY_STEP = 0.5      # [rad/s] of the end motor speed, for g = dE_rest/domega
_CACHE = 64                  # simulations kept per move (SLSQP asks for the same point)
_LINEAR_POINTS = 401         # grid of the speed and acceleration limits of a move


@dataclass(frozen=True)
class OptimalConfig:
    """How least-energy moves are computed (see the module docstring)."""

    losses: bool = True                  # spin loss + motor friction in the energy model
    spin_form: str = 'polar'             # scvt_core.spin_loss form
    step: float = 0.15                   # RK4 step of the optimisation [s], at most
    min_steps: int = 16                  # ... and at least this many steps per move
    check_step: float = 0.02             # RK4 step of the final comparison and checks [s]
    coefficients: int = 10               # B-spline coefficients of a move (4 fixed at 0)
    gains: Gains = CASE_A                # the shift loop the references must suit
    max_tracking_error: float = math.radians(2.0)   # [rad]: |theta_ddot_d| <= omega_n^2 e
    rate_fraction: float = 0.9           # share of scvt.variator_rate_max
    count_back: bool = True              # E + energy.flywheel_recharge (to the start speed)
    max_iterations: int = 60             # SLSQP iterations per move
    tolerance: float = 0.01              # [J] SLSQP's ftol: the energy change it stops at

    def __post_init__(self):
        for name in ('losses', 'count_back'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'OptimalConfig.{name} must be a bool, got '
                                 f'{getattr(self, name)!r}')
        from .. import spin_loss
        if self.spin_form not in spin_loss.FORMS:
            raise ValueError(f'OptimalConfig.spin_form must be one of {spin_loss.FORMS}, got '
                             f'{self.spin_form!r}')
        for name in ('step', 'check_step', 'max_tracking_error', 'rate_fraction',
                     'tolerance'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) \
                    or not math.isfinite(v) or v <= 0:
                raise ValueError(f'OptimalConfig.{name} must be a finite number > 0, '
                                 f'got {v!r}')
        if self.step > 0.2 or self.check_step > self.step:
            raise ValueError(f'OptimalConfig: need check_step <= step <= 0.2 s, got '
                             f'{self.check_step!r}, {self.step!r}')
        if self.rate_fraction > 1.0:
            raise ValueError(f'OptimalConfig.rate_fraction must be <= 1, got '
                             f'{self.rate_fraction!r}')
        for name, lo in (('coefficients', SPLINE_DEGREE + 1), ('max_iterations', 1),
                         ('min_steps', 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f'OptimalConfig.{name} must be an integer >= {lo}, got '
                                 f'{v!r}')
        if not isinstance(self.gains, Gains) or not self.gains.omega_n > 0:
            raise ValueError(f'OptimalConfig.gains must be control Gains with k1 > 0, got '
                             f'{self.gains!r}')

    @property
    def max_variator_accel(self) -> float:
        """Return the |theta_ddot_d| bound [rad/s^2]: omega_n^2 max_tracking_error."""
        return self.gains.omega_n ** 2 * self.max_tracking_error

    def model(self, params) -> EnergyModel:
        return EnergyModel(params, self.losses, self.spin_form)

    def limits(self, plan: Plan, seg) -> MoveLimits:
        return move_limits(plan, seg, self.rate_fraction, self.max_variator_accel)


@dataclass(frozen=True)
class MoveResult:
    """What the optimisation did with one run or turn."""

    segment_index: int
    label: str
    profile: ProfileKind         # LEAST_ENERGY, or SINE when nothing cheaper was found
    objective_sine: float        # move energy + g omega_end [J], optimisation grid
    objective: float
    end_value: float             # g = dE_rest / d omega_end [J s/rad]
    iterations: int
    message: str
    margins: tuple = ()          # of the chosen profile on the check grid, LIMIT_NAMES

    @property
    def binding(self) -> str:
        """Return the limit with the least margin."""
        return LIMIT_NAMES[int(np.argmin(self.margins))] if self.margins else ''


@dataclass(frozen=True)
class OptimalResult:
    """The least-energy optimisation of a plan (Plan.optimisation)."""

    config: OptimalConfig
    omega0: float                # motor speed at the start [rad/s]
    moves: tuple                 # MoveResult, in time order
    baseline: tuple              # the plan's segments with their sine moves
    energy_sine: float           # E of the sine plan in the model, check grid [J]
    energy: float                # with the chosen profiles [J] (both counted back with
    #                              config.count_back)
    wall_time: float             # [s]
    reverted: bool = False       # all moves back to the sine (no total saving)

    @property
    def saving(self) -> float:
        return self.energy_sine - self.energy

    @property
    def saving_fraction(self) -> float:
        return self.saving / self.energy_sine if self.energy_sine > 0 else 0.0


class _Move:
    """
    The optimisation of one run or turn.

    It holds the spline basis on its grid, the cached simulations, the objective and the
    constraints of SLSQP.
    """

    def __init__(self, model: EnergyModel, seg, omega0: float, end_value: float,
                 limits: MoveLimits, config: OptimalConfig):
        self.model, self.seg, self.omega0, self.g = model, seg, float(omega0), end_value
        self.limits, self.config = limits, config
        T, D = seg.duration, abs(seg.wheel_angle)
        self.sgn = -1.0 if seg.wheel_angle < 0 else 1.0
        self.n, self.h = model.grid(T, min(config.step, T / config.min_steps))
        x = np.linspace(0.0, 1.0, 2 * self.n + 1)
        from scipy.interpolate import BSpline    # (loaded when a plan is optimised)
        nc = config.coefficients
        knots = spline_knots(nc)
        eye = np.eye(nc)
        basis = [BSpline(knots, eye[k], SPLINE_DEGREE) for k in range(2, nc - 2)]

        def design(x, d):
            return np.column_stack([b.derivative(d)(x) if d else b(x) for b in basis])

        self.B = [design(x, d) for d in range(3)]
        # the kinematic limits on a finer grid (their peaks fall between the RK4 points)
        xd = np.linspace(0.0, 1.0, _LINEAR_POINTS)
        self.B_dense = [design(xd, d) for d in range(2)]
        self.scale = (D / T, D / T ** 2, D / T ** 3)     # u, u', u'' -> |v|, |a|, |j|
        self.area = SplineProfile.coefficient_integrals(nc)[2:nc - 2]
        self.t = seg.t_start + np.linspace(0.0, T, self.n + 1)
        self._cache: OrderedDict = OrderedDict()

    # the move of the free coefficients c ---------------------------------------------
    def wheel(self, c):
        """(v, a, j) at the grid's points and half steps, signed."""
        return tuple(self.sgn * s * (B @ c) for s, B in zip(self.scale, self.B))

    def profile(self, c) -> SplineProfile:
        full = np.concatenate(([0.0, 0.0], np.maximum(c, 0.0), [0.0, 0.0]))
        return SplineProfile.from_weights(self.seg.wheel_angle, self.seg.duration, full)

    def simulate(self, c):
        key = np.asarray(c, dtype=float).tobytes()
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        v, a, j = self.wheel(c)
        out = self._run(v, a, j)
        self._cache[key] = out
        if len(self._cache) > _CACHE:
            self._cache.popitem(last=False)
        return out

    def _run(self, v, a, j):
        """
        Return (objective, margins of the limits that need the motor speed).

        They are those of the wheel samples (v, a, j) at the points and half steps.
        """
        m = self.model
        try:
            omega = m.integrate(self.omega0, self.h, v, a, self.seg.mode)
        except ValueError:           # the motor stalls: as bad as it gets
            return math.inf, np.full((len(LIMIT_NAMES) - N_LINEAR) * (self.n + 1), -1.0)
        objective = m.energy(self.t, omega) + self.g * float(omega[-1])
        margins = point_margins(m, self.seg, omega, v[::2], a[::2], j[::2], self.limits)
        return objective, margins[N_LINEAR:].ravel()

    def linear_constraints(self):
        """Return (A, b) of the kinematic limits A c + b >= 0: speed, acceleration (both signs)."""
        L = self.limits
        B0, B1 = self.B_dense
        A = np.vstack((-self.scale[0] * B0 / L.speed, -self.scale[1] * B1 / L.accel,
                       self.scale[1] * B1 / L.accel))
        return A, np.ones(A.shape[0])

    def sine_start(self, sine: SineProfile):
        """
        Return the free coefficients of the spline nearest the sine move (NNLS).

        They are scaled to cover D.
        """
        x = np.linspace(0.0, 1.0, 2 * self.n + 1)
        _, v, _, _ = sine.evaluate(x * self.seg.duration)
        from scipy.optimize import nnls
        c, _ = nnls(self.B[0], np.abs(v) / self.scale[0])
        return c / float(self.area @ c)

    def margins_sine(self, sine: SineProfile):
        tau = np.linspace(0.0, self.seg.duration, 2 * self.n + 1)
        _, v, a, j = sine.evaluate(tau)
        return self._run(v, a, j)

    def solve(self, c0):
        """SLSQP from c0: (c, iterations, message), c scaled to cover D exactly."""
        from scipy.optimize import minimize
        A, b = self.linear_constraints()
        obj0 = self.simulate(c0)[0]
        ref = obj0 if math.isfinite(obj0) else 0.0
        cons = [{'type': 'eq', 'fun': lambda c: np.array([self.area @ c - 1.0]),
                 'jac': lambda c: self.area[None, :]},
                {'type': 'ineq', 'fun': lambda c: A @ c + b, 'jac': lambda c: A},
                {'type': 'ineq', 'fun': lambda c: self.simulate(c)[1]}]
        # the objective in J relative to the start: SLSQP stops at a change of ftol [J]
        res = minimize(lambda c: self.simulate(c)[0] - ref, c0, method='SLSQP',
                       bounds=[(0.0, None)] * len(c0), constraints=cons,
                       options={'maxiter': self.config.max_iterations,
                                'ftol': self.config.tolerance})
        c = np.maximum(res.x, 0.0)
        area = float(self.area @ c)
        return (c / area if area > 0 else c0), int(res.nit), str(res.message)

    def admissible(self, c) -> bool:
        A, b = self.linear_constraints()
        obj, margins = self.simulate(c)
        return (math.isfinite(obj) and abs(self.area @ c - 1.0) < 1e-6
                and float(np.min(A @ c + b)) >= -_FEASIBLE_TOL
                and float(np.min(margins)) >= -_FEASIBLE_TOL)


def _recharge(model: EnergyModel, omega0: float, omega_end: float,
              config: OptimalConfig) -> float:
    """Return what E counts after the mission: the flywheel's recharge with ``count_back``."""
    if not config.count_back:
        return 0.0
    return flywheel_recharge(model.params.motor, omega0, omega_end)


def _end_values(model: EnergyModel, segments: list, start: dict, moves: list,
                config: OptimalConfig) -> dict:
    """
    Return g = dE_rest / d omega_end of each move.

    It is a finite difference of the rest of the plan, its sine moves, and of the recharge
    with ``count_back``.
    """
    out = {}
    for k in moves:
        rest = segments[k + 1:]
        w_end = start[k + 1] if k + 1 < len(segments) else start['end']

        def energy_from(w):
            e = 0.0
            for s in rest:
                r = model.segment(s, w, config.step, terms=False)
                e += r.terms['energy']
                w = float(r.omega[-1])
            return e + _recharge(model, start[0], w, config)

        out[k] = (energy_from(w_end + _SENSITIVITY_STEP) - energy_from(w_end)) \
            / _SENSITIVITY_STEP
    return out


def _starts(model: EnergyModel, segments: list, omega0: float, step: float) -> dict:
    """Motor speed at the start of each segment (and 'end') through ``segments``."""
    w, out = omega0, {}
    for k, s in enumerate(segments):
        out[k] = w
        w = float(model.segment(s, w, step, terms=False).omega[-1])
    out['end'] = w
    return out


def _margins(model: EnergyModel, seg, run, limits: MoveLimits) -> np.ndarray:
    """
    Return check_move of plan segment ``seg`` from its model run ``run`` (SegmentEnergy).

    The speed and acceleration peaks come from the profile's own (finer) grid.
    """
    prof = seg.profile
    _, v, a, j = prof.evaluate(run.t - seg.t_start)
    m = check_move(model, seg, run.omega, v, a, j, limits)
    m[0] = min(m[0], 1.0 - prof.peak_speed / limits.speed)
    m[1] = min(m[1], 1.0 - prof.peak_acceleration / limits.accel)
    return m


def _sine_error(plan: Plan, seg, model: EnergyModel, omega0: float, mv,
                limits: MoveLimits) -> MissionError:
    """
    Return the refusal of a move whose sine breaks a limit and has no admissible shape.

    SLSQP found no admissible shape for the move; the refusal names the limit the sine move
    breaks most.
    """
    tau = np.linspace(0.0, seg.duration, 2 * mv.n + 1)
    _, v, a, j = seg.profile.evaluate(tau)
    omega = model.integrate(omega0, mv.h, v, a, seg.mode)
    m = check_move(model, seg, omega, v[::2], a[::2], j[::2], limits)
    k = int(np.argmin(m))
    detail = ''
    if LIMIT_NAMES[k].startswith('motor speed band'):
        detail = (f': the motor speed reaches {np.min(omega) * RPM:.0f}..'
                  f'{np.max(omega) * RPM:.0f} rpm, band {limits.omega_min * RPM:.0f}..'
                  f'{limits.omega_max * RPM:.0f} rpm')
    return MissionError(
        f'least_energy: no admissible profile of {seg.duration:.3f} s found; the sine move '
        f'breaks the {LIMIT_NAMES[k]} limit{detail} (margin {m[k]:+.3f})',
        plan.mission.entry_name(seg.mission_index))


def optimise_plan(plan: Plan, config: OptimalConfig | None = None,
                  omega0: float | None = None):
    """
    Return (segments, OptimalResult): the plan's segments with the least_energy moves re-shaped.

    The least_energy runs and turns are re-shaped as the module docstring says. ``omega0``:
    motor speed at the start (default the model's idle speed). Raises :class:`MissionError`
    for a move with no admissible profile.
    """
    config = OptimalConfig() if config is None else config
    if not isinstance(config, OptimalConfig):
        raise TypeError(f'optimal must be an OptimalConfig, got {type(config).__name__}')
    wall0 = time.perf_counter()
    model = config.model(plan.params)
    w0 = model.idle_speed() if omega0 is None else float(omega0)
    if not (math.isfinite(w0) and w0 > 0):
        raise ValueError(f'omega0 must be finite and > 0, got {omega0!r}')
    baseline = list(plan.segments)
    segs = list(baseline)
    moves = [k for k, s in enumerate(segs) if s.type.is_motion and
             plan.mission.profile_of(s.mission_index) == ProfileKind.LEAST_ENERGY]
    starts = _starts(model, segs, w0, config.step)
    g = _end_values(model, segs, starts, moves, config)
    results, sine_ok = [], {}
    w, k_done = w0, 0
    for k in moves:
        for s in segs[k_done:k]:             # the plan up to this move, as chosen so far
            w = float(model.segment(s, w, config.step, terms=False).omega[-1])
        seg = segs[k]
        lim = config.limits(plan, seg)
        mv = _Move(model, seg, w, g[k], lim, config)
        obj_sine, margins_sine = mv.margins_sine(seg.profile)
        sine_ok[k] = float(np.min(margins_sine)) >= -_FEASIBLE_TOL
        c, nit, msg = mv.solve(mv.sine_start(seg.profile))
        ok = mv.admissible(c)
        obj = mv.simulate(c)[0] if ok else math.inf
        if ok and (obj < obj_sine - _GAIN_TOL or not sine_ok[k]):
            segs[k] = dataclasses.replace(seg, profile=mv.profile(c))
            kind = ProfileKind.LEAST_ENERGY
        elif sine_ok[k]:
            kind, obj = ProfileKind.SINE, obj_sine
            msg = f'the sine move kept: no admissible shape costs less ({msg})'
        else:
            raise _sine_error(plan, seg, model, w, mv, lim)
        results.append(MoveResult(seg.index, seg.label, kind, obj_sine, obj, g[k], nit, msg))
        w = float(model.segment(segs[k], w, config.step, terms=False).omega[-1])
        k_done = k + 1

    def keep_sine(i: int, why: str) -> None:
        k = moves[i]
        segs[k] = baseline[k]
        results[i] = dataclasses.replace(results[i], profile=ProfileKind.SINE,
                                         objective=results[i].objective_sine,
                                         message=f'the sine move kept: {why}')

    # the check on the fine grid: every limit (a shape that misses one gives way to its
    # sine move), then the total (the sine plan when the optimised one costs more)
    e_sine = model.segments(baseline, config.check_step, w0)
    e_opt = model.segments(segs, config.check_step, w0)
    for i, k in enumerate(moves):
        if results[i].profile != ProfileKind.LEAST_ENERGY:
            continue
        m = _margins(model, segs[k], e_opt.segments[k], config.limits(plan, segs[k]))
        if float(np.min(m)) < -_CHECK_TOL:
            missed = LIMIT_NAMES[int(np.argmin(m))]
            if not sine_ok[k]:
                raise MissionError(f'least_energy: neither the sine move nor the optimised '
                                   f'shape keeps the {missed} limit',
                                   plan.mission.entry_name(segs[k].mission_index))
            keep_sine(i, f'the optimised shape misses the {missed} limit on the check grid')
            e_opt = model.segments(segs, config.check_step, w0)

    def energy(pe) -> float:           # the objective's E
        return pe.total() + _recharge(model, w0, pe.omega_end, config)

    es, eo = energy(e_sine), energy(e_opt)
    reverted = eo > es
    if reverted:
        for i, k in enumerate(moves):
            if sine_ok[k] and results[i].profile == ProfileKind.LEAST_ENERGY:
                keep_sine(i, 'the optimised plan costs more in total')
        e_opt = model.segments(segs, config.check_step, w0)
        eo = energy(e_opt)
    for i, k in enumerate(moves):
        m = _margins(model, segs[k], e_opt.segments[k], config.limits(plan, segs[k]))
        results[i] = dataclasses.replace(results[i], margins=tuple(float(x) for x in m))
    return segs, OptimalResult(config, w0, tuple(results), tuple(baseline), es, eo,
                               time.perf_counter() - wall0, reverted)


def main(argv=None) -> int:
    """Run the report of :mod:`scvt_core.planning.optimal_report` (0, or 2 on bad input)."""
    from .optimal_report import main as report_main
    return report_main(argv)


if __name__ == '__main__':
    import sys
    sys.exit(main())
