#!/usr/bin/env python3
"""
Benchmark of the least-energy planning: prints figures, asserts nothing.

1. planning time: plan_mission of the least-energy paper mission (as the variator
   planner and the batch plan it: no offline prediction), median and range of --runs
   runs (goal: < 10 s); the model's energies of the sine and least-energy plans;
2. batch mode (unless --no-batch): the mission with its least-energy profiles and with
   every move sine, through runner + sequencer + law + plant, losses on and off:
   energy, time, pose error.

    python src/mosts_sim/bench/bench_least_energy.py [--json] [--runs 5] [--no-batch]
        [--mission config/missions/paper_least_energy.yaml]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time


def _default_mission() -> str:
    from scvt_core.planning import default_missions_dir
    return os.path.join(default_missions_dir(), 'paper_least_energy.yaml')


def _sine_text(path: str) -> str:
    """Return the mission of ``path`` with every run and turn sine (YAML text)."""
    import dataclasses
    from scvt_core.planning import ProfileKind, load_mission, mission_to_yaml
    m = load_mission(path)
    segs = tuple(dataclasses.replace(s, profile=None) if hasattr(s, 'profile') else s
                 for s in m.segments)
    return mission_to_yaml(dataclasses.replace(m, segments=segs, profile=ProfileKind.SINE))


def bench_planning(mission: str, runs: int) -> dict:
    from scvt_core.params import load_parameters
    from scvt_core.planning import plan_mission
    params = load_parameters()
    walls, plan = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        plan = plan_mission(mission, params, predict=False)
        walls.append(time.perf_counter() - t0)
    r = plan.optimisation
    if r is None:
        raise ValueError(f'{mission}: no least_energy entry to optimise')
    return {'mission': plan.mission.name, 'runs': runs, 'wall_median': statistics.median(walls),
            'wall_min': min(walls), 'wall_max': max(walls), 'goal': 10.0,
            'model_losses': r.config.losses, 'model_count_back': r.config.count_back,
            'model_energy_sine': r.energy_sine,
            'model_energy_least': r.energy, 'model_saving': r.saving,
            'model_saving_percent': 100.0 * r.saving_fraction,
            'moves': [{'label': m.label, 'profile': m.profile.value, 'binding': m.binding}
                      for m in r.moves]}


def bench_batch(sine: str, least: str) -> dict:
    """``sine``, ``least``: the two missions (paths or YAML text)."""
    from mosts_sim.batch import run_mission
    from scvt_core.params import load_parameters
    from scvt_core.plant import PlantOptions
    params = load_parameters()
    out = {}
    for losses in (True, False):
        row = {}
        for name, path in (('sine', sine), ('least', least)):
            r = run_mission(path, params, options=PlantOptions(losses=losses))
            d = r.final_pose[2] - r.planned_pose[2]
            row[name] = {'energy': r.energy, 'energy_counted_back': r.energy_counted_back,
                         'duration': r.duration,
                         'result': r.result.value if r.result else None,
                         'pose_error': r.pose_error,
                         'yaw_error_deg': math.degrees(abs(math.atan2(math.sin(d), math.cos(d)))),
                         'motor_speed_rpm': (r.motor_speed_min_rpm, r.motor_speed_max_rpm),
                         'terms': {k: r.energy_terms[k] for k in ('copper', 'spin', 'load',
                                                                  'stored', 'slip')}}
        for key in ('energy', 'energy_counted_back'):
            suffix = key[len('energy'):]
            row['saving' + suffix] = row['sine'][key] - row['least'][key]
            row['saving_percent' + suffix] = 100.0 * row['saving' + suffix] / row['sine'][key]
        out['losses' if losses else 'ideal'] = row
    return out


def _print(res: dict) -> None:
    p = res['planning']
    print(f"planning '{p['mission']}': median {p['wall_median']:.2f} s over {p['runs']} runs "
          f"({p['wall_min']:.2f}..{p['wall_max']:.2f} s; goal < {p['goal']:g} s)")
    print(f"  model (losses {'on' if p['model_losses'] else 'off'}, least "
          f"{'E counted back' if p['model_count_back'] else 'E'}): sine "
          f"{p['model_energy_sine']:.2f} J, least-energy {p['model_energy_least']:.2f} J, "
          f"saving {p['model_saving']:.2f} J ({p['model_saving_percent']:.2f} %)")
    for m in p['moves']:
        print(f"    {m['label']:12s} {m['profile']:13s} tightest limit: {m['binding']}")
    for key, row in res.get('batch', {}).items():
        print(f'batch, {key}: saving {row["saving"]:.2f} J ({row["saving_percent"]:.2f} %); '
              f'counted back to the start speed {row["saving_counted_back"]:.2f} J '
              f'({row["saving_percent_counted_back"]:.2f} %)')
        for name in ('sine', 'least'):
            r = row[name]
            t = r['terms']
            print(f"  {name:6s} {r['energy']:8.2f} J (counted back {r['energy_counted_back']:.2f} "
                  f"J) in {r['duration']:.2f} s, {r['result']}, "
                  f"pose off {r['pose_error']:.3f} m / {r['yaw_error_deg']:.2f} deg, motor "
                  f"{r['motor_speed_rpm'][0]:.0f}..{r['motor_speed_rpm'][1]:.0f} rpm; copper "
                  f"{t['copper']:.1f}, spin {t['spin']:.1f}, load {t['load']:.1f}, stored "
                  f"{t['stored']:.1f} J")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    ap.add_argument('--mission', default=None,
                    help='least-energy mission (default config/missions/paper_least_energy.yaml)')
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--no-batch', action='store_true')
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    if a.runs < 1:
        print('bench_least_energy: --runs must be >= 1', file=sys.stderr)
        return 2
    least = a.mission or _default_mission()
    res = {'planning': bench_planning(least, a.runs)}
    if not a.no_batch:
        res['batch'] = bench_batch(_sine_text(least), least)
    if a.json:
        print(json.dumps(res, indent=1, default=float))
    else:
        _print(res)
    return 0


if __name__ == '__main__':
    sys.exit(main())
