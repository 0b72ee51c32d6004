"""
energy_fleet: the energy account of many recorded runs at once, one row per mission.

    energy_fleet DIR... [--out PREFIX] [--jobs N] [--scheduler tcp://HOST:PORT]
    energy_report fleet DIR...       (the same)

Finds every bag under the directory trees given (a directory with metadata.yaml or
storage files, or a loose .mcap / .db3 file), accounts each one with
:func:`mosts_analysis.energy_report.report` and writes one table, ``PREFIX.csv`` and
``PREFIX.md``, with one row per mission: the figures of Table 3 for each run (energy
raw and counted back to the starting motor speed, J/m, peak current, the differential
drive on the same wheel speeds and the ratio against it), and the same figures across
the runs (n, mean, median, min, max beside the paper's); plus ``PREFIX.png``.

The bags are spread over the machine's cores (a process pool of ``--jobs``, default
all cores; 1: in this process). With ``--scheduler`` the same function runs on a Dask
cluster (``dask.distributed``, an optional extra: ``pip install dask distributed``)
whose workers have this workspace's packages and see the bags under the same paths. A
bag that cannot be read (corrupt, truncated beyond use, no motor/state) is a row with
its reason; a truncated bag that can be read is accounted and its row says so; the
other bags finish either way.
Exit codes: 0 every bag accounted, 1 some rows are errors, 2 bad input, 3 internal
error.
"""
from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass, field
import math
import os
import sys

from . import cli

__all__ = ['FIELDS', 'find_bags', 'analyse_bag', 'run_fleet', 'FleetResult', 'summarise',
           'write_csv', 'write_markdown', 'write_figure', 'main']

FIELDS = ('bag', 'mission', 'name', 'status', 'reason', 'end', 't_start', 'duration',
          'energy', 'recharge', 'energy_at_start_speed', 'distance', 'energy_per_metre',
          'peak_current', 'startup_current', 'diffdrive_energy', 'ratio',
          'motor_rpm_min', 'motor_rpm_max', 'notes')
# summary rows: (field, label, paper figure or None)
SUMMARY = (('energy', 'MOSTS energy, raw [J]', 'mosts_simulation'),
           ('energy_at_start_speed', 'MOSTS energy at the start speed [J]', None),
           ('diffdrive_energy', 'differential drive [J]', 'diffdrive_simulation'),
           ('ratio', 'MOSTS / differential drive', 'ratio'),
           ('energy_per_metre', 'MOSTS J/m', None),
           ('peak_current', 'MOSTS peak current [A]', None))
_STORAGE = ('.mcap', '.db3', '.mcap.zstd', '.db3.zstd')


def _is_storage(name: str) -> bool:
    return name.endswith(_STORAGE)


def find_bags(paths) -> tuple:
    """
    Find the bags under ``paths``; return (bags, missing).

    (bags, missing): every bag under ``paths`` in sorted order, and the paths that do not exist.
    A directory holding metadata.yaml or a storage file is one bag (not searched further); other
    directories are searched; a storage file outside a bag directory is a bag of its own.
    """
    bags, missing = [], []
    for p in paths:
        p = os.path.normpath(str(p))
        if not os.path.exists(p):
            missing.append(p)
            continue
        if os.path.isfile(p):
            bags.append(p)
            continue
        for root, dirs, files in os.walk(p, followlinks=False):
            if 'metadata.yaml' in files or any(_is_storage(f) for f in files):
                bags.append(root)
                dirs[:] = []
                continue
            dirs.sort()
    return sorted(dict.fromkeys(bags)), missing


def _f(x):
    return float(x) if x is not None and isinstance(x, (int, float)) and math.isfinite(x) \
        else float('nan')


def _error_row(path, reason, status='error'):
    row = dict.fromkeys(FIELDS, '')
    row.update(bag=str(path), mission=-1, status=status, reason=reason)
    for k in FIELDS:
        if k not in ('bag', 'mission', 'name', 'status', 'reason', 'end', 'notes'):
            row[k] = float('nan')
    return row


