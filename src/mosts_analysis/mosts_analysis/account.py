"""
The energy account of one recorded MOSTS run (paper §5.3, Table 3), from decoded arrays.

Pure Python (numpy), no rclpy. E = ∫|e_a i_a| dt over the samples' own header stamps
with :func:`scvt_core.energy.integrate_energy` (trapezoid, gaps not bridged).

- One row per mission (:mod:`.missions`): the window from the goal's acceptance to the
  mission's end, its raw energy, the energy counted back to the starting motor speed,
  the energy terms (:mod:`.terms`), the start-up current, the motor-speed band, the
  distance, J/m, and the differential-drive baseline (scvt_core.diffdrive) on the
  recorded wheel speeds of the same window, beside the paper's Table 3. The idle
  stretches before, between and after the missions are reported apart. A bag without
  mission/state is one row over the whole bag, with a note.
- The whole bag: its energy, and per mission segment (segments cut at the stamps where
  ``mission/state`` changes segment); the segments and the missions' windows with the
  idle stretches each partition the intervals of the bag, so each sums to the total.
"""
from __future__ import annotations

import math

import numpy as np
from scvt_core import energy as energy_mod
from scvt_core import vehicle as vehicle_mod

from . import terms as terms_mod
from .missions import mission_windows, MissionWindow, segment_boundaries, SEGMENT_NAMES
from .run import RunData

__all__ = ['PAPER_TABLE3', 'clean_samples', 'build_account', 'baseline_energy',
           'NO_MISSION_NOTE']

# Kim, Park & Park (IJRR 2002) Table 3 [J]
PAPER_TABLE3 = {
    'mosts_simulation': 727.86,
    'mosts_experiment': 1294.92,
    'diffdrive_simulation': 1389.61,
}
NO_MISSION_NOTE = ('no mission/state in the bag: the whole bag is accounted as one '
                   'mission (idle before and after included)')

RPM = 60.0 / (2.0 * math.pi)


def clean_samples(t, e, i):
    """
    Return the samples integrate_energy keeps (finite, strictly increasing stamps).

    They are returned as an index array, so windows and segments are cut on exactly the data the
    total is computed on.
    """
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


def _segments(t, bounds):
    """
    Return the segments over the cleaned stamps ``t``.

    Segment k owns the intervals that start in [t_change_k, t_change_k+1) -- samples [first,
    last] with last = first sample of the next segment -- so the segments partition the
    intervals of the run.
    """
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
        segs.append((idx, name, label, ts, te, a, max(a, b)))
    return segs


def _band(x):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    return {'min': float(x.min()), 'max': float(x.max()),
            'p01': float(np.percentile(x, 1)), 'p99': float(np.percentile(x, 99))}


def _distance(run: RunData, params, ta=-math.inf, tb=math.inf):
    if run.odom_t is not None and run.odom_x is not None and len(run.odom_x) > 1:
        t, x, y = terms_mod.sorted_finite(run.odom_t, run.odom_x, run.odom_y)
        sl = terms_mod.sample_range(t, ta, tb) if math.isfinite(ta) else slice(0, t.size)
        x, y = x[sl], y[sl]
        if x.size > 1:
            return float(np.sum(np.hypot(np.diff(x), np.diff(y)))), 'odom'
    if run.wheel_t is not None and len(run.wheel_t) > 1:
        v, _w = vehicle_mod.wheel_speeds_to_twist(np.asarray(run.wheel_left, float),
                                                  np.asarray(run.wheel_right, float),
                                                  params.vehicle)
        t, av = terms_mod.sorted_finite(run.wheel_t, np.abs(v))
        sl = terms_mod.sample_range(t, ta, tb) if math.isfinite(ta) else slice(0, t.size)
        t, av = t[sl], av[sl]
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


def baseline_energy(run: RunData, params, ta=-math.inf, tb=math.inf,
                    gear_ratio: float = 6.0, smoothing: float = 0.02):
    """
    Differential-drive energy on the recorded wheel trajectory of [ta, tb].

    The model differentiates the wheel speeds (computed torque), so the recorded speeds
    are first smoothed by a ``smoothing``-second moving average (sensor noise and
    quantization would otherwise turn into huge accelerations). Headline: the paper's
    own load model (constant load torque + rotor inertia, as mosts_sim.batch reports
    it); also with the 50 kg body's inertia at the wheels.
    """
    if run.wheel_t is None or len(run.wheel_t) < 3:
        return {'available': False, 'reason': 'no wheel speeds recorded (scvt/state or '
                'joint_states)'}
    from scvt_core.diffdrive import DiffDriveBaseline  # noqa: PLC0415
    t, wl, wr = terms_mod.sorted_finite(run.wheel_t, run.wheel_left, run.wheel_right)
    sl = terms_mod.sample_range(t, ta, tb) if math.isfinite(ta) else slice(0, t.size)
    t, wl, wr = t[sl], wl[sl], wr[sl]
    if t.size < 3:
        return {'available': False, 'reason': 'fewer than 3 wheel-speed samples in the '
                'window'}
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
    except (ValueError, FloatingPointError) as exc:
        return {'available': False, 'reason': f'baseline failed: {exc}'}
    return out


