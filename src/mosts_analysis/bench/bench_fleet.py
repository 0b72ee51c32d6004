#!/usr/bin/env python3
"""
Speed-up of the fleet account over the machine's cores (not a test: prints figures).

Makes ``--bags`` bags (default 100) of the paper mission from the sim: ``--distinct``
batch runs with their losses on (default 4; each its own current-sensor noise seed)
written as bags (mosts_analysis.bag_from_batch) and copied until there are enough. Then
times mosts_analysis.fleet.run_fleet over all of them, in this process (one core) and in
a process pool of ``--jobs`` workers (default 2), ``--runs`` times each (default 3,
alternating, so a load that comes and goes on a shared machine hits both), and reports
the median, min and max of each, the speed-up (median one core / median pool), and
whether both gave the same rows. ``--dask``: also a dask.distributed LocalCluster of
``--jobs`` worker processes (cluster start not timed).

    python src/mosts_analysis/bench/bench_fleet.py [--bags 100] [--runs 3] [--jobs 2]
                                                  [--dask] [--json] [--keep]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import statistics
import tempfile
import time


def _same(a, b) -> bool:
    if len(a) != len(b):
        return False
    for ra, rb in zip(a, b):
        for k, x in ra.items():
            y = rb[k]
            if isinstance(x, float) and math.isnan(x):
                if not (isinstance(y, float) and math.isnan(y)):
                    return False
            elif x != y:
                return False
    return True


def _make_bags(root, n, distinct, jobs):
    from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415
    os.makedirs(root, exist_ok=True)
    srcs = [os.path.join(root, f'src{k}') for k in range(distinct)]
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as ex:
        list(ex.map(_sim_bag, srcs, range(distinct)))
    bags = []
    for k in range(n):
        dst = os.path.join(root, 'fleet', f'day{k // 25:02d}', f'run{k:03d}')
        shutil.copytree(srcs[k % distinct], dst)
        bags.append(dst)
    return os.path.join(root, 'fleet'), bags


def _sim_bag(path, seed):
    from mosts_analysis.bag_from_batch import bag_from_batch  # noqa: PLC0415
    from scvt_core.plant import PlantOptions  # noqa: PLC0415
    bag_from_batch(path, options=PlantOptions(losses=True, current_noise=0.02, seed=seed))


def _stats(ts):
    return {'median': statistics.median(ts), 'min': min(ts), 'max': max(ts), 'runs': ts}


def main():
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--bags', type=int, default=100)
    ap.add_argument('--distinct', type=int, default=4, help='distinct sim runs among them')
    ap.add_argument('--runs', type=int, default=3)
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--dask', action='store_true', help='also time a Dask LocalCluster')
    ap.add_argument('--keep', action='store_true', help='keep the bags')
    ap.add_argument('--json', action='store_true',
                    help='end with one JSON line of the figures (tools/bench.py reads it)')
    args = ap.parse_args()
    from mosts_analysis.fleet import run_fleet  # noqa: PLC0415
    from scvt_core.params import load_parameters  # noqa: PLC0415
    tmp = tempfile.mkdtemp(prefix='mosts-fleet-')
    out = {'bags': args.bags, 'jobs': args.jobs, 'cpus': os.cpu_count()}
    try:
        t0 = time.perf_counter()
        root, _bags = _make_bags(tmp, args.bags, min(args.distinct, args.bags), args.jobs)
        out['make_s'] = time.perf_counter() - t0
        print(f'{args.bags} bags of the paper mission ({args.distinct} distinct sim runs) '
              f'made in {out["make_s"]:.1f} s under {root}')
        params = load_parameters()
        run_fleet([root], params, jobs=1)           # warm: imports, type compilation
        one, pool, rows, cpu = [], [], {}, {1: [], args.jobs: []}
        for k in range(args.runs):
            for jobs, ts in ((1, one), (args.jobs, pool)):
                c0 = time.process_time()
                k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                res = run_fleet([root], params, jobs=jobs)
                ts.append(time.perf_counter() - t0)
                k1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpu[jobs].append(time.process_time() - c0 + (k1.ru_utime - k0.ru_utime)
                                 + (k1.ru_stime - k0.ru_stime))
                rows.setdefault(jobs, res.rows)
                print(f'  run {k + 1}: jobs {jobs}: {ts[-1]:7.2f} s wall, '
                      f'{cpu[jobs][-1]:6.2f} s CPU ({ts[-1] / args.bags * 1e3:.0f} ms per '
                      f'bag)', flush=True)
        same = _same(rows[1], rows[args.jobs])
        s1, s2 = _stats(one), _stats(pool)
        speedup = s1['median'] / s2['median']
        # the CPU the pool spends against the one process (its overhead: start-up, the
        # rows sent back): the speed-up the pool reaches on free cores is at most
        # jobs / this; the wall-clock speed-up above is what this machine gave
        overhead = statistics.median(cpu[args.jobs]) / statistics.median(cpu[1])
        out.update(cpu_one_core_s=cpu[1], cpu_pool_s=cpu[args.jobs], cpu_overhead=overhead,
                   speedup_free_cores_bound=args.jobs / overhead)
        out.update(one_core_s=s1, pool_s=s2, speedup=speedup,
                   speedup_best=s1['min'] / s2['min'], same_rows=same,
                   missions=sum(r['status'] == 'ok' for r in rows[1]),
                   load_average=os.getloadavg())
        print(f'one core (in process): median {s1["median"]:.2f} s (min {s1["min"]:.2f}, '
              f'max {s1["max"]:.2f})')
        print(f'{args.jobs} processes:         median {s2["median"]:.2f} s (min '
              f'{s2["min"]:.2f}, max {s2["max"]:.2f})')
        print(f'speed-up {speedup:.2f}x (of medians; of the best runs '
              f'{out["speedup_best"]:.2f}x; goal >= 1.6x on 2 cores); same rows: {same}; '
              f'load average {", ".join(f"{x:.2f}" for x in out["load_average"])}')
        print(f"CPU: pool {overhead:.3f}x the one process's (median): on {args.jobs} free "
              f'cores at most {out["speedup_free_cores_bound"]:.2f}x')
        if args.dask:
            from distributed import LocalCluster  # noqa: PLC0415
            with LocalCluster(n_workers=args.jobs, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                addr = cluster.scheduler_address
                run_fleet([root], params, scheduler=addr)          # workers warm
                dts = []
                for _ in range(args.runs):
                    t0 = time.perf_counter()
                    res = run_fleet([root], params, scheduler=addr)
                    dts.append(time.perf_counter() - t0)
            sd = _stats(dts)
            out.update(dask_s=sd, dask_speedup=s1['median'] / sd['median'],
                       dask_same_rows=_same(rows[1], res.rows))
            print(f'Dask LocalCluster, {args.jobs} workers: median {sd["median"]:.2f} s, '
                  f'speed-up {out["dask_speedup"]:.2f}x; same rows: {out["dask_same_rows"]}')
        if args.keep:
            print(f'bags kept under {root}')
        if args.json:
            print(json.dumps(out))
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == '__main__':
    main()