def analyse_bag(path, params=None, max_gap: float = 0.05, baseline: bool = True) -> list:
    """
    Return the rows of one bag (one per mission); never raise.

    A bag that cannot be accounted is one row with status 'error' and the reason.
    """
    try:
        from .bag.storage import BagError  # noqa: PLC0415
        from .energy_report import report  # noqa: PLC0415
        from .run import MissingTopicError  # noqa: PLC0415
        try:
            acc, _run, _bag = report(path, params, max_gap=max_gap, baseline=baseline)
        except (BagError, MissingTopicError, ValueError, OSError) as exc:
            return [_error_row(path, str(exc))]
    except Exception as exc:  # noqa: BLE001 - a row, not a crash of the fleet
        return [_error_row(path, f'internal error: {type(exc).__name__}: {exc}')]
    b = acc['bag']
    status = 'truncated' if b['truncated'] else 'ok'
    issues = '; '.join(b['issues']) if b['truncated'] else ''
    rows = []
    for m in acc['missions']:
        base = m['baseline']
        band = m['motor_speed_rpm'] or {}
        notes = list(m['notes']) + ([] if b['truncated'] else list(b['issues']))
        rows.append({
            'bag': str(path), 'mission': int(m['number']), 'name': m['name'] or '',
            'status': status, 'reason': issues, 'end': m['end'],
            't_start': _f(m['t_start']), 'duration': _f(m['duration']),
            'energy': _f(m['energy']), 'recharge': _f(m['flywheel']['recharge']),
            'energy_at_start_speed': _f(m['energy_at_start_speed']),
            'distance': _f(m['distance']), 'energy_per_metre': _f(m['energy_per_metre']),
            'peak_current': _f(m['peak_current']), 'startup_current': _f(m['startup_current']),
            'diffdrive_energy': _f(base.get('energy')) if base.get('available') else float('nan'),
            'ratio': _f(m['ratio_to_baseline']),
            'motor_rpm_min': _f(band.get('min')), 'motor_rpm_max': _f(band.get('max')),
            'notes': '; '.join(notes)})
    return rows or [_error_row(path, 'no mission in the account')]


def _analyse_task(args):
    return analyse_bag(*args)


# what a fork server imports once, so each worker starts with them
_PRELOAD = ['numpy', 'mosts_analysis.account', 'mosts_analysis.run',
            'mosts_analysis.bag.decode', 'mosts_analysis.bag.storage', 'scvt_core.diffdrive']


def _mp_context():
    """
    Return the multiprocessing context of the workers: fork, else a fork server.

    Fork while this process runs one thread (the workers start with what it has imported and
    compiled); else workers forked from a fork server (a process that has only imported the
    analysis), as forking a process with threads (a Dask client's, say) can leave a lock held in
    the child.
    """
    import multiprocessing as mp  # noqa: PLC0415
    import threading  # noqa: PLC0415
    methods = mp.get_all_start_methods()
    if 'fork' in methods and threading.active_count() == 1:
        return mp.get_context('fork')
    if 'forkserver' not in methods:
        return mp.get_context()
    ctx = mp.get_context('forkserver')
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


def _local(bags, task_args, jobs):
    if jobs <= 1 or len(bags) <= 1:
        return [analyse_bag(*a) for a in task_args]
    from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415
    from concurrent.futures.process import BrokenProcessPool  # noqa: PLC0415
    ctx = _mp_context()

    def result(f, k):
        try:
            return f.result()
        except BrokenProcessPool:
            return None
        except Exception as exc:  # noqa: BLE001 - a row, not a crash of the fleet
            return [_error_row(bags[k], f'the worker failed: {type(exc).__name__}: {exc}')]
    out: list = [None] * len(bags)
    try:
        with ProcessPoolExecutor(max_workers=min(jobs, len(bags)), mp_context=ctx) as ex:
            futs = [ex.submit(_analyse_task, a) for a in task_args]
            out = [result(f, k) for k, f in enumerate(futs)]
    except BrokenProcessPool:
        pass
    # a worker that died took the pool's pending bags with it: those again, one process
    # each, so a bag that kills its worker costs only its own row
    for k in [k for k, r in enumerate(out) if r is None]:
        try:
            with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as ex:
                out[k] = result(ex.submit(_analyse_task, task_args[k]), k)
        except BrokenProcessPool:
            out[k] = None
        if out[k] is None:
            out[k] = [_error_row(bags[k], 'the worker process died analysing this bag')]
    return out


