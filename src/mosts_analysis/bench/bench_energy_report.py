#!/usr/bin/env python3
"""
Throughput of the offline energy account (not a test: prints figures).

Generates a synthetic MOSTS bag of >= 1 M messages (1 kHz motor/state and scvt/state,
100 Hz odom, 50 Hz joint_states, 10 Hz mission/state) in a temporary directory, then
times:
  - open (scan MCAP, decompress chunks, index)    - bulk decode + account (fast path)
  - the same with every message through the library deserializer (generic path)
and checks that both give the same energy (1e-9 relative).

    python src/mosts_analysis/bench/bench_energy_report.py [--seconds 480] [--storage mcap]
"""
from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=480.0,
                    help='simulated run length at 1 kHz (480 s -> ~1.01 M messages)')
    ap.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    ap.add_argument('--skip-generic', action='store_true')
    ap.add_argument('--keep', action='store_true', help='keep the bag')
    ap.add_argument('--json', action='store_true',
                    help='end with one JSON line of the figures (tools/bench.py reads it)')
    args = ap.parse_args()
    out = {'storage': args.storage}

    from mosts_analysis.energy_report import report
    from mosts_analysis.bag.storage import open_bag
    from mosts_analysis.bag.synth import SyntheticRun, write_synthetic_bag

    tmp = tempfile.mkdtemp(prefix='mosts-bench-')
    path = os.path.join(tmp, 'bench')
    try:
        t0 = time.perf_counter()
        run = SyntheticRun(duration=args.seconds,
                           segment_times=tuple(args.seconds * f for f in (0, .2, .3, .5, .7, .9)))
        write_synthetic_bag(path, run, storage=args.storage)
        t_write = time.perf_counter() - t0
        size = sum(os.path.getsize(os.path.join(path, f)) for f in os.listdir(path))
        t0 = time.perf_counter()
        bag = open_bag(path)
        t_open = time.perf_counter() - t0
        n = bag.message_count
        out.update(messages=n, size_mb=size / 1e6, write_msgs_per_s=n / t_write,
                   open_msgs_per_s=n / t_open)
        print(f'bag: {n} messages, {size / 1e6:.1f} MB on disk ({args.storage}), '
              f'written in {t_write:.1f} s ({n / t_write:,.0f} msgs/s)')
        print(f'open/scan only:            {t_open:7.3f} s  {n / t_open:12,.0f} msgs/s')
        times = []
        for _ in range(3):          # best of 3: the machine is shared
            t0 = time.perf_counter()
            fast, _r, _b = report(path, baseline=False)
            times.append(time.perf_counter() - t0)
        t_fast = min(times)
        out.update(bulk_msgs_per_s_best=n / t_fast, bulk_msgs_per_s_worst=n / max(times),
                   goal_msgs_per_s=500000, energy_J=fast['energy'])
        print(f'energy_report, bulk path:  {t_fast:7.3f} s  {n / t_fast:12,.0f} msgs/s '
              f'(goal >= 500,000; best of 3, worst {n / max(times):,.0f})   '
              f'E = {fast["energy"]:.6f} J')
        t0 = time.perf_counter()
        withb, _r, _b = report(path, baseline=True)
        t_b = time.perf_counter() - t0
        b = withb['baseline']
        print(f'  + diff-drive baseline:   {t_b:7.3f} s  {n / t_b:12,.0f} msgs/s '
              f'(baseline {"%.1f J" % b["energy"] if b.get("available") else b.get("reason")})')
        exact = run.energy_exact()
        out.update(baseline_msgs_per_s=n / t_b, energy_relative_error=fast['energy'] / exact - 1)
        print(f'  analytic E = {exact:.6f} J, relative error {fast["energy"] / exact - 1:+.2e}')
        if not args.skip_generic:
            t0 = time.perf_counter()
            ref, _r, _b = report(path, baseline=False, generic=True)
            t_gen = time.perf_counter() - t0
            rel = abs(ref['energy'] - fast['energy']) / abs(ref['energy'])
            out.update(generic_msgs_per_s=n / t_gen, bulk_vs_generic_rel=rel)
            print(f'energy_report, generic:    {t_gen:7.3f} s  {n / t_gen:12,.0f} msgs/s '
                  f'(goal >= 50,000)   E = {ref["energy"]:.6f} J')
            print(f'bulk vs generic energy: relative difference {rel:.2e} (must be <= 1e-9): '
                  f'{"OK" if rel <= 1e-9 else "FAIL"}')
        if args.keep:
            print(f'bag kept at {path}')
        if args.json:
            import json
            print(json.dumps(out))
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == '__main__':
    main()
