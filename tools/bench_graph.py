#!/usr/bin/env python3
"""Graph-level benchmark: the paper mission through the whole graph (six processes).

Prints (and with --json emits) from the recorded bag:
- the shift loop's achieved period (ShiftControllerStatus.loop_period): median, p99, and
  the share of periods within 1.1 ms, with the full graph running;
- sensor-to-command latency across processes, in two legs the nodes measure themselves
  and report per /diagnostics period (1 s): the age of the newest scvt/state at each
  shift-controller decision (state stamp -> decision stamp), and the age of each shift
  command when the plant takes it (decision stamp -> plant clock); over the periods of
  the mission (from the first to the last running mission/state): the median of the
  periods' medians, the median and the worst of their p99s;
- the same seen from the recorder: for each shift command, its receive time minus the
  receive time of the newest ScvtState the recorder had before it (one process, one clock;
  it adds the recorder's own scheduling, so an upper bound);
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


def _f(text) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float('nan')


# The profiles make bench runs. default: as the tests and make demo run the graph (control
# path at nice -10, the plant integrating 5 steps per 5 ms timer tick). realtime: as one
# would run it on the robot: the control path SCHED_FIFO 50 (ros2_control's default
# priority for its loop) and the plant ticking every 1 ms step, so each state goes out
# when it is due instead of in bursts of five. Without the privilege the FIFO request is
# refused and noted in the node logs; the figures then say so by themselves. On a slowed
# machine the FIFO processes can starve the rest (a run lost its planner for 2 s).
# The shift controller's trigger 'state' (--trigger state) is not in the profile (two
# runs only). executor: the single-threaded nodes' executor (GraphOptions; None: each
# node's own, the EventsExecutor for plant, controller and recorder, which costs less CPU
# where the control path competes for it); with the control path SCHED_FIFO the
# SingleThreadedExecutor timed better (2 alternated runs each: loop p99 1.10-1.12 against
# 1.15-1.23 ms, command age p99 0.48-0.62 against 0.86-1.06 ms).
PROFILES = {'default': dict(control_nice=None, control_rt=0, plant_tick=None, trigger=None,
                            executor=None),
            'realtime': dict(control_nice=None, control_rt=50, plant_tick=0.001,
                             trigger=None, executor='single')}


def measure(control_nice=None, control_rt=0, plant_tick=None, trigger=None,
            executor=None) -> dict:
    from e2e_support import run_mission
    d = tempfile.mkdtemp(prefix='mosts-bench-graph-')
    t0 = time.monotonic()
    # wall clock (no /clock) so receive times and loop periods are real time
    r = run_mission(d, hardware='sim', use_sim_time=False, timeout=150.0,
                    control_nice=control_nice, control_rt_priority=control_rt,
                    executor=executor,
                    extra_params={**({} if plant_tick is None else
                                     {'plant': {'tick_period': plant_tick}}),
                                  **({} if trigger is None else
                                     {'shift_controller': {'trigger': trigger}})})
    wall = time.monotonic() - t0
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    periods, states, cmds = [], [], []
    from scvt_msgs.msg import MissionState
    running_types = (MissionState.SEGMENT_STRAIGHT, MissionState.SEGMENT_SWITCH_TO_PIVOT,
                     MissionState.SEGMENT_PIVOT, MissionState.SEGMENT_SWITCH_TO_DRIVE)
    legs = {}                   # diagnostics key -> [(receive time, value)]
    running = []                # receive times of mission/state while a segment runs
    with AnyReader([Path(r.bag)]) as reader:
        conns = [c for c in reader.connections if c.topic in
                 ('/shift_controller/status', '/scvt/state', '/scvt/shift_command',
                  '/diagnostics', '/mission/state')]
        for c, t, raw in reader.messages(connections=conns):
            if c.topic == '/diagnostics':
                for st in reader.deserialize(raw, c.msgtype).status:
                    for kv in st.values:
                        if kv.key.startswith(('state_age_', 'command_age_')):
                            legs.setdefault(kv.key, []).append((t * 1e-9, _f(kv.value)))
            elif c.topic == '/mission/state':
                if reader.deserialize(raw, c.msgtype).segment_type in running_types:
                    running.append(t * 1e-9)
            elif c.topic == '/shift_controller/status':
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
        **_legs(legs, running),
        'recorder_state_to_command_median_ms': float(np.median(lat) * 1e3),
        'recorder_state_to_command_p99_ms': float(np.percentile(lat, 99) * 1e3),
        'mission_elapsed_s': float(r.outcome.elapsed) if r.outcome else None,
        'graph_wall_s': wall,
        'energy_report_s': float(r.report.get('elapsed_s', float('nan'))),
    }
    out['profile'] = dict(control_nice=control_nice, control_rt_priority=control_rt,
                          plant_tick_period=plant_tick, controller_trigger=trigger,
                          executor=executor)
    return out


def _legs(legs: dict, running: list) -> dict:
    """The two latency legs over the diagnostics periods that end inside the mission."""
    t0, t1 = (min(running), max(running)) if running else (np.inf, -np.inf)

    def within(key):
        v = np.asarray([x for t, x in legs.get(key, []) if t0 < t <= t1 and np.isfinite(x)])
        return v if v.size else np.asarray([np.nan])
    out = {}
    for leg, name in (('state_age', 'state_age_at_decision'),
                      ('command_age', 'command_age_at_plant')):
        p99 = within(f'{leg}_p99_ms')
        out[f'{name}_median_ms'] = float(np.median(within(f'{leg}_median_ms')))
        out[f'{name}_p99_ms'] = float(np.median(p99))
        out[f'{name}_worst_p99_ms'] = float(np.max(p99))
        out[f'{name}_periods'] = int(np.isfinite(p99).sum())
    out['state_to_plant_p99_sum_ms'] = (out['state_age_at_decision_p99_ms']
                                        + out['command_age_at_plant_p99_ms'])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--json', action='store_true')
    ap.add_argument('--profile', choices=[*PROFILES, 'both'], default='both',
                    help='default, realtime or both (default)')
    ap.add_argument('--control-nice', type=int, default=None,
                    help='one custom run: nice value of the control path (GraphOptions: -10)')
    ap.add_argument('--control-rt', type=int, default=None, metavar='PRIORITY',
                    help='one custom run: SCHED_FIFO priority of the control path (1..99)')
    ap.add_argument('--plant-tick', type=float, default=None, metavar='SECONDS',
                    help="one custom run: the plant's timer period (config/plant.yaml: 5 ms)")
    ap.add_argument('--trigger', choices=('timer', 'state'), default=None,
                    help="one custom run: the shift controller's trigger")
    ap.add_argument('--executor', choices=('single', 'events'), default=None,
                    help='one custom run: executor of the single-threaded nodes')
    args = ap.parse_args(argv)
    if any(v is not None for v in (args.control_nice, args.control_rt, args.plant_tick,
                                   args.trigger, args.executor)):
        runs = {'custom': dict(control_nice=args.control_nice, control_rt=args.control_rt or 0,
                               plant_tick=args.plant_tick, trigger=args.trigger,
                               executor=args.executor)}
    else:
        runs = PROFILES if args.profile == 'both' else {args.profile: PROFILES[args.profile]}
    results = {name: measure(**kw) for name, kw in runs.items()}
    if args.json:
        print(json.dumps(results))
    else:
        for name, out in results.items():
            print(f'== {name} ==')
            for k, v in out.items():
                print(f'{k}: {v}')
    return 0 if all(o['mission_success'] for o in results.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
