"""energy_report: the energy account of a recorded run, offline, from the bag alone.

    energy_report BAG [--json [FILE]] [--plots DIR] [--max-gap S] [--params FILE]

Reads bags written by the MOSTS recorder and by ``ros2 bag record`` (MCAP or sqlite3;
a directory or one storage file; also a recording that was never closed). Prints the
account (whole run and per mission segment, the differential-drive baseline on the same
wheel trajectory and the paper's Table 3 beside them). Exit codes: 0 ok, 2 bad input
(not a bag, empty, needed topic missing), 3 internal error. Never a traceback.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

__all__ = ['main', 'report', 'format_table']


class Progress:
    """A progress bar on stderr, only when stderr is a terminal."""

    def __init__(self, total: int, enabled: bool | None = None):
        self.total = max(int(total), 1)
        self.done = 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._last = 0.0

    def __call__(self, n: int):
        self.done += n
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and self.done < self.total:
            return
        self._last = now
        frac = min(1.0, self.done / self.total)
        bar = '#' * int(30 * frac)
        sys.stderr.write(f'\r[{bar:<30}] {100 * frac:5.1f}% {self.done}/{self.total} msgs')
        sys.stderr.flush()

    def close(self):
        if self.enabled:
            sys.stderr.write('\n')
            sys.stderr.flush()


def _fmt(x, spec='.2f', unit=''):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return 'n/a'
    return f'{x:{spec}}{unit}'


def report(bag_path, params=None, max_gap=0.05, startup_window=1.0, baseline=True,
           generic=False, progress=None, plots_dir=None):
    """Open, decode and account one bag. Returns (account dict, run, bag)."""
    from scvt_core import params as params_mod  # noqa: PLC0415
    from .account import build_account  # noqa: PLC0415
    from .decode import BagDecoder  # noqa: PLC0415
    from .run import load_run  # noqa: PLC0415
    from .storage import open_bag  # noqa: PLC0415

    t_start = time.perf_counter()
    params = params or params_mod.load_parameters()
    bag = open_bag(bag_path)
    if bag.message_count == 0:
        from .storage import BagError  # noqa: PLC0415
        raise BagError(f'{bag_path}: the bag holds no messages'
                       + (' (' + '; '.join(bag.issues) + ')' if bag.issues else ''))
    decoder = BagDecoder(bag)
    if progress is not None and hasattr(progress, 'total'):
        progress.total = max(bag.message_count, 1)
    run, info = load_run(bag, params, decoder, progress=progress, generic=generic)
    acc = build_account(run, params, max_gap=max_gap, startup_window=startup_window,
                        baseline=baseline)
    acc['bag'] = {
        'path': str(bag_path), 'storage': bag.storage, 'files': bag.files,
        'messages': bag.message_count, 'truncated': bag.truncated,
        'valid_bytes': bag.valid_bytes, 'total_bytes': bag.total_bytes,
        'issues': list(bag.issues),
        'topics': {n: {'type': t.msgtype, 'count': t.count} for n, t in bag.topics.items()},
        'skipped': info['skipped'],
        'used': {role: {'topic': v[0], 'decode': v[1], 'count': v[2], 'failed': v[3],
                        'note': v[4]} for role, v in info['topics'].items()},
    }
    acc['elapsed_s'] = time.perf_counter() - t_start
    if plots_dir:
        from .figures import write_figures  # noqa: PLC0415
        acc['figures'] = write_figures(run, acc, params, plots_dir)
    return acc, run, bag


def format_table(acc) -> str:
    L = []
    b = acc['bag']
    L.append(f"Energy account of {b['path']} ({b['storage']}, {b['messages']} messages"
             f"{', TRUNCATED' if b['truncated'] else ''})")
    if acc.get('mission_name'):
        L.append(f"mission: {acc['mission_name']}")
    L.append(f"rule: E = ∫|e_a i_a| dt, {acc['rule']} (max_gap {acc['max_gap']} s)")
    L.append('')
    L.append(f"{'segment':<4} {'type':<16} {'label':<18} {'t0 [s]':>8} {'t1 [s]':>8} "
             f"{'E [J]':>10} {'P avg [W]':>10} {'i pk [A]':>9}")
    for s in acc['segments']:
        idx = '-' if s['index'] < 0 else str(s['index'])
        L.append(f"{idx:<4} {s['type']:<16} {s['label'][:18]:<18} {s['t_start']:8.3f} "
                 f"{s['t_end']:8.3f} {s['energy']:10.2f} {_fmt(s['average_power'], '10.2f')} "
                 f"{_fmt(s['peak_current'], '9.2f')}")
    L.append(f"{'':<4} {'total':<16} {'':<18} {'':>8} {'':>8} {acc['energy']:10.2f} "
             f"{_fmt(acc['average_power'], '10.2f')} {_fmt(acc['peak_current'], '9.2f')}")
    L.append('')
    band = acc.get('motor_speed_rpm_after_startup') or acc.get('motor_speed_rpm')
    L.append(f"start-up current (first {acc['startup_window']} s): "
             f"{_fmt(acc['startup_current'], '.2f', ' A')}; peak current "
             f"{_fmt(acc['peak_current'], '.2f', ' A')}; peak power "
             f"{_fmt(acc['peak_power'], '.1f', ' W')}")
    if band:
        L.append(f"motor speed band (mission, after start-up): {band['min']:.0f}..{band['max']:.0f}"
                 f" rpm (1..99 %: {band['p01']:.0f}..{band['p99']:.0f}); paper: 6500..7000 rpm")
    L.append(f"distance: {_fmt(acc['distance'], '.3f', ' m')} ({acc['distance_source']}); "
             f"{_fmt(acc['energy_per_metre'], '.2f', ' J/m')}")
    s = acc['sampling']
    L.append(f"sampling: {s.get('samples')} samples, median dt "
             f"{_fmt(s.get('dt_median', float('nan')) * 1e3, '.3f', ' ms')}, max dt "
             f"{_fmt(s.get('dt_max', float('nan')) * 1e3, '.1f', ' ms')}, "
             f"{s.get('irregular_intervals', 0)} irregular intervals; {len(acc['gaps'])} gaps "
             f"not bridged ({acc['gap_time']:.3f} s); {acc['non_finite']} non-finite and "
             f"{acc['non_monotonic']} out-of-order samples dropped")
    L.append('')
    base = acc['baseline']
    p = acc['paper_table3']
    L.append(f"{'':<34} {'this run [J]':>14} {'paper Table 3 [J]':>18}")
    L.append(f"{'MOSTS (recorded run)':<34} {acc['energy']:14.2f} "
             f"{p['mosts_simulation']:>10.2f} sim / {p['mosts_experiment']:.2f} exp")
    if base.get('available'):
        L.append(f"{'differential drive, same wheels':<34} {base['energy']:14.2f} "
                 f"{p['diffdrive_simulation']:18.2f}")
        if 'energy_with_body_inertia' in base:
            L.append(f"{'  (with the body inertia at wheels)':<34} "
                     f"{base['energy_with_body_inertia']:14.2f}")
        L.append(f"{'MOSTS / differential drive':<34} {acc['ratio_to_baseline']:14.3f} "
                 f"{acc['paper_ratio']:18.3f}")
        if base.get('saturated'):
            L.append(f"  note: the baseline needs more than its supply voltage on "
                     f"{base['saturated']} of {base['samples']} samples (trajectory not "
                     f"followable by the differential drive)")
        L.append(f"  baseline on the recorded wheel speeds, {base['smoothing'] * 1e3:.0f} ms "
                 f"moving average, gear {base['gear_ratio']:g}:1")
    else:
        L.append(f"{'differential drive, same wheels':<34} {'n/a':>14} "
                 f"{p['diffdrive_simulation']:18.2f}   ({base.get('reason')})")
    if b['skipped']:
        L.append('')
        L.append('skipped topics (definition cannot be parsed):')
        for n, r in sorted(b['skipped'].items()):
            L.append(f'  {n}: {r}')
    notes = list(b['issues']) + list(acc['notes'])
    for role, u in b['used'].items():
        if u['note']:
            notes.append(f"{u['topic']}: {u['note']}")
        if u['failed']:
            notes.append(f"{u['topic']}: {u['failed']} messages could not be decoded")
    if notes:
        L.append('')
        L.append('notes:')
        L.extend(f'  {n}' for n in notes)
    return '\n'.join(L)


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _clean_json(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {str(k): _clean_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean_json(v) for v in o]
    return o


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='energy_report', description=__doc__.split('\n\n')[0])
    ap.add_argument('bag', help='bag directory, or one .mcap / .db3 file')
    ap.add_argument('--json', nargs='?', const='-', default=None, metavar='FILE',
                    help="write the account as JSON to FILE ('-' or no FILE: stdout)")
    ap.add_argument('--plots', metavar='DIR', help='write PNG figures to DIR')
    ap.add_argument('--max-gap', type=float, default=0.05,
                    help='longest sample interval bridged by the trapezoid [s]')
    ap.add_argument('--startup-window', type=float, default=1.0,
                    help='window after motion start for the start-up current [s]')
    ap.add_argument('--params', help='physical parameter file (default config/mosts.yaml)')
    ap.add_argument('--no-baseline', action='store_true',
                    help='skip the differential-drive baseline')
    ap.add_argument('--generic', action='store_true',
                    help='decode every message with the library deserializer (reference)')
    args = ap.parse_args(argv)
    from .storage import BagError  # noqa: PLC0415
    from .run import MissingTopicError  # noqa: PLC0415
    try:
        if not (math.isfinite(args.max_gap) and args.max_gap > 0):
            raise ValueError('--max-gap must be a finite number > 0')
        if not (math.isfinite(args.startup_window) and args.startup_window > 0):
            raise ValueError('--startup-window must be a finite number > 0')
        from scvt_core import params as params_mod  # noqa: PLC0415
        params = params_mod.load_parameters(args.params)
        prog = Progress(1)
        try:
            acc, _run, _bag = report(args.bag, params, args.max_gap, args.startup_window,
                                     not args.no_baseline, args.generic, prog, args.plots)
        finally:
            prog.close()
    except (BagError, MissingTopicError, ValueError, OSError) as exc:
        print(f'energy_report: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - never a traceback for the user
        print(f'energy_report: internal error: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 3
    try:
        if args.json is not None:
            text = json.dumps(_clean_json(acc), indent=2, default=_json_default)
            if args.json == '-':
                print(text)
            else:
                with open(args.json, 'w') as fh:
                    fh.write(text + '\n')
                print(format_table(acc))
        else:
            print(format_table(acc))
        sys.stdout.flush()
    except BrokenPipeError:            # e.g. `energy_report BAG | head`
        import os  # noqa: PLC0415
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except OSError as exc:
        print(f'energy_report: cannot write output: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
