"""
fit_losses: the plant's loss parameters estimated from a recorded run.

    fit_losses BAG [--params FILE] [--out FILE] [--fit-load] [--only NAMES] [--json [FILE]]
    energy_report --fit BAG ...      (the same)

Fits scvt.spin_mu_static, scvt.mu_kinetic, scvt.stribeck_velocity, motor.friction_torque
and motor.armature_resistance (with ``--fit-load`` also vehicle.load_torque) to the bag's
armature current (:mod:`mosts_analysis.fit`), starting from ``--params`` (default
config/mosts.yaml), and prints each parameter with its 95 % confidence, whether the run
identifies it and why not. ``--out`` writes a parameter file in the form of
config/mosts.yaml -- the given file with the estimated values put in and a comment on
each -- that the plant takes as it is (``--params-file``, ``batch_mission --params``).
Exit codes: 0 ok, 2 bad input (not a bag, no motor/state, too short, nothing to fit),
3 internal error. Never a traceback.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys

import yaml

from . import cli

__all__ = ['main', 'format_fit', 'fit_as_dict', 'write_params_file', 'render_params_file']


def _fmt(x, spec='.5g'):
    return 'n/a' if x is None or not math.isfinite(x) else f'{x:{spec}}'


def format_fit(res, bag_path='') -> str:
    L = [f'Loss fit of {bag_path}: {res.samples} samples of the torque balance over '
         f'{res.duration:.2f} s, variator angle {math.degrees(res.theta_range[0]):.2f}..'
         f'{math.degrees(res.theta_range[1]):.2f} deg', '']
    L.append(f"{'parameter':<28} {'given':>11} {'estimate':>11} {'+-95 %':>10} "
             f"{'least sq.':>11}  identified")
    for p in res.parameters.values():
        L.append(f'{p.name:<28} {_fmt(p.given):>11} {_fmt(p.value):>11} {_fmt(p.ci95, ".3g"):>10} '
                 f'{_fmt(p.least_squares):>11}  {"yes" if p.identifiable else "NO"}')
    why = [p for p in res.parameters.values() if not p.identifiable]
    if why:
        L.append('')
        L.append('not identified (the estimate moves them from the given values only along '
                 'the combinations the run pins down):')
        for p in why:
            L.append(f'  {p.name}: {p.reason}')
    for b in res.blocks:
        L.append('')
        L.append(f'{b.name} balance: {b.samples} samples, residual {b.rms * 1e3:.3g} mA RMS, '
                 f'autocorrelation {b.tau:.1f} samples, condition number '
                 f'{_fmt(b.condition, ".3g")} (scaled Jacobian)')
        if b.directions:
            L.append('  combinations of the parameters not identified (scaled by their '
                     'magnitudes), 95 % confidence:')
        for ci, ok, ld in b.directions:
            terms = ' '.join(f'{v:+.2f} {k}' for k, v in
                             sorted(ld.items(), key=lambda kv: -abs(kv[1])) if abs(v) >= 0.05)
            conf = f'+-{100 * ci:.3g} %' if 100 * ci < 1000 else '> +-1000 %'
            L.append(f'  {"resolved  " if ok else "unresolved"} {conf:>12}: {terms}')
    if res.excluded:
        L.append('')
        L.append('left out of the torque balance: ' + ', '.join(
            f'{k} ({v} samples)' for k, v in res.excluded.items()))
    if res.notes:
        L.append('')
        L.append('notes:')
        L.extend(f'  {n}' for n in res.notes)
    return '\n'.join(L)


def fit_as_dict(res, bag_path='') -> dict:
    def clean(x):
        return x if isinstance(x, (int, str, bool)) or (isinstance(x, float)
                                                        and math.isfinite(x)) else None
    return {
        'bag': str(bag_path), 'samples': res.samples, 'duration': res.duration,
        'theta_range': list(res.theta_range), 'excluded': res.excluded, 'notes': res.notes,
        'parameters': {n: {k: clean(v) for k, v in vars(p).items()}
                       for n, p in res.parameters.items()},
        'identified': res.identified, 'unidentified': res.unidentified,
        'blocks': [{'name': b.name, 'samples': b.samples, 'rms': b.rms, 'tau': b.tau,
                    'condition': clean(b.condition), 'singular_values': b.singular_values,
                    'model_check': b.model_check,
                    'directions': [{'ci95': clean(c), 'resolved': ok, 'loadings': ld}
                                   for c, ok, ld in b.directions]} for b in res.blocks]}


_GROUP = re.compile(r'^(\s*)([A-Za-z_]\w*):\s*(#.*)?$')
_KEY = re.compile(r'^(\s+)([A-Za-z_]\w*):(\s*)([^#\s][^#]*?)(\s*)(#.*)?$')


def _comment(p, bag_path):
    if p.identifiable:
        return f'# fitted from {bag_path} (+-{p.ci95:.2g} at 95 %)'
    moved = ('kept as given' if p.value == p.given
             else f'given {p.given:.6g}, moved with its combination')
    return f'# fit: not identifiable from {bag_path} ({moved})'


def render_params_file(source_text: str, res, bag_path='') -> str:
    """
    Return the text of ``source_text`` with the estimates of ``res`` put in place.

    ``source_text`` is a config/mosts.yaml; each estimate comes with a comment. Raises KeyError
    if a parameter's line is not found.
    """
    lines = source_text.splitlines(keepends=True)
    todo = dict(res.parameters.items())
    stack = []                                  # (indent, name) of the open mappings
    for k, line in enumerate(lines):
        body = line.strip()
        if not body or body.startswith('#'):
            continue
        ind = len(line) - len(line.lstrip())
        while stack and stack[-1][0] >= ind:
            stack.pop()
        m = _GROUP.match(line)
        if m:
            stack.append((ind, m.group(2)))
            continue
        km = _KEY.match(line)
        if not km or not stack:
            continue
        p = todo.pop(f'{stack[-1][1]}.{km.group(2)}', None)
        if p is None:
            continue
        nl = '\n' if line.endswith('\n') else ''
        val = f'{p.value:.6g}'
        pad = max(1, 38 - len(km.group(1)) - len(km.group(2)) - 2 - len(val))
        lines[k] = f'{km.group(1)}{km.group(2)}: {val}{" " * pad}{_comment(p, bag_path)}{nl}'
    if todo:
        raise KeyError(', '.join(sorted(todo)))
    head = (f'# Loss parameters fitted by fit_losses from {bag_path};\n'
            '# every other value as in the parameter file the fit started from.\n')
    return head + ''.join(lines)


def write_params_file(path, res, source_path=None, bag_path='') -> str:
    """
    Write the estimates as a parameter file at ``path``.

    The file is the given one (``source_path``, default config/mosts.yaml) with the values put
    in, or, when its layout is not the usual one, the whole parameter set as YAML. Checked by
    reading it back as a MostsParams.
    """
    from scvt_core import params as params_mod  # noqa: PLC0415
    src = source_path or params_mod.default_config_path()
    try:
        with open(src, encoding='utf-8') as fh:
            text = render_params_file(fh.read(), res, bag_path)
    except (OSError, KeyError):
        groups: dict = {}
        for name, v in params_mod.flatten(res.params).items():
            g, k = name.split('.')
            groups.setdefault(g, {})[k] = v
        text = ('# Parameters with the loss parameters fitted by fit_losses from '
                f'{bag_path}\n' + yaml.safe_dump({'/**': {'ros__parameters': groups}},
                                                 sort_keys=False))
    doc = yaml.safe_load(text)
    section = doc['/**']['ros__parameters']
    flat = {f'{g}.{k}': float(v) for g, vals in section.items() for k, v in vals.items()}
    back = params_mod.from_flat(flat, base=res.given)
    for name, p in res.parameters.items():
        got = flat.get(name)
        if got is None or not math.isclose(got, p.value, rel_tol=1e-5, abs_tol=1e-12):
            raise ValueError(f'{path}: {name} reads back as {got}, not {p.value}')
    del back
    tmp = f'{path}.tmp'
    with open(tmp, 'w', encoding='utf-8') as fh:
        fh.write(text)
    os.replace(tmp, path)
    return str(path)


def main(argv=None) -> int:
    from .fit import DEFAULT_FREE, LOAD, PARAMETERS  # noqa: PLC0415
    ap = argparse.ArgumentParser(prog='fit_losses', description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('bag', help='bag directory, or one .mcap / .db3 file')
    ap.add_argument('--params', help='parameter file the fit starts from (default '
                    'config/mosts.yaml); also the template of --out')
    ap.add_argument('--out', metavar='FILE', help='write the parameter file with the estimates')
    ap.add_argument('--fit-load', action='store_true', help='also fit vehicle.load_torque')
    ap.add_argument('--only', metavar='NAMES',
                    help=f'comma-separated parameters to fit (of {", ".join(PARAMETERS)})')
    ap.add_argument('--smooth', type=float, default=0.04,
                    help='Savitzky-Golay window of the derivatives [s]')
    ap.add_argument('--form', choices=('polar', 'axis'), default='polar',
                    help="spin-moment form of the plant's spin law")
    ap.add_argument('--json', nargs='?', const='-', default=None, metavar='FILE',
                    help="write the result as JSON to FILE ('-' or no FILE: stdout)")
    args = ap.parse_args(argv)
    from scvt_core.params import ParameterError, load_parameters  # noqa: PLC0415
    from .fit import FitError, fit_bag  # noqa: PLC0415

    def fit():
        if not (math.isfinite(args.smooth) and args.smooth > 0):
            raise ValueError('--smooth must be a finite number > 0')
        free = (tuple(x.strip() for x in args.only.split(',') if x.strip()) if args.only
                else DEFAULT_FREE + ((LOAD,) if args.fit_load else ()))
        params = load_parameters(args.params)
        res = fit_bag(args.bag, params, free, args.smooth, args.form)
        written = write_params_file(args.out, res, args.params, args.bag) if args.out else None
        return res, written

    code, done = cli.guarded('fit_losses', (FitError, ParameterError, ValueError, OSError), fit)
    if code:
        return code
    res, written = done

    def output():
        if args.json is not None:
            d = fit_as_dict(res, args.bag)
            d['written'] = written
            cli.write_json(json.dumps(d, indent=2), args.json)
        if args.json != '-':
            print(format_fit(res, args.bag))
            if written:
                print(f'\nwritten: {written}')

    return cli.write_output('fit_losses', output)


if __name__ == '__main__':
    sys.exit(main())
