"""Shared pieces of the end-to-end tests: run a mission through the graph, read the bag."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))

from mosts_bringup.launcher import Graph, GraphOptions
from mosts_bringup.process import executable_path
from scvt_core.planning.mission import PivotSegment, StraightSegment, load_mission

PAPER_MISSION = os.path.join(ROOT, 'config', 'missions', 'paper.yaml')


def uncovered_segments(report: dict, min_coverage: float = 0.95) -> list:
    """Mission segments the bag's motor/state does not cover (samples over less than
    ``min_coverage`` of the segment's span): a recorder that started late loses the
    start of the energy account. Before the mission, idle and the closing segment are
    not counted."""
    bad = []
    for s in report.get('segments', []):
        span = s['t_end'] - s['t_start']
        if s['index'] < 0 or s['type'] in ('idle', 'done', 'aborted') or span <= 0.0:
            continue
        if s['duration'] < min_coverage * span:
            bad.append((s['label'], round(s['duration'], 3), round(span, 3)))
    return bad


def expected_pose(mission_path: str):
    """Final (x, y, yaw) and path length of a mission, from its geometry alone."""
    m = load_mission(mission_path)
    x = y = yaw = 0.0
    length = 0.0
    for seg in m.segments:
        if isinstance(seg, StraightSegment):
            d = -seg.distance if getattr(seg, 'reverse', False) else seg.distance
            x += d * math.cos(yaw)
            y += d * math.sin(yaw)
            length += seg.distance
        elif isinstance(seg, PivotSegment):
            yaw += seg.angle              # signed, + = counter-clockwise
    return x, y, math.atan2(math.sin(yaw), math.cos(yaw)), length


@dataclass
class RunResult:
    outcome: object
    bag: str
    report: dict
    codes: dict
    logs: str
    wall_time: float
    extra: dict = field(default_factory=dict)


def energy_report(bag: str, out_dir: str) -> dict:
    js = os.path.join(out_dir, 'report.json')
    proc = subprocess.run([executable_path('scvt_control', 'energy_report'), bag,
                           '--json', js, '--plots', os.path.join(out_dir, 'figures')],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f'energy_report failed:\n{proc.stdout}\n{proc.stderr}'
    with open(js) as fh:
        return json.load(fh)


def run_mission(tmp_dir: str, hardware: str = 'sim', mission: str = PAPER_MISSION,
                extra_params: dict | None = None, during=None, timeout: float = 120.0,
                use_sim_time: bool | None = None, executor: str | None = None) -> RunResult:
    """Whole graph as processes, one mission, recorded; `during(graph, runner)` is called
    every 0.1 s while the mission runs (fault injection) and may return True to stop."""
    if use_sim_time is None:        # simulation runs on the plant's /clock (as make demo)
        use_sim_time = hardware == 'sim'
    opts = GraphOptions(hardware=hardware, record=True, bag=os.path.join(tmp_dir, 'bag'),
                        use_sim_time=use_sim_time,
                        log_dir=os.path.join(tmp_dir, 'logs'), extra_params=extra_params or {},
                        executor=executor)
    graph = Graph(opts)
    os.environ['ROS_DOMAIN_ID'] = str(graph.domain_id)
    from mosts_bringup.nodes.mission_client import RECORDED_BEFORE_START, Runner
    t0 = time.monotonic()
    runner = None
    outcome = None
    extra = {}
    try:
        graph.start()
        runner = Runner()
        missing = runner.wait_graph(60.0, recorded=RECORDED_BEFORE_START)
        assert missing is None, f'graph did not come up: {missing}\n{graph.logs()}'
        assert runner.send(mission_file=mission), \
            f'mission refused ({runner.outcome.message})\n' + graph.logs()
        deadline = time.monotonic() + timeout
        while not runner.done() and time.monotonic() < deadline:
            if during is not None and during(graph, runner, extra):
                break
            time.sleep(0.1)
        outcome = runner.result()
    finally:
        if runner is not None:
            runner.close()
        logs = graph.logs()
        codes = graph.stop()
    report = energy_report(opts.bag, tmp_dir) if os.path.isdir(opts.bag) else {}
    return RunResult(outcome, opts.bag, report, codes, logs, time.monotonic() - t0, extra)