def _dask(bags, task_args, scheduler):
    try:
        from distributed import Client  # noqa: PLC0415
    except ImportError:
        raise ValueError('--scheduler needs dask.distributed (pip install dask distributed, '
                         'see tools/requirements.txt)') from None
    try:
        client = Client(scheduler, timeout=30, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f'cannot reach the Dask scheduler {scheduler}: {exc}') from None
    try:
        futs = client.map(_analyse_task, task_args, pure=False)
        out = []
        for path, f in zip(bags, futs):
            try:
                out.append(f.result())
            except Exception as exc:  # noqa: BLE001 - a worker lost: a row
                out.append([_error_row(path, f'the Dask task failed: {type(exc).__name__}: '
                                             f'{exc}')])
        return out
    finally:
        client.close()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:            # not on Linux
        return os.cpu_count() or 1


@dataclass
class FleetResult:
    rows: list
    bags: list
    summary: dict = field(default_factory=dict)

    @property
    def errors(self) -> list:
        return [r for r in self.rows if r['status'] == 'error']


def run_fleet(paths, params=None, jobs: int | None = None, scheduler: str | None = None,
              max_gap: float = 0.05, baseline: bool = True) -> FleetResult:
    """Account every bag under ``paths``: one row per mission, in bag order."""
    from scvt_core.params import load_parameters  # noqa: PLC0415
    params = params or load_parameters()
    bags, missing = find_bags(paths)
    args = [(b, params, max_gap, baseline) for b in bags]
    if scheduler:
        per_bag = _dask(bags, args, scheduler)
    else:
        per_bag = _local(bags, args, jobs if jobs else _cores())
    rows = [_error_row(p, 'no such file or directory') for p in missing]
    for r in per_bag:
        rows.extend(r)
    return FleetResult(rows, bags, summarise(rows))


def summarise(rows) -> dict:
    """
    Summarise each SUMMARY figure across the missions that ended done.

    Rows of bags that could not be read, and missions aborted or cut off by the end of a
    recording, are left out and counted. Per figure: n, mean, median, min, max, std, and the
    paper's Table 3 figure.
    """
    import numpy as np  # noqa: PLC0415
    from .account import PAPER_TABLE3  # noqa: PLC0415
    paper = dict(PAPER_TABLE3)
    paper['ratio'] = paper['mosts_simulation'] / paper['diffdrive_simulation']
    ok = [r for r in rows if r['status'] != 'error' and r['end'] == 'done']
    errors = sum(r['status'] == 'error' for r in rows)
    out = {'missions': len(rows) - errors, 'done': len(ok), 'bags': len({r['bag'] for r in rows}),
           'errors': errors, 'not_done': len(rows) - errors - len(ok)}
    for key, label, pk in SUMMARY:
        x = np.array([r[key] for r in ok], float)
        x = x[np.isfinite(x)]
        out[key] = {'label': label, 'n': int(x.size),
                    'mean': float(x.mean()) if x.size else float('nan'),
                    'median': float(np.median(x)) if x.size else float('nan'),
                    'min': float(x.min()) if x.size else float('nan'),
                    'max': float(x.max()) if x.size else float('nan'),
                    'std': float(x.std(ddof=1)) if x.size > 1 else float('nan'),
                    'paper': paper.get(pk) if pk else None}
    out['paper_experiment'] = paper['mosts_experiment']
    return out


