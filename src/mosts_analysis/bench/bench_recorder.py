#!/usr/bin/env python3
"""
Measure the recorder node's CPU on the graph's recorded topics at their contract rates.

Not a test: prints figures.

Starts the recorder (``ros2 run mosts_analysis recorder`` as a process, MCAP + zstd) and
``contract_stream.py`` (every recorded topic at its contract rate: 250 Hz scvt/state,
motor/state, shift_command, controller status; 100 Hz shift_reference; 50 Hz odom,
joint_states, /tf, pivot_switch/state; ...) in a domain of their own, and reads the
recorder's CPU time (/proc/<pid>/stat, user + system) over the stream, as the
percentage of one core; then checks that the bag holds every published message.

    python src/mosts_analysis/bench/bench_recorder.py [--seconds 20] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far [s]."""
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--keep', action='store_true', help='keep the bag')
    ap.add_argument('--json', action='store_true', help='end with one JSON line of the figures')
    args = ap.parse_args()
    from mosts_testing import NodeProcess, free_domain_id, ros_env
    from mosts_analysis.bag.storage import open_bag

    tmp = tempfile.mkdtemp(prefix='mosts-bench-rec-')
    bag = os.path.join(tmp, 'bag')
    did = free_domain_id()
    rec = NodeProcess('mosts_analysis', 'recorder',
                      ['--ros-args', '-r', '__node:=recorder', '-p', f'output:={bag}'],
                      domain_id=did, log_dir=tmp)
    try:
        if not rec.wait_for_output('recording to', timeout=60):
            print(rec.output(), file=sys.stderr)
            return 1
        idle0, t_idle = cpu_seconds(rec.pid), time.monotonic()
        stream = subprocess.Popen(
            [sys.executable, os.path.join(HERE, 'contract_stream.py'), '--seconds',
             str(args.seconds), '--wait-subscribers', '60', '--json'],
            stdout=subprocess.PIPE, text=True, env=ros_env(did))
        line = stream.stdout.readline()
        c0, t0 = cpu_seconds(rec.pid), time.monotonic()
        idle = (c0 - idle0) / max(t0 - t_idle, 1e-9)
        assert line.strip() == 'streaming', line
        doc = json.loads(stream.stdout.readline())
        c1, t1 = cpu_seconds(rec.pid), time.monotonic()
        stream.wait(30)
        rc = rec.stop()
        published = doc['published']
        b = open_bag(bag)
        got = {n: b.topics[n].count if n in b.topics else 0 for n in published}
        # (the bag's /diagnostics also holds the recorder's own)
        lost = {n: published[n] - got[n] for n in published if got[n] < published[n]}
        rate = sum(published.values()) / doc['seconds']
        cpu = 100.0 * (c1 - c0) / (t1 - t0)
        print(f'recorder: {cpu:.1f} % of one core over {t1 - t0:.1f} s of the contract '
              f'stream ({rate:.0f} messages/s on {len(published)} topics); before the '
              f'stream (discovery, diagnostics): {100.0 * idle:.1f} %')
        for n in sorted(published):
            print(f'  {n:<28} published {published[n]:6d}, in the bag {got[n]:6d}')
        for n, why in sorted(doc['skipped'].items()):
            print(f'  {n:<28} not published here: {why}')
        print(f'exit code {rc}; ' + ('every published message recorded' if not lost
                                     else f'LOST: {lost}'))
        if args.json:
            print(json.dumps({'cpu_percent': cpu, 'idle_cpu_percent': 100.0 * idle,
                              'messages_per_s': rate, 'lost': lost,
                              'seconds': t1 - t0}))
        return 0 if not lost and rc == 0 else 1
    finally:
        rec.stop()
        if args.keep:
            print(f'bag kept at {bag}')
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
