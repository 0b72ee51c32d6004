#!/usr/bin/env python3
"""
Benchmark of the simulated plant: prints figures, asserts nothing.

1. plant core alone: RK4 steps per second (HOLD, ideal; and with losses on);
2. batch mode: the paper mission (planner + control law + plant) as a multiple of real
   time (goal >= 100x), median and range of --runs runs;
3. the plant node at a 1 ms step: achieved real-time factor for a requested factor
   (read from its /diagnostics), alone in its process.

    python src/mosts_sim/bench/bench_sim.py [--json] [--no-node] [--node-seconds 5] [--runs 7]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time


def bench_core(losses: bool, seconds: float = 2.0) -> dict:
    from scvt_core.plant import MODE_FORCE, Plant, PlantOptions
    from scvt_core.params import load_parameters
    plant = Plant(load_parameters(), PlantOptions(losses=losses))
    plant.reset(variator_angle=0.1)
    n = int(seconds / plant.options.step)
    t0 = time.perf_counter()
    for _ in range(n):
        plant.set_shift_command(MODE_FORCE, 0.0)
        plant.step()
    wall = time.perf_counter() - t0
    return {'steps': n, 'wall': wall, 'us_per_step': wall / n * 1e6,
            'realtime_factor': seconds / wall}


def bench_batch(losses: bool, runs: int = 7) -> dict:
    """
    Run the paper mission ``runs`` times: median and range of the real-time factor.

    The shared machine's speed varies within seconds; one run says little.
    """
    import statistics
    from mosts_sim.batch import run_mission
    rs = [run_mission(None, losses=losses) for _ in range(runs)]
    f = sorted(r.realtime_factor for r in rs)
    r = rs[-1]
    return {'duration': r.duration, 'wall': statistics.median(x.wall_time for x in rs),
            'realtime_factor': statistics.median(f), 'realtime_factor_min': f[0],
            'realtime_factor_max': f[-1], 'runs': runs,
            'energy': r.energy, 'diffdrive_energy': r.diffdrive_energy, 'ratio': r.ratio}


def bench_node(rtf: float, seconds: float) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    import mosts_testing as testing
    did = testing.free_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(did)
    root = testing.workspace_root()
    proc = testing.NodeProcess('mosts_sim', 'plant', [
        '--ros-args', '--params-file', os.path.join(root, 'config', 'mosts.yaml'),
        '--params-file', os.path.join(root, 'config', 'plant.yaml'),
        '-p', f'plant:real_time_factor:={rtf}',
        '-p', f'plant:max_steps_per_tick:={max(20, int(rtf * 20))}'],
        domain_id=did)
    rclpy.init()
    node = rclpy.create_node('bench_probe')
    got = []

    def cb(msg):
        for st in msg.status:
            if st.name.startswith('plant'):
                d = {kv.key: kv.value for kv in st.values}
                got.append(float(d.get('real_time_factor_achieved', 'nan')))
    node.create_subscription(DiagnosticArray, '/diagnostics', cb, 10)
    end = time.monotonic() + seconds + 5.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()
    proc.stop()
    vals = [v for v in got[1:] if math.isfinite(v)]
    return {'requested': rtf, 'achieved': (sum(vals) / len(vals)) if vals else float('nan'),
            'samples': len(vals)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    ap.add_argument('--json', action='store_true')
    ap.add_argument('--no-node', action='store_true')
    ap.add_argument('--node-seconds', type=float, default=5.0)
    ap.add_argument('--runs', type=int, default=7, help='batch runs per case (median)')
    a = ap.parse_args(argv)
    out = {'core_ideal': bench_core(False), 'core_losses': bench_core(True),
           'batch_ideal': bench_batch(False, a.runs), 'batch_losses': bench_batch(True, a.runs),
           'load_average': os.getloadavg()}
    if not a.no_node:
        out['node'] = [bench_node(f, a.node_seconds) for f in (1.0, 5.0, 20.0)]
    if a.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"machine load average {out['load_average'][0]:.2f} (shared machine: figures vary)")
    for k in ('core_ideal', 'core_losses'):
        c = out[k]
        print(f"plant core ({k[5:]}): {c['us_per_step']:.1f} us/step = "
              f"{c['realtime_factor']:.0f}x real time")
    for k in ('batch_ideal', 'batch_losses'):
        b = out[k]
        print(f"batch paper mission ({k[6:]}): {b['duration']:.1f} s in {b['wall']:.2f} s = "
              f"{b['realtime_factor']:.1f}x real time, median of {b['runs']} "
              f"({b['realtime_factor_min']:.0f}-{b['realtime_factor_max']:.0f}x; goal >= 100x); "
              f"E = {b['energy']:.1f} J")
    for n in out.get('node', []):
        print(f"plant node, 1 ms step: requested {n['requested']:g}x, "
              f"achieved {n['achieved']:.2f}x ({n['samples']} diagnostics samples)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