def write_csv(rows, path) -> str:
    with open(path, 'w', newline='', encoding='utf-8') as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f'{r[k]:.6g}' if isinstance(r[k], float) and math.isfinite(r[k])
                            else ('' if isinstance(r[k], float) else r[k])) for k in FIELDS})
    return str(path)


def _md(x, spec='.2f'):
    return '' if not isinstance(x, (int, float)) or not math.isfinite(x) else f'{x:{spec}}'


def _cell(s):
    return str(s).replace('|', '\\|').replace('\n', ' ')


def write_markdown(res: FleetResult, path, root: str = '') -> str:
    s = res.summary
    L = [f"# Energy of {s['bags']} bags, {s['missions']} missions"
         + (f" ({s['errors']} rows with errors)" if s['errors'] else ''), '',
         '| bag | # | mission | end | E raw [J] | E at w0 [J] | d [m] | J/m | i pk [A] '
         '| diff [J] | ratio | status |',
         '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in res.rows:
        bag = os.path.relpath(r['bag'], root) if root else r['bag']
        st = r['status'] + (f": {r['reason']}" if r['reason'] else '')
        L.append(f"| {_cell(bag)} | {r['mission'] if r['mission'] >= 0 else ''} | "
                 f"{_cell(r['name'])} | {r['end']} | {_md(r['energy'])} | "
                 f"{_md(r['energy_at_start_speed'])} | {_md(r['distance'])} | "
                 f"{_md(r['energy_per_metre'])} | {_md(r['peak_current'])} | "
                 f"{_md(r['diffdrive_energy'])} | {_md(r['ratio'], '.3f')} | {_cell(st)} |")
    L += ['', '## Table 3 across the runs', '',
          f"Over the {s['done']} missions that ended done"
          + (f" ({s['not_done']} aborted, open or cut off left out)" if s['not_done'] else '')
          + '.', '',
          '| figure | n | mean | median | min | max | std | paper (sim) |',
          '|---|---|---|---|---|---|---|---|']
    for key, _label, _pk in SUMMARY:
        f = s[key]
        sp = '.3f' if key == 'ratio' else '.2f'
        L.append(f"| {f['label']} | {f['n']} | {_md(f['mean'], sp)} | {_md(f['median'], sp)} "
                 f"| {_md(f['min'], sp)} | {_md(f['max'], sp)} | {_md(f['std'], sp)} | "
                 f"{_md(f['paper'], sp) if f['paper'] is not None else ''} |")
    L += ['', f"Paper, MOSTS experiment: {s['paper_experiment']:.2f} J. E at w0: the raw "
          'energy plus the flywheel recharge to the starting motor speed; diff: the '
          'differential drive on the same wheel speeds; ratio = raw / diff.', '']
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write('\n'.join(L))
    return str(path)


def write_figure(res: FleetResult, path) -> str:
    """
    Write the figure of the energy per mission and the ratio, with the paper's figures.

    Energy per mission: raw, at the start speed, differential drive.
    """
    import matplotlib  # noqa: PLC0415
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415
    ok = [r for r in res.rows if r['status'] != 'error']
    x = np.arange(len(ok))
    s = res.summary
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True,
                                 gridspec_kw={'height_ratios': [2, 1]})
    done = np.array([r['end'] == 'done' for r in ok], bool)
    for key, lab, mk in (('energy', 'MOSTS raw', 'o'),
                         ('energy_at_start_speed', 'MOSTS at start speed', 's'),
                         ('diffdrive_energy', 'differential drive', '^')):
        y = np.array([r[key] for r in ok], float)
        line, = a1.plot(x[done], y[done], mk, ms=4, label=lab)
        if (~done).any():            # aborted, open or cut off: hollow
            a1.plot(x[~done], y[~done], mk, ms=5, mfc='none', color=line.get_color())
    for val, lab, ls in ((s['energy']['paper'], 'paper MOSTS sim', '--'),
                         (s['paper_experiment'], 'paper MOSTS exp', ':'),
                         (s['diffdrive_energy']['paper'], 'paper diff drive', '-.')):
        a1.axhline(val, color='gray', ls=ls, lw=1)
        a1.annotate(lab, (0, val), fontsize=7, color='gray', va='bottom')
    a1.set_ylabel('energy per mission [J]')
    a1.legend(fontsize=8, loc='best')
    a1.set_title(f"{s['missions']} missions of {s['bags']} bags"
                 + (f", {s['errors']} errors" if s['errors'] else ''))
    ratio = np.array([r['ratio'] for r in ok], float)
    a2.plot(x[done], ratio[done], 'o', ms=4)
    a2.plot(x[~done], ratio[~done], 'o', ms=5, mfc='none', color='C0')
    a2.xaxis.get_major_locator().set_params(integer=True)
    a2.axhline(s['ratio']['paper'], color='gray', ls='--', lw=1)
    a2.set_ylabel('MOSTS / diff drive')
    a2.set_xlabel('mission (bag order; hollow: not done)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='energy_fleet', description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('dirs', nargs='+', help='directory trees of bags (or bags)')
    ap.add_argument('--out', default='fleet', metavar='PREFIX',
                    help='write PREFIX.csv, PREFIX.md and PREFIX.png (default ./fleet)')
    ap.add_argument('--jobs', type=int, default=0,
                    help='worker processes (default: every core; 1: in this process)')
    ap.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                    help='run on this Dask scheduler instead of a local process pool')
    ap.add_argument('--params', help='physical parameter file (default config/mosts.yaml)')
    ap.add_argument('--max-gap', type=float, default=0.05)
    ap.add_argument('--no-baseline', action='store_true')
    ap.add_argument('--no-figure', action='store_true')
    args = ap.parse_args(argv)
    from scvt_core.params import ParameterError, load_parameters  # noqa: PLC0415

    def fleet():
        if args.jobs < 0:
            raise ValueError('--jobs must be >= 0')
        if not (math.isfinite(args.max_gap) and args.max_gap > 0):
            raise ValueError('--max-gap must be a finite number > 0')
        params = load_parameters(args.params)
        res = run_fleet(args.dirs, params, args.jobs or None, args.scheduler, args.max_gap,
                        not args.no_baseline)
        if not res.bags:
            missing = [r['bag'] for r in res.rows]
            raise ValueError(('no such file or directory: ' + ', '.join(missing)) if missing
                             else 'no bag found under ' + ', '.join(args.dirs))
        out_dir = os.path.dirname(os.path.abspath(args.out))
        os.makedirs(out_dir, exist_ok=True)
        root = os.path.commonpath([os.path.abspath(b) for b in res.bags])
        root = root if os.path.isdir(root) else os.path.dirname(root)
        written = [write_csv(res.rows, args.out + '.csv'),
                   write_markdown(res, args.out + '.md',
                                  os.path.dirname(root) if len(res.bags) == 1 else root)]
        if not args.no_figure:
            written.append(write_figure(res, args.out + '.png'))
        return res, written

    code, done = cli.guarded('energy_fleet', (ParameterError, ValueError, OSError), fleet)
    if code:
        return code
    res, written = done
    s = res.summary
    e = s['energy']
    print(f"{s['bags']} bags, {s['missions']} missions, {s['errors']} errors; MOSTS raw "
          f"energy median {_md(e['median'])} J (min {_md(e['min'])}, max {_md(e['max'])}); "
          f"ratio median {_md(s['ratio']['median'], '.3f')}")
    for r in res.errors:
        print(f"  {r['bag']}: {r['reason']}")
    for w in written:
        print(f'written: {w}')
    return 1 if res.errors else 0


if __name__ == '__main__':
    sys.exit(main())