def _sum_baselines(rows):
    bs = [r['baseline'] for r in rows]
    if not bs or not all(b.get('available') for b in bs):
        why = [b.get('reason', '') for b in bs if not b.get('available')]
        return {'available': False, 'reason': why[0] if why else 'no mission'}
    out = dict(bs[0])
    for k in ('energy', 'energy_with_body_inertia', 'saturated', 'samples'):
        out[k] = sum(b[k] for b in bs)
    out['peak_current'] = max(b['peak_current'] for b in bs)
    return out


def _ratio(e, base):
    # NaN when the baseline did no work (the robot never moved): no ratio to give
    return e / base['energy'] if base.get('available') and base['energy'] > 0 else float('nan')


def _stretch(tc, ec, ic, ta, tb, max_gap):
    if tb <= ta or tc.size < 2:
        return {'t_start': ta, 't_end': max(ta, tb), 'energy': 0.0}
    r = terms_mod.window_energy(tc, ec, ic, ta, tb, max_gap)
    return {'t_start': ta, 't_end': tb, 'energy': r.energy}


def _mission_row(run, params, w: MissionWindow, cleaned, max_gap, startup_window,
                 baseline, idle_before, idle_after):
    tc, ec, ic, wc = cleaned
    ta, tb = w.t_start, w.t_end
    r = terms_mod.window_energy(tc, ec, ic, ta, tb, max_gap)
    sl = terms_mod.sample_range(tc, ta, tb)
    ts, iw, ww = tc[sl], ic[sl], wc[sl]
    start = ts <= ta + startup_window
    after = ts > ta + startup_window
    account = terms_mod.energy_terms(run, params, tc, ec, ic, wc, ta, tb, max_gap)
    distance, dsource = _distance(run, params, ta, tb)
    row = {
        'number': w.number, 'name': w.name, 'end': w.end, 'end_label': w.end_label,
        't_start': ta, 't_end': tb, 'duration': tb - ta, 'covered': r.duration,
        'energy': r.energy, 'samples': r.samples, 'gaps': len(r.gaps),
        'energy_at_start_speed': account['energy_at_start_speed'],
        'flywheel': account['flywheel'], 'terms': account['terms'],
        'left_for_losses': account['left_for_losses'],
        'residual': account['residual'], 'estimates': account['estimates'],
        'load_source': account['load_source'], 'wheel_rotation': account['wheel_rotation'],
        'average_power': r.average_power if r.duration > 0 else float('nan'),
        'peak_current': float(np.max(np.abs(iw))) if iw.size else float('nan'),
        'startup_current': float(np.max(np.abs(iw[start]))) if np.any(start) else float('nan'),
        'motor_speed_rpm': _band(ww * RPM),
        'motor_speed_rpm_after_startup': _band(ww[after] * RPM) if np.any(after) else None,
        'distance': distance, 'distance_source': dsource,
        'energy_per_metre': (r.energy / distance if distance > 0 and math.isfinite(distance)
                             else float('nan')),
        'idle_before': idle_before, 'idle_after': idle_after,
        'notes': list(w.notes) + account['notes'],
    }
    row['baseline'] = (baseline_energy(run, params, ta, tb) if baseline else
                       {'available': False, 'reason': 'disabled'})
    row['ratio_to_baseline'] = _ratio(r.energy, row['baseline'])
    return row


