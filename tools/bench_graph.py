#!/usr/bin/env python3
"""Graph-level benchmark: the paper mission through the whole graph (six processes).

Prints (and with --json emits) from the recorded bag:
- the shift loop's achieved period (ShiftControllerStatus.loop_period): median, p99, and
  the share of periods within 1.1 ms, with the full graph running;
- sensor-to-command latency across processes: for each shift command, its receive time at
  the recorder minus the receive time of the newest ScvtState the recorder had before it
  (same process, same clock; an upper bound on state -> controller -> command);
- the offline energy account's wall time on that bag.
Speed is measured here, never in tests; the machine is shared and noisy.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..', 'test'))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--json', action='store_true')
    ap.add_argument('--control-nice', type=int, default=None,
                    help='nice value of the control path (default: GraphOptions, -10)')
    args = ap.parse_args(argv)
    from e2e_support import run_mission
    d = tempfile.mkdtemp(prefix='mosts-bench-graph-')
    t0 = time.monotonic()
    # wall clock (no /clock) so receive times and loop periods are real time
    r = run_mission(d, hardware='sim', use_sim_time=False, timeout=150.0,
                    control_nice=args.control_nice)
    wall = time.monotonic() - t0
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    periods, states, cmds = [], [], []
    with AnyReader([Path(r.bag)]) as reader:
        conns = [c for c in reader.connections if c.topic in
                 ('/shift_controller/status', '/scvt/state', '/scvt/shift_command')]
        for c, t, raw in reader.messages(connections=conns):
            if c.topic == '/shift_controller/status':
                m = reader.deserialize(raw, c.msgtype)
                if np.isfinite(m.loop_period):
                    periods.append(m.loop_period)
            elif c.topic == '/scvt/state':
                states.append(t * 1e-9)
            else:
                cmds.append(t * 1e-9)
    periods = np.asarray(periods)
    st, cm = np.asarray(states), np.asarray(cmds)
    idx = np.searchsorted(st, cm) - 1
    ok = idx >= 0
    lat = cm[ok] - st[idx[ok]]
    out = {
        'mission_success': bool(r.outcome and r.outcome.success),
        'shift_loop_period_median_ms': float(np.median(periods) * 1e3),
        'shift_loop_period_p99_ms': float(np.percentile(periods, 99) * 1e3),
        'shift_loop_share_within_1.1ms': float(np.mean(periods <= 1.1e-3)),
        'shift_loop_rate_hz': float(1.0 / np.mean(periods)),
        'state_to_command_latency_median_ms': float(np.median(lat) * 1e3),
        'state_to_command_latency_p99_ms': float(np.percentile(lat, 99) * 1e3),
        'mission_elapsed_s': float(r.outcome.elapsed) if r.outcome else None,
        'graph_wall_s': wall,
        'energy_report_s': float(r.report.get('elapsed_s', float('nan'))),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f'{k}: {v}')
    return 0 if out['mission_success'] else 1


if __name__ == '__main__':
    sys.exit(main())
