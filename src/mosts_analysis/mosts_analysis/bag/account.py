"""The energy account of one recorded run (paper §5.3, Table 3), from decoded arrays.

Pure Python (numpy), no rclpy. E = ∫|e_a i_a| dt over the samples' own header stamps
with :func:`scvt_core.energy.integrate_energy` (trapezoid, gaps not bridged), for
the whole run and per mission segment (segments cut at the stamps where
``mission/state`` changes segment). Per-segment energies partition the intervals of
the whole run, so they sum to the total. Also: peak and start-up current, average
power, motor-speed band, distance (odom, else wheel speeds), J/m, sampling quality,
and the differential-drive baseline (scvt_core.diffdrive) on the same recorded
wheel trajectory, beside the paper's Table 3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scvt_core import energy as energy_mod
from scvt_core import vehicle as vehicle_mod

__all__ = ['PAPER_TABLE3', 'RunData', 'Segment', 'clean_samples', 'segment_boundaries',
           'build_account', 'SEGMENT_NAMES']

# Kim, Park & Park (IJRR 2002) Table 3 [J]
PAPER_TABLE3 = {
    'mosts_simulation': 727.86,
    'mosts_experiment': 1294.92,
    'diffdrive_simulation': 1389.61,
}

SEGMENT_NAMES = {0: 'idle', 1: 'straight', 2: 'switch_to_pivot', 3: 'pivot',
                 4: 'switch_to_drive', 5: 'stopping', 6: 'done', 7: 'aborted'}

RPM = 60.0 / (2.0 * math.pi)


@dataclass
class RunData:
    """Series of one run; times in seconds relative to ``t0_ns`` (header stamps)."""
    t0_ns: int
    motor_t: np.ndarray
    voltage: np.ndarray
    current: np.ndarray
    motor_speed: np.ndarray
    scvt_t: np.ndarray | None = None
    variator_angle: np.ndarray | None = None
    left_output_speed: np.ndarray | None = None
    right_output_speed: np.ndarray | None = None
    wheel_t: np.ndarray | None = None           # wheel speeds (from scvt/state or joints)
    wheel_left: np.ndarray | None = None
    wheel_right: np.ndarray | None = None
    wheel_source: str = ''
    odom_t: np.ndarray | None = None
    odom_x: np.ndarray | None = None
    odom_y: np.ndarray | None = None
    mission_t: np.ndarray | None = None
    mission_index: np.ndarray | None = None
    mission_type: np.ndarray | None = None
    mission_label: np.ndarray | None = None
    mission_name: str = ''
    notes: list = field(default_factory=list)


@dataclass
class Segment:
    index: int                 # mission segment index (-1 before the mission)
    type: int
    name: str
    label: str
    t_start: float
    t_end: float
    first: int                 # sample indices [first, last] of the cleaned motor data
    last: int


def clean_samples(t, e, i):
    """The samples integrate_energy keeps (finite, strictly increasing stamps), as index
    array, so segments can be cut on exactly the data the total is computed on."""
    t = np.asarray(t, float)
    finite = np.isfinite(t) & np.isfinite(e) & np.isfinite(i)
    idx = np.nonzero(finite)[0]
    tt = t[idx]
    if tt.size:
        rmax = np.maximum.accumulate(tt)
        keep = np.ones(tt.size, bool)
        keep[1:] = tt[1:] > rmax[:-1]
        idx = idx[keep]
    return idx


def segment_boundaries(mt, mindex, mtype, mlabel):
    """[(t_change, index, type, label)] where the mission's segment changes."""
    if mt is None or len(mt) == 0:
        return []
    order = np.argsort(mt, kind='stable')
    out = []
    prev = None
    for k in order.tolist():
        key = (int(mindex[k]), int(mtype[k]))
        if key != prev:
            out.append((float(mt[k]), key[0], key[1], str(mlabel[k]) if mlabel is not None
                        else ''))
            prev = key
    return out


def _segments(t, bounds):
    """Segments over the cleaned stamps ``t``: segment k owns the intervals that start
    in [t_change_k, t_change_k+1) -- samples [first, last] with last = first sample of
    the next segment -- so the segments partition the intervals of the run."""
    n = t.size
    if n == 0:
        return []
    starts = [(float(t[0]), -1, 0, 'before mission' if bounds else 'whole run', '')]
    starts += [(tc, idx, typ, SEGMENT_NAMES.get(typ, f'type {typ}'), label)
               for tc, idx, typ, label in bounds]
    segs = []
    for k, (ts, idx, typ, name, label) in enumerate(starts):
        has_next = k + 1 < len(starts)
        te = starts[k + 1][0] if has_next else max(ts, float(t[-1]))
        a = 0 if k == 0 else min(int(np.searchsorted(t, ts, 'left')), n - 1)
        b = min(int(np.searchsorted(t, te, 'left')), n - 1) if has_next else n - 1
        if k == 0 and b <= a:
            continue                                  # nothing before the mission
        segs.append(Segment(idx, typ, name, label, ts, te, a, max(a, b)))
    return segs


