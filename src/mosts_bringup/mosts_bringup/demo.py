#!/usr/bin/env python3
"""
`make demo`: the paper's reference mission through the real node graph, and its energy account.

The run is recorded and the energy account comes from the bag. Starts as separate
processes the recorder, the simulated plant (or the hardware driver), the shift
controller, the pivot sequencer and the variator planner; sends the mission; shows
progress (segment, distance, time, energy so far); stops every process cleanly (also on
Ctrl-C, which still leaves a readable bag); then runs the offline energy account on the
bag it just wrote and prints the paper-vs-ours table and the figures' paths.

    make demo                                   # paper mission, simulation
    make demo DEMO_ARGS="--mission config/missions/paper.yaml --rtf 1.0 --out out/demo"
    make demo DEMO_ARGS="--hardware hil"         # driver + MCU emulator over a pty
    make demo DEMO_ARGS="--hardware robot --port /dev/ttyACM0"
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from .launcher import Graph, GraphOptions, install_signal_handlers, ROOT
from .process import executable_path


def parse(argv):
    ap = argparse.ArgumentParser(description='Run a MOSTS mission through the node graph.')
    ap.add_argument('--mission', default=os.path.join(ROOT, 'config', 'missions', 'paper.yaml'))
    ap.add_argument('--rtf', type=float, default=1.0, help='real-time factor of the simulation')
    ap.add_argument('--out', default='', help='output folder (default out/demo-<time>)')
    ap.add_argument('--hardware', choices=['sim', 'hil', 'robot'], default='sim',
                    help='sim: simulated plant; hil: driver + MCU emulator; '
                         'robot: driver on --port')
    ap.add_argument('--port', default='', help='serial port of the robot (with --hardware robot)')
    ap.add_argument('--timeout', type=float, default=0.0,
                    help='give up after this many seconds of mission (default: 3x plan + 30 s)')
    return ap.parse_args(argv)


def bar(p, width=24):
    n = int(round(max(0.0, min(1.0, p)) * width))
    return '#' * n + '-' * (width - n)


def main(argv=None) -> int:
    args = parse(argv)
    if args.hardware == 'robot' and not args.port:
        print('demo: --hardware robot needs --port (e.g. /dev/ttyACM0)', file=sys.stderr)
        return 2
    if not os.path.isfile(args.mission):
        print(f'demo: mission file {args.mission} not found', file=sys.stderr)
        return 2
    out = os.path.abspath(args.out or os.path.join(ROOT, 'out',
                                                   time.strftime('demo-%Y%m%d-%H%M%S')))
    os.makedirs(out, exist_ok=True)
    bag = os.path.join(out, 'bag')
    # simulation: every node follows the plant's /clock, so a plant that falls behind
    # real time on a loaded machine slows the whole graph instead of desynchronising it
    use_sim_time = args.hardware == 'sim'
    opts = GraphOptions(hardware=args.hardware, port=args.port, real_time_factor=args.rtf,
                        use_sim_time=use_sim_time, record=True, bag=bag,
                        log_dir=os.path.join(out, 'logs'))
    graph = Graph(opts)
    print(f'[demo] output folder {out}  (ROS_DOMAIN_ID={graph.domain_id}, '
          f'logs in {graph.log_dir})')
    os.environ['ROS_DOMAIN_ID'] = str(graph.domain_id)
    # rclpy import after the domain is set
    from .nodes.mission_client import RECORDED_BEFORE_START, Runner

    interrupted = {'sig': None}
    install_signal_handlers(lambda s: interrupted.__setitem__('sig', s))
    runner = None
    rc = 0
    try:
        graph.start()
        print('[demo] started: ' + ', '.join(graph.procs))
        runner = Runner()
        missing = runner.wait_graph(60.0, recorded=RECORDED_BEFORE_START)
        if missing:
            print(f'[demo] the graph did not come up: missing {missing}', file=sys.stderr)
            print(graph.logs(), file=sys.stderr)
            return 1
        if not runner.send(mission_file=os.path.abspath(args.mission)):
            why = runner.outcome.message or 'see its log'
            print(f'[demo] the planner refused the mission ({why})', file=sys.stderr)
            print(graph.procs['variator_planner'].output()[-3000:], file=sys.stderr)
            return 1
        print(f'[demo] mission {os.path.basename(args.mission)} accepted')
        t0 = time.monotonic()
        limit = args.timeout or 300.0
        tty = sys.stdout.isatty()
        last_print = 0.0
        while not runner.done():
            if interrupted['sig'] is not None:
                print('\n[demo] interrupted: cancelling the mission (neutral, stop)')
                runner.cancel()
                deadline = time.monotonic() + 15
                while not runner.done() and time.monotonic() < deadline:
                    runner.spin(0.05)
                rc = 130
                break
            dead = graph.dead()
            if dead:
                print(f'\n[demo] process(es) exited early: {dead}', file=sys.stderr)
                rc = 1
                break
            if time.monotonic() - t0 > limit:
                print('\n[demo] mission timed out; cancelling', file=sys.stderr)
                runner.cancel()
                rc = 1
                break
            p = runner.node.progress
            now = time.monotonic()
            if tty or now - last_print > 2.0:
                line = (f'[demo] segment {p.segment_index + 1}/{max(p.segment_count, 1)} '
                        f'{p.segment_label:<18.18} [{bar(p.segment_progress)}] '
                        f't={p.elapsed:6.2f} s  d={p.distance:6.2f} m  E={p.energy:7.1f} J')
                print(('\r' + line) if tty else line, end='' if tty else '\n', flush=True)
                last_print = now
            runner.spin(0.1)
        outcome = runner.result()
        if tty:
            print()
        if outcome.finished:
            print(f'[demo] mission {"completed" if outcome.success else "ended"}: '
                  f'{outcome.message} '
                  f'(t={outcome.elapsed:.2f} s, d={outcome.distance:.2f} m, '
                  f'E={outcome.energy:.1f} J)')
            if not outcome.success and rc == 0:
                rc = 1
    finally:
        if runner is not None:
            runner.close()
        codes = graph.stop()
        bad = {n: c for n, c in codes.items() if c not in (0, None, -2, 130)}
        print('[demo] stopped: ' + ', '.join(f'{n}={c}' for n, c in codes.items()))
        if bad:
            print(f'[demo] unclean exits: {bad} (logs in {graph.log_dir})', file=sys.stderr)

    if not os.path.isdir(bag):
        print(f'[demo] no bag at {bag}', file=sys.stderr)
        return rc or 1
    print(f'[demo] bag {bag}; energy account from the bag:')
    figures = os.path.join(out, 'figures')
    report = subprocess.run([executable_path('mosts_analysis', 'energy_report'), bag,
                             '--plots', figures, '--json', os.path.join(out, 'report.json')])
    if report.returncode != 0:
        return rc or report.returncode
    if os.path.isdir(figures):
        for f in sorted(os.listdir(figures)):
            print(f'[demo] figure {os.path.join(figures, f)}')
    print(f'[demo] report {os.path.join(out, "report.json")}')
    return rc


if __name__ == '__main__':
    sys.exit(main())
