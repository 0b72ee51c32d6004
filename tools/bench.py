#!/usr/bin/env python3
"""`make bench`: run every benchmark script and print their figures.

Benchmarks are scripts, never timed tests: the machines are shared and noisy, so each
script reports medians and percentiles over repeated runs. Scripts found in
src/*/bench/bench_*.py and tools/bench_graph.py are run one after the other (never in
parallel, so they do not disturb each other) with `--json`; their JSON is collected in
out/bench.json and summarised here.

    make bench                       # everything
    make bench BENCH_ARGS="--only sim,graph"
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
import time

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))


def scripts():
    found = sorted(glob.glob(os.path.join(ROOT, 'src', '*', 'bench', 'bench_*.py')))
    graph = os.path.join(ROOT, 'tools', 'bench_graph.py')
    if os.path.isfile(graph):
        found.append(graph)
    return found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--only', default='', help='comma-separated substrings of script names')
    ap.add_argument('--out', default=os.path.join(ROOT, 'out', 'bench.json'))
    args = ap.parse_args(argv)
    only = [s for s in args.only.split(',') if s]
    results, failed = {}, []
    for path in scripts():
        name = os.path.splitext(os.path.basename(path))[0]
        if only and not any(o in name for o in only):
            continue
        print(f'== {name} ==', flush=True)
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, path, '--json'], capture_output=True, text=True)
        took = time.monotonic() - t0
        if proc.returncode != 0:
            failed.append(name)
            print(proc.stdout[-2000:])
            print(proc.stderr[-2000:], file=sys.stderr)
            continue
        text = proc.stdout.strip()
        # a script may print its human-readable lines first: the JSON (one line or
        # indented) starts at the last line that begins with '{' and runs to the end
        i = text.rfind('\n{')
        start = i + 1 if i >= 0 else (0 if text.startswith('{') else -1)
        try:
            data = json.loads(text[start:]) if start >= 0 else {'output': text}
        except ValueError:
            data = {'output': text}
        results[name] = data
        for k, v in data.items():
            print(f'  {k}: {v}')
        print(f'  ({took:.1f} s)', flush=True)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, 'w') as fh:
        json.dump(results, fh, indent=2)
    print(f'figures in {args.out}')
    if failed:
        print(f'FAILED: {failed}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