def _interp_band(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    return {'min': float(x.min()), 'max': float(x.max()),
            'p01': float(np.percentile(x, 1)), 'p99': float(np.percentile(x, 99))}


def _distance(run: RunData, params):
    if run.odom_t is not None and run.odom_x is not None and len(run.odom_x) > 1:
        order = np.argsort(run.odom_t, kind='stable')
        x, y = np.asarray(run.odom_x)[order], np.asarray(run.odom_y)[order]
        ok = np.isfinite(x) & np.isfinite(y)
        x, y = x[ok], y[ok]
        if x.size > 1:
            return float(np.sum(np.hypot(np.diff(x), np.diff(y)))), 'odom'
    if run.wheel_t is not None and len(run.wheel_t) > 1:
        v, _w = vehicle_mod.wheel_speeds_to_twist(run.wheel_left, run.wheel_right,
                                                  params.vehicle)
        t = np.asarray(run.wheel_t, float)
        av = np.abs(v)
        ok = np.isfinite(t) & np.isfinite(av)
        t, av = t[ok], av[ok]
        if t.size > 1:
            return float(np.sum(0.5 * (av[1:] + av[:-1]) * np.diff(t))), run.wheel_source
    return float('nan'), 'none'


def _sampling(t):
    t = np.asarray(t, float)
    if t.size < 2:
        return {'samples': int(t.size)}
    dt = np.diff(t)
    med = float(np.median(dt))
    irregular = int(np.sum(np.abs(dt - med) > 0.5 * med)) if med > 0 else int(dt.size)
    return {'samples': int(t.size), 'dt_median': med, 'dt_min': float(dt.min()),
            'dt_max': float(dt.max()), 'rate': 1.0 / med if med > 0 else float('nan'),
            'irregular_intervals': irregular}


def _smooth(t, x, window):
    """Centred moving average over ``window`` seconds (on the sample grid)."""
    if window <= 0 or t.size < 3:
        return x
    dt = float(np.median(np.diff(t)))
    k = int(round(window / dt)) if dt > 0 else 1
    if k < 2:
        return x
    kernel = np.ones(k) / k
    pad = k // 2
    xp = np.concatenate([np.full(pad, x[0]), x, np.full(k - 1 - pad, x[-1])])
    return np.convolve(xp, kernel, mode='valid')


def baseline_energy(run: RunData, params, gear_ratio: float = 6.0, smoothing: float = 0.02):
    """Differential-drive energy on the recorded wheel trajectory (H-SIM's model).

    The model differentiates the wheel speeds (computed torque), so the recorded speeds
    are first smoothed by a ``smoothing``-second moving average (sensor noise and
    quantization would otherwise turn into huge accelerations). Headline: the paper's
    own load model (constant load torque + rotor inertia, as mosts_sim.batch reports
    it); also with the 50 kg body's inertia at the wheels."""
    if run.wheel_t is None or len(run.wheel_t) < 3:
        return {'available': False, 'reason': 'no wheel speeds recorded (scvt/state or '
                'joint_states)'}
    try:
        from scvt_core.diffdrive import DiffDriveBaseline  # noqa: PLC0415
    except Exception as exc:  # noqa: BLE001
        return {'available': False, 'reason': f'scvt_core.diffdrive unavailable ({exc})'}
    t = np.asarray(run.wheel_t, float)
    wl, wr = np.asarray(run.wheel_left, float), np.asarray(run.wheel_right, float)
    ok = np.isfinite(t) & np.isfinite(wl) & np.isfinite(wr)
    t, wl, wr = t[ok], wl[ok], wr[ok]
    order = np.argsort(t, kind='stable')
    t, wl, wr = t[order], wl[order], wr[order]
    keep = np.ones(t.size, bool)
    keep[1:] = np.diff(t) > 0
    t, wl, wr = t[keep], wl[keep], wr[keep]
    wl, wr = _smooth(t, wl, smoothing), _smooth(t, wr, smoothing)
    out = {'available': True, 'gear_ratio': gear_ratio, 'smoothing': smoothing,
           'model': "paper's load model: load torque + rotor inertia"}
    try:
        res = DiffDriveBaseline(params, gear_ratio=gear_ratio,
                                vehicle_inertia=False).simulate(t, wl, wr)
        out.update(energy=float(res.energy),
                   peak_current=float(np.max(np.abs(np.asarray(res.peak_current, float)))),
                   saturated=int(getattr(res, 'saturated', 0)), samples=int(t.size))
        res2 = DiffDriveBaseline(params, gear_ratio=gear_ratio,
                                 vehicle_inertia=True).simulate(t, wl, wr)
        out['energy_with_body_inertia'] = float(res2.energy)
    except Exception as exc:  # noqa: BLE001
        return {'available': False, 'reason': f'baseline failed: {type(exc).__name__}: {exc}'}
    return out


def build_account(run: RunData, params, max_gap: float = 0.05,
                  startup_window: float = 1.0, baseline: bool = True) -> dict:
    t = np.asarray(run.motor_t, float)
    e = np.asarray(run.voltage, float)
    i = np.asarray(run.current, float)
    total = energy_mod.integrate_energy(t, e, i, max_gap=max_gap)
    keep = clean_samples(t, e, i)
    tc, ec, ic, wc = t[keep], e[keep], i[keep], np.asarray(run.motor_speed, float)[keep]
    bounds = segment_boundaries(run.mission_t, run.mission_index, run.mission_type,
                                run.mission_label)
    segs = _segments(tc, bounds)
    power = energy_mod.absolute_power(ec, ic)
    seg_rows = []
    for s in segs:
        sl = slice(s.first, s.last + 1)
        r = energy_mod.integrate_energy(tc[sl], ec[sl], ic[sl], max_gap=max_gap)
        cur = np.abs(ic[s.first:max(s.last, s.first + 1)])
        seg_rows.append({
            'index': s.index, 'type': s.name, 'label': s.label,
            't_start': s.t_start, 't_end': s.t_end, 'duration': r.duration,
            'energy': r.energy, 'average_power': r.average_power if r.duration > 0 else 0.0,
            'peak_current': float(cur.max()) if cur.size else float('nan'),
            'samples': s.last - s.first + 1, 'gaps': len(r.gaps),
        })
    # motion start: the first segment of the mission that is not idle, else t[0]
    motion = [b for b in bounds if b[2] != 0]
    t_start = motion[0][0] if motion else (float(tc[0]) if tc.size else 0.0)
    ends = [b[0] for b in bounds if b[2] in (6, 7)]
    t_end = ends[0] if ends else (float(tc[-1]) if tc.size else 0.0)
    win = (tc >= t_start) & (tc <= t_start + startup_window)
    mission_win = (tc >= t_start) & (tc <= t_end)
    after = mission_win & (tc > t_start + startup_window)
    distance, dsource = _distance(run, params)
    acc = {
        'energy': total.energy,
        'rule': total.rule,
        'max_gap': max_gap,
        'duration': total.duration,
        'samples': total.samples,
        'gaps': [list(g) for g in total.gaps],
        'gap_time': total.gap_time,
        'non_finite': total.non_finite,
        'non_monotonic': total.non_monotonic,
        'average_power': total.average_power if total.duration > 0 else float('nan'),
        'peak_current': float(np.max(np.abs(ic))) if ic.size else float('nan'),
        'startup_current': float(np.max(np.abs(ic[win]))) if np.any(win) else float('nan'),
        'startup_window': startup_window,
        'mission_start': t_start,
        'mission_end': t_end,
        'mission_energy': float(sum(r['energy'] for r in seg_rows
                                    if r['index'] >= 0 and r['type'] not in ('done', 'aborted'))),
        'motor_speed_rpm': _interp_band(wc[mission_win] * RPM) if np.any(mission_win) else None,
        'motor_speed_rpm_after_startup': (_interp_band(wc[after] * RPM)
                                          if np.any(after) else None),
        'peak_power': float(power.max()) if power.size else float('nan'),
        'distance': distance,
        'distance_source': dsource,
        'energy_per_metre': (total.energy / distance if distance and distance > 0
                             and math.isfinite(distance) else float('nan')),
        'sampling': _sampling(t),
        'segments': seg_rows,
        'segments_energy_sum': float(sum(r['energy'] for r in seg_rows)),
        'mission_name': run.mission_name,
        'wheel_source': run.wheel_source,
        'paper_table3': dict(PAPER_TABLE3),
        'notes': list(run.notes),
    }
    if not bounds:
        acc['notes'].append('no mission/state recorded: one segment only')
    if baseline:
        acc['baseline'] = baseline_energy(run, params)
    else:
        acc['baseline'] = {'available': False, 'reason': 'disabled'}
    b = acc['baseline']
    # NaN when the baseline did no work (the robot never moved): no ratio to give
    acc['ratio_to_baseline'] = (total.energy / b['energy']
                                if b.get('available') and b['energy'] > 0 else float('nan'))
    acc['paper_ratio'] = PAPER_TABLE3['mosts_simulation'] / PAPER_TABLE3['diffdrive_simulation']
    return acc