def build_account(run: RunData, params, max_gap: float = 0.05,
                  startup_window: float = 1.0, baseline: bool = True) -> dict:
    t = np.asarray(run.motor_t, float)
    e = np.asarray(run.voltage, float)
    i = np.asarray(run.current, float)
    total = energy_mod.integrate_energy(t, e, i, max_gap=max_gap)
    keep = clean_samples(t, e, i)
    tc, ec, ic, wc = t[keep], e[keep], i[keep], np.asarray(run.motor_speed, float)[keep]
    cleaned = (tc, ec, ic, wc)
    t_first = float(tc[0]) if tc.size else 0.0
    t_last = float(tc[-1]) if tc.size else 0.0
    notes = list(run.notes)
    windows = mission_windows(run.mission_t, run.mission_index, run.mission_type,
                              run.mission_names, run.mission_label, run.mission_elapsed,
                              t_data_end=t_last)
    whole_bag = not windows
    if whole_bag:
        windows = [MissionWindow(0, run.mission_name, t_first, t_last, 'whole bag')]
        notes.append(NO_MISSION_NOTE if run.mission_t is None else
                     'mission/state holds no mission (idle only): the whole bag is '
                     'accounted as one mission')
    edges = [t_first] + [x for w in windows for x in (w.t_start, w.t_end)] + [t_last]
    idle = [_stretch(tc, ec, ic, edges[2 * k], edges[2 * k + 1], max_gap)
            for k in range(len(windows) + 1)]
    if whole_bag:
        idle = [_stretch(tc, ec, ic, t_first, t_first, max_gap),
                _stretch(tc, ec, ic, t_last, t_last, max_gap)]
    rows = [_mission_row(run, params, w, cleaned, max_gap, startup_window, baseline,
                         idle[k], idle[k + 1]) for k, w in enumerate(windows)]
    for row in rows:
        row['whole_bag'] = whole_bag
    bounds = segment_boundaries(run.mission_t, run.mission_index, run.mission_type,
                                run.mission_label, run.mission_names)
    seg_rows = []
    for idx, name, label, ts, te, a, b in _segments(tc, bounds):
        sl = slice(a, b + 1)
        r = energy_mod.integrate_energy(tc[sl], ec[sl], ic[sl], max_gap=max_gap)
        cur = np.abs(ic[a:max(b, a + 1)])
        mission = next((w.number for w in windows
                        if not whole_bag and w.t_start <= ts < w.t_end), None)
        seg_rows.append({
            'index': idx, 'type': name, 'label': label, 'mission': mission,
            't_start': ts, 't_end': te, 'duration': r.duration,
            'energy': r.energy, 'average_power': r.average_power if r.duration > 0 else 0.0,
            'peak_current': float(cur.max()) if cur.size else float('nan'),
            'samples': b - a + 1, 'gaps': len(r.gaps)})
    power = energy_mod.absolute_power(ec, ic)
    distance, dsource = _distance(run, params)
    first = rows[0]
    mission_energy = float(sum(r['energy'] for r in rows))
    acc = {
        'energy': total.energy, 'rule': total.rule, 'max_gap': max_gap,
        'duration': total.duration, 'samples': total.samples,
        'gaps': [list(g) for g in total.gaps], 'gap_time': total.gap_time,
        'non_finite': total.non_finite, 'non_monotonic': total.non_monotonic,
        'average_power': total.average_power if total.duration > 0 else float('nan'),
        'peak_current': float(np.max(np.abs(ic))) if ic.size else float('nan'),
        'peak_power': float(power.max()) if power.size else float('nan'),
        'startup_window': startup_window,
        'missions': rows, 'whole_bag': whole_bag,
        'mission_energy': mission_energy,
        'mission_energy_at_start_speed': float(sum(r['energy_at_start_speed'] for r in rows)),
        'idle': {'before': idle[0]['energy'], 'after': idle[-1]['energy'],
                 'between': float(sum(s['energy'] for s in idle[1:-1])),
                 'total': float(sum(s['energy'] for s in idle))},
        # the first mission's figures, under the names of a one-mission account
        'mission_start': first['t_start'], 'mission_end': first['t_end'],
        'startup_current': first['startup_current'],
        'motor_speed_rpm': first['motor_speed_rpm'],
        'motor_speed_rpm_after_startup': first['motor_speed_rpm_after_startup'],
        'distance': distance, 'distance_source': dsource,
        'energy_per_metre': (total.energy / distance if distance > 0
                             and math.isfinite(distance) else float('nan')),
        'sampling': _sampling(t),
        'segments': seg_rows,
        'segments_energy_sum': float(sum(r['energy'] for r in seg_rows)),
        'mission_name': run.mission_name,
        'wheel_source': run.wheel_source,
        'paper_table3': dict(PAPER_TABLE3),
        'notes': notes,
    }
    acc['baseline'] = (_sum_baselines(rows) if baseline else
                       {'available': False, 'reason': 'disabled'})
    acc['ratio_to_baseline'] = _ratio(mission_energy, acc['baseline'])
    acc['paper_ratio'] = PAPER_TABLE3['mosts_simulation'] / PAPER_TABLE3['diffdrive_simulation']
    return acc
