"""
Energy accounting: E = ∫ |e_a(t) · i_a(t)| dt (paper §5.3, Table 3).

Pure Python (numpy). One implementation, used by the batch simulator, the
differential-drive baseline, the planner's running total and the offline bag report.

Rule: trapezoid over the samples' own time stamps, on the absolute power
|e·i| sampled at each stamp. Intervals longer than ``max_gap`` are NOT bridged: they
contribute nothing and are reported as gaps, so a lost stretch of data is visible
instead of being filled with a straight line.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ['EnergyResult', 'integrate_energy', 'absolute_power', 'RULE', 'EnergyMeter',
           'flywheel_recharge']

RULE = 'trapezoid on |e*i| over sample stamps; intervals > max_gap not bridged'


@dataclass
class EnergyResult:
    energy: float                      # [J]
    duration: float                    # covered time (gaps excluded) [s]
    samples: int
    rule: str = RULE
    gaps: list = field(default_factory=list)   # [(t_start, t_end), ...] not bridged
    non_monotonic: int = 0             # samples dropped because their stamp went backwards
    non_finite: int = 0                # samples dropped because e or i was NaN/inf

    @property
    def gap_time(self) -> float:
        return float(sum(b - a for a, b in self.gaps))

    @property
    def average_power(self) -> float:
        return self.energy / self.duration if self.duration > 0 else float('nan')


def absolute_power(voltage, current) -> np.ndarray:
    return np.abs(np.asarray(voltage, dtype=float) * np.asarray(current, dtype=float))


def integrate_energy(t, voltage, current, max_gap: float = 0.05) -> EnergyResult:
    """
    E = ∫|e·i| dt by the trapezoid rule over stamps ``t`` [s].

    Non-finite samples and samples whose stamp does not increase are dropped and
    counted; intervals longer than ``max_gap`` seconds are reported and skipped.
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(voltage, dtype=float)
    i = np.asarray(current, dtype=float)
    if not (t.shape == e.shape == i.shape) or t.ndim != 1:
        raise ValueError('t, voltage and current must be 1-D arrays of the same length')
    if not np.isfinite(max_gap) or max_gap <= 0:
        raise ValueError('max_gap must be a finite number > 0')
    finite = np.isfinite(t) & np.isfinite(e) & np.isfinite(i)
    non_finite = int((~finite).sum())
    t, e, i = t[finite], e[finite], i[finite]
    # keep strictly increasing stamps only (drop repeats / stamps going backwards)
    if t.size:
        running_max = np.maximum.accumulate(t)
        keep = np.ones(t.size, dtype=bool)
        keep[1:] = t[1:] > running_max[:-1]
        non_monotonic = int((~keep).sum())
        t, e, i = t[keep], e[keep], i[keep]
    else:
        non_monotonic = 0
    if t.size < 2:
        return EnergyResult(0.0, 0.0, int(t.size), non_monotonic=non_monotonic,
                            non_finite=non_finite)
    p = np.abs(e * i)
    dt = np.diff(t)
    ok = dt <= max_gap
    energy = float(np.sum(0.5 * (p[1:] + p[:-1]) * dt * ok))
    gap_idx = np.nonzero(~ok)[0]
    gaps = [(float(t[k]), float(t[k + 1])) for k in gap_idx]
    return EnergyResult(energy, float(np.sum(dt[ok])), int(t.size), gaps=gaps,
                        non_monotonic=non_monotonic, non_finite=non_finite)


class EnergyMeter:
    """
    Energy meter: E = ∫|e·i| dt sample by sample, by the rule of :func:`integrate_energy`.

    Trapezoid over the stamps; a gap longer than ``max_gap`` or a stamp that does not
    increase is not bridged; non-finite samples are dropped.
    """

    def __init__(self, max_gap: float = 0.05):
        if not (np.isfinite(max_gap) and max_gap > 0):
            raise ValueError('max_gap must be a finite number > 0')
        self.max_gap = float(max_gap)
        self.reset()

    def reset(self) -> None:
        self.energy = 0.0
        self.gaps = 0
        self._last = None            # (t, |e i|)

    def add(self, t: float, voltage: float, current: float) -> None:
        p = abs(voltage * current)
        if not (np.isfinite(t) and np.isfinite(p)):
            return
        last = self._last
        if last is not None:
            dt = t - last[0]
            if dt <= 0.0:
                return
            if dt <= self.max_gap:
                self.energy += 0.5 * (p + last[1]) * dt
            else:
                self.gaps += 1
        self._last = (t, p)


def flywheel_recharge(motor_params, omega_start: float, omega_end: float) -> float:
    """
    Return the energy to bring the input side (J_eq) back from ``omega_end`` to ``omega_start``.

    A motor at the rated voltage V draws (V / K_t) J_eq (omega_start - omega_end) [J] for it,
    speeds in [rad/s] (the torque K_t i that accelerates J_eq needs i, and V i is drawn
    meanwhile). ``raw + recharge`` is a run's energy counted back to its starting motor
    speed, the figure comparable with a run that ends where it began (Table 3's); NaN when
    either speed is not finite.
    """
    per = motor_params.rated_voltage / motor_params.torque_constant * \
        motor_params.equivalent_inertia
    if not (np.isfinite(omega_start) and np.isfinite(omega_end)):
        return float('nan')
    return float(per * (omega_start - omega_end))
