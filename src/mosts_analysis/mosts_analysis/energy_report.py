"""
energy_report: the energy account of a recorded MOSTS run, offline, from the bag alone.

    energy_report BAG [--json [FILE]] [--figures DIR] [--max-gap S] [--params FILE]
    energy_report --fit BAG [--out FILE] [--fit-load] ...   the loss fit (fit_losses)
    energy_report fleet DIR... [--out PREFIX] [--jobs N] [--scheduler tcp://...]
                                                             many bags (energy_fleet)

Reads bags written by the MOSTS recorder and by ``ros2 bag record`` (MCAP or sqlite3;
a directory or one storage file; also a recording that was never closed). Prints one
row per mission (the window from the goal's acceptance to its end: raw energy, the
energy counted back to the starting motor speed, the differential-drive baseline on the
same window), the idle energy before, between and after the missions, each mission's
energy terms, the whole bag per mission segment, and the paper's Table 3 beside them.
``--figures`` (also ``--plots``) writes the figures of the run. Exit codes: 0 ok, 2 bad
input (not a bag, empty, needed topic missing), 3 internal error. Never a traceback.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from . import cli

__all__ = ['main', 'report', 'format_table', 'Progress']

TERMS = ('load', 'copper', 'spin', 'friction', 'flywheel')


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
           generic=False, progress=None, figures_dir=None):
    """Open, decode and account one bag. Returns (account dict, run, bag)."""
    from scvt_core import params as params_mod  # noqa: PLC0415
    from .account import build_account  # noqa: PLC0415
    from .bag.decode import BagDecoder  # noqa: PLC0415
    from .bag.storage import BagError, open_bag  # noqa: PLC0415
    from .run import load_run  # noqa: PLC0415

    t_start = time.perf_counter()
    params = params or params_mod.load_parameters()
    bag = open_bag(bag_path)
    if bag.message_count == 0:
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
    if figures_dir:
        from .figures import write_figures  # noqa: PLC0415
        acc['figures'] = write_figures(run, acc, params, figures_dir)
    return acc, run, bag


def _mission_table(acc, L):
    L.append(f"{'#':<3} {'mission':<14} {'end':<9} {'t0 [s]':>8} {'t1 [s]':>8} "
             f"{'E raw [J]':>10} {'recharge':>9} {'E at w0 [J]':>11} {'diff [J]':>9} "
             f"{'ratio':>6} {'d [m]':>7} {'J/m':>7}")
    for m in acc['missions']:
        b = m['baseline']
        L.append(f"{m['number']:<3} {(m['name'] or '-')[:14]:<14} {m['end'][:9]:<9} "
                 f"{m['t_start']:8.3f} {m['t_end']:8.3f} {m['energy']:10.2f} "
                 f"{_fmt(m['flywheel']['recharge'], '+9.2f')} "
                 f"{_fmt(m['energy_at_start_speed'], '11.2f')} "
                 f"{_fmt(b.get('energy') if b.get('available') else None, '9.2f')} "
                 f"{_fmt(m['ratio_to_baseline'], '6.3f')} {_fmt(m['distance'], '7.2f')} "
                 f"{_fmt(m['energy_per_metre'], '7.2f')}")
    L.append('  recharge: (V/K_t) J_eq (w_start - w_end), the energy to bring the motor back '
             'to its starting speed; E at w0 = raw + recharge; diff: the differential drive '
             "on the same window's wheel speeds; ratio = raw / diff")
    idle = acc['idle']
    if not acc['whole_bag']:
        L.append(f"idle (not in any mission): before {idle['before']:.2f} J, between "
                 f"{idle['between']:.2f} J, after {idle['after']:.2f} J; whole bag "
                 f"{acc['energy']:.2f} J = missions {acc['mission_energy']:.2f} J + idle "
                 f"{idle['total']:.2f} J")


def _terms_table(acc, L):
    L.append(f"{'#':<3} {'load':>9} {'copper':>9} {'flywheel':>9} {'left':>9} | {'spin*':>9} "
             f"{'friction*':>9} | {'= raw':>9}   [J]")
    for m in acc['missions']:
        t = m['terms']
        L.append(f"{m['number']:<3} {_fmt(t['load'], '9.2f')} {_fmt(t['copper'], '9.2f')} "
                 f"{_fmt(t['flywheel'], '9.2f')} {_fmt(m['left_for_losses'], '9.2f')} | "
                 f"{_fmt(t['spin'], '9.2f')} {_fmt(t['friction'], '9.2f')} | "
                 f"{m['energy']:9.2f}")
    m = acc['missions'][0]
    fw = m['flywheel']
    L.append(f"  load: vehicle.load_torque x wheel rotation ({m['load_source']}); copper: "
             'R_a i^2; flywheel: 1/2 J_eq (w_end^2 - w_start^2); left = raw - load - copper '
             '- flywheel: what the run dissipated otherwise (spin, friction, slip)')
    L.append("  * the model's estimates: scvt_core.spin_loss on the recorded variator angle "
             'and input speed, motor.friction_torque; the run dissipated them only if it had '
             'those losses on (compare with left)')
    L.append(f"  flywheel of mission {m['number']}: motor {_fmt(fw['omega_start'], '.1f')} -> "
             f"{_fmt(fw['omega_end'], '.1f')} rad/s; {fw['joule_per_rad_s']:.2f} J per rad/s "
             f'below the starting speed to recharge')


def _segment_table(acc, L):
    L.append(f"{'seg':<4} {'type':<16} {'label':<18} {'mis':>3} {'t0 [s]':>8} {'t1 [s]':>8} "
             f"{'E [J]':>10} {'P avg [W]':>10} {'i pk [A]':>9}")
    for s in acc['segments']:
        idx = '-' if s['index'] < 0 else str(s['index'])
        mis = '-' if s['mission'] is None else str(s['mission'])
        L.append(f"{idx:<4} {s['type']:<16} {s['label'][:18]:<18} {mis:>3} "
                 f"{s['t_start']:8.3f} {s['t_end']:8.3f} {s['energy']:10.2f} "
                 f"{_fmt(s['average_power'], '10.2f')} {_fmt(s['peak_current'], '9.2f')}")
    L.append(f"{'':<4} {'whole bag':<16} {'':<18} {'':>3} {'':>8} {'':>8} "
             f"{acc['energy']:10.2f} {_fmt(acc['average_power'], '10.2f')} "
             f"{_fmt(acc['peak_current'], '9.2f')}")


def _table3(acc, L):
    p = acc['paper_table3']
    base = acc['baseline']
    L.append(f"{'Table 3':<40} {'this run [J]':>14} {'paper [J]':>18}")
    L.append(f"{'MOSTS, raw (missions)':<40} {acc['mission_energy']:14.2f} "
             f"{p['mosts_simulation']:>10.2f} sim / {p['mosts_experiment']:.2f} exp")
    L.append(f"{'MOSTS, counted back to the start speed':<40} "
             f"{_fmt(acc['mission_energy_at_start_speed'], '14.2f')}")
    if base.get('available'):
        L.append(f"{'differential drive, same wheels':<40} {base['energy']:14.2f} "
                 f"{p['diffdrive_simulation']:18.2f}")
        L.append(f"{'  (with the body inertia at the wheels)':<40} "
                 f"{base['energy_with_body_inertia']:14.2f}")
        L.append(f"{'MOSTS / differential drive':<40} {_fmt(acc['ratio_to_baseline'], '14.3f')} "
                 f"{acc['paper_ratio']:18.3f}")
        if base.get('saturated'):
            L.append(f'  note: the baseline needs more than its supply voltage on '
                     f"{base['saturated']} of {base['samples']} samples (trajectory not "
                     f'followable by the differential drive)')
        L.append(f"  baseline on the recorded wheel speeds of the missions' windows, "
                 f"{base['smoothing'] * 1e3:.0f} ms moving average, gear {base['gear_ratio']:g}:1")
    else:
        L.append(f"{'differential drive, same wheels':<40} {'n/a':>14} "
                 f"{p['diffdrive_simulation']:18.2f}   ({base.get('reason')})")


def format_table(acc) -> str:
    L = []
    b = acc['bag']
    L.append(f"Energy account of {b['path']} ({b['storage']}, {b['messages']} messages"
             f"{', TRUNCATED' if b['truncated'] else ''})")
    L.append(f"rule: E = ∫|e_a i_a| dt, {acc['rule']} (max_gap {acc['max_gap']} s)")
    L.append('')
    L.append("missions (window: from the goal's acceptance to the mission's end)")
    _mission_table(acc, L)
    L.append('')
    L.append('energy terms per mission')
    _terms_table(acc, L)
    L.append('')
    m = acc['missions'][0]
    band = m['motor_speed_rpm_after_startup'] or m['motor_speed_rpm']
    L.append(f"mission {m['number']}: start-up current (first {acc['startup_window']} s): "
             f"{_fmt(m['startup_current'], '.2f', ' A')}; peak current "
             f"{_fmt(m['peak_current'], '.2f', ' A')}")
    if band:
        L.append(f"mission {m['number']}: motor speed band after start-up: "
                 f"{band['min']:.0f}..{band['max']:.0f} rpm (1..99 %: {band['p01']:.0f}.."
                 f"{band['p99']:.0f}); paper: 6500..7000 rpm")
    L.append('')
    L.append('whole bag per mission segment')
    _segment_table(acc, L)
    s = acc['sampling']
    L.append(f"peak power {_fmt(acc['peak_power'], '.1f', ' W')}; distance "
             f"{_fmt(acc['distance'], '.3f', ' m')} ({acc['distance_source']})")
    L.append(f"sampling: {s.get('samples')} samples, median dt "
             f"{_fmt(s.get('dt_median', float('nan')) * 1e3, '.3f', ' ms')}, max dt "
             f"{_fmt(s.get('dt_max', float('nan')) * 1e3, '.1f', ' ms')}, "
             f"{s.get('irregular_intervals', 0)} irregular intervals; {len(acc['gaps'])} gaps "
             f"not bridged ({acc['gap_time']:.3f} s); {acc['non_finite']} non-finite and "
             f"{acc['non_monotonic']} out-of-order samples dropped")
    L.append('')
    _table3(acc, L)
    if b['skipped']:
        L.append('')
        L.append('skipped topics (definition cannot be parsed):')
        for n, r in sorted(b['skipped'].items()):
            L.append(f'  {n}: {r}')
    notes = list(b['issues']) + list(acc['notes'])
    notes += [f"mission {m['number']}: {n}" for m in acc['missions'] for n in m['notes']]
    for role, u in b['used'].items():
        if u['note']:
            notes.append(f"{u['topic']}: {u['note']}")
        if u['failed']:
            notes.append(f"{u['topic']}: {u['failed']} messages could not be decoded")
    if notes:
        L.append('')
        L.append('notes:')
        L.extend(f'  {n}' for n in notes)
    if acc.get('figures'):
        L.append('')
        L.append(f"figures: {len(acc['figures'])} written")
        L.extend(f'  {f}' for f in acc['figures'])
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


def _positive(name, x):
    if not (math.isfinite(x) and x > 0):
        raise ValueError(f'{name} must be a finite number > 0')


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == 'fleet' and not (len(argv) == 1 and os.path.exists('fleet')):
        from .fleet import main as fleet_main  # noqa: PLC0415
        return fleet_main(argv[1:])
    if '--fit' in argv:
        from .fit_cli import main as fit_main  # noqa: PLC0415
        return fit_main([a for a in argv if a != '--fit'])
    ap = argparse.ArgumentParser(prog='energy_report',
                                 description=__doc__.strip().split('\n\n')[0],
                                 epilog='energy_report --fit BAG --help: the loss fit; '
                                 'energy_report fleet --help: many bags at once')
    ap.add_argument('bag', help='bag directory, or one .mcap / .db3 file')
    ap.add_argument('--json', nargs='?', const='-', default=None, metavar='FILE',
                    help="write the account as JSON to FILE ('-' or no FILE: stdout)")
    ap.add_argument('--figures', '--plots', dest='figures', metavar='DIR',
                    help='write PNG figures to DIR')
    ap.add_argument('--max-gap', type=float, default=0.05,
                    help='longest sample interval bridged by the trapezoid [s]')
    ap.add_argument('--startup-window', type=float, default=1.0,
                    help="window after the goal's acceptance for the start-up current [s]")
    ap.add_argument('--params', help='physical parameter file (default config/mosts.yaml)')
    ap.add_argument('--no-baseline', action='store_true',
                    help='skip the differential-drive baseline')
    ap.add_argument('--generic', action='store_true',
                    help='decode every message with the library deserializer (reference)')
    args = ap.parse_args(argv)
    from .bag.storage import BagError  # noqa: PLC0415
    from .run import MissingTopicError  # noqa: PLC0415

    def account():
        _positive('--max-gap', args.max_gap)
        _positive('--startup-window', args.startup_window)
        from scvt_core import params as params_mod  # noqa: PLC0415
        params = params_mod.load_parameters(args.params)
        prog = Progress(1)
        try:
            return report(args.bag, params, args.max_gap, args.startup_window,
                          not args.no_baseline, args.generic, prog, args.figures)[0]
        finally:
            prog.close()

    code, acc = cli.guarded('energy_report', (BagError, MissingTopicError, ValueError, OSError),
                            account)
    if code:
        return code

    def output():
        if args.json is not None:
            cli.write_json(json.dumps(_clean_json(acc), indent=2, default=_json_default),
                           args.json)
        if args.json != '-':
            print(format_table(acc))

    return cli.write_output('energy_report', output)


if __name__ == '__main__':
    sys.exit(main())
