"""What the process-level tests share: the graph started as ``ros2 launch`` starts it,
a mission sent and followed, the processes stopped, the bag read and accounted.

The graph comes from :mod:`mosts_bringup.launcher` (the launch file's own graph
description), the mission goes through :class:`mosts_bringup.nodes.mission_client.Runner`
as ``make demo`` sends it, the bag is read with rosbags (a reader independent of the
analysis) and accounted by the ``energy_report`` executable, as a user runs it. Every
run has its own ROS_DOMAIN_ID (the launcher picks a free one) and its own temporary
folder, removed afterwards unless a test of the run failed (then its path is printed:
the logs and the bag are there).
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field

from mosts_bringup import process as bringup_process
from mosts_bringup.launcher import Graph, GraphOptions
from mosts_bringup.process import NodeProcess, executable_path, workspace_root
import pytest

ROOT = workspace_root()
PAPER_MISSION = os.path.join(ROOT, 'config', 'missions', 'paper.yaml')
# how long a whole graph may take to come up on a loaded 2-core machine (six Python
# processes importing rclpy, then discovery) [s]
STARTUP = 120.0
# how long every process may take to end after SIGINT (a node still running 5 s after
# the signal dumps its stacks and exits 1 by itself) [s]
EXIT_TIMEOUT = 20.0


# -- the mission's plan ------------------------------------------------------------------
@dataclass(frozen=True)
class PlanEnd:
    pose: tuple         # (x, y, yaw) at the plan's end [m, m, rad]
    length: float       # path length [m]
    duration: float     # [s]
    labels: tuple       # the segments' labels


def plan_end(mission: str = PAPER_MISSION) -> PlanEnd:
    """Where the mission ends by its plan (scvt_core.planning, the planner's own core)."""
    from scvt_core.params import load_parameters
    from scvt_core.planning import plan_mission
    plan = plan_mission(mission, load_parameters(), predict=False)
    end = plan.sample(plan.duration, prediction=False)
    return PlanEnd((float(end.x), float(end.y), float(end.yaw)), float(plan.total_distance),
                   float(plan.duration), tuple(s.label for s in plan.segments))


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def yaw_of(q) -> float:
    """Yaw of a geometry_msgs Quaternion (planar: x = y = 0)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def stamp_of(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


# -- domain and folders --------------------------------------------------------------------
@contextlib.contextmanager
def ros_domain(domain_id: int):
    """ROS_DOMAIN_ID of this process (for rclpy contexts made inside), restored after."""
    old = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = old


def release_domain(domain_id: int) -> None:
    """Give the graph's ROS_DOMAIN_ID back: free_domain_id's lock file holds this
    process's pid, which would keep it taken until the test process ends."""
    path = os.path.join(bringup_process._DOMAIN_FILE_DIR, f'{domain_id}.lock')
    with contextlib.suppress(OSError, ValueError):
        with open(path) as fh:
            held = int(fh.read().strip() or 0)
        if held == os.getpid():
            os.unlink(path)


def new_folder(kind: str) -> str:
    return tempfile.mkdtemp(prefix=f'mosts-{kind}-')


# failed test reports so far in this pytest process (test/conftest.py counts them)
FAILURES = [0]


def failures() -> int:
    return FAILURES[0]


def remove_unless_failed(folder: str, request, failed_before: int) -> None:
    """Remove a run's folder, or keep it (and say where) when a test using it failed."""
    if failures() > failed_before:
        print(f'\n[e2e] kept {folder} (logs, bag) for the failed test(s)')
    else:
        shutil.rmtree(folder, ignore_errors=True)


# -- processes -----------------------------------------------------------------------------
def signal_all(procs: dict, sig: int = signal.SIGINT) -> None:
    """``sig`` to every process at once, as launch sends SIGINT on Ctrl-C."""
    for p in procs.values():
        p.signal(sig)


def wait_exits(procs: dict, timeout: float = EXIT_TIMEOUT) -> dict:
    """Each process's exit code once it has ended (NodeProcess.stop escalates, with
    SIGUSR1 for a stack dump, for one still running after ``timeout``)."""
    deadline = time.monotonic() + timeout
    for p in procs.values():
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.proc.wait(max(0.0, deadline - time.monotonic()))
    return {n: p.stop(5.0) for n, p in procs.items()}


def interrupt_all(procs: dict, timeout: float = EXIT_TIMEOUT) -> dict:
    """SIGINT to every process at once, then each one's exit code."""
    signal_all(procs)
    return wait_exits(procs, timeout)


def restart(graph: Graph, name: str, retired: list) -> NodeProcess:
    """A new process of node ``name`` with the argv the launcher gave the first (its
    parameter files and overrides); the old one goes to ``retired`` (its log stays)."""
    old = graph.procs[name]
    k = 1 + sum(1 for p in retired if p.name.split('#')[0] == name)
    new = NodeProcess(old.package, old.executable, old.proc.args[1:],
                      domain_id=graph.domain_id, log_dir=graph.log_dir, name=f'{name}#{k}')
    retired.append(old)
    graph.procs[name] = new
    return new


def logs_of(procs, tail: int = 3000) -> str:
    return '\n'.join(f'===== {p.name} ({p.log_path}) =====\n{p.output()[-tail:]}'
                     for p in procs)


def tracebacks(procs) -> list:
    """Names of the processes whose log holds a Python traceback (a bug, whatever the
    exit code)."""
    return [p.name for p in procs if 'Traceback (most recent call last)' in p.output()]


# -- the bag and its account -------------------------------------------------------------------
class BagView:
    """A closed bag read with rosbags: message counts per topic and, for the topics
    asked for, the decoded messages in log-time order. Raises if the bag cannot be read
    (e.g. never closed)."""

    def __init__(self, path: str, decode: tuple = ()):
        from pathlib import Path

        from rosbags.highlevel import AnyReader
        self.path = path
        self.counts: dict = {}
        self.messages: dict = {t: [] for t in decode}
        with AnyReader([Path(path)]) as reader:       # definitions embedded in the bag
            for conn in reader.connections:
                self.counts[conn.topic] = self.counts.get(conn.topic, 0) + conn.msgcount
            conns = [c for c in reader.connections if c.topic in self.messages]
            # (no connections given, rosbags yields every message)
            for conn, t_ns, raw in reader.messages(connections=conns) if conns else ():
                self.messages[conn.topic].append((t_ns, reader.deserialize(raw, conn.msgtype)))

    def last(self, topic: str):
        msgs = self.messages.get(topic) or []
        return msgs[-1][1] if msgs else None


def energy_report(bag: str, out_dir: str, figures: bool = True) -> tuple:
    """The energy_report executable on ``bag``: (account as JSON dict, figures folder or
    '', the report's text). Fails the test when it does not exit 0."""
    js = os.path.join(out_dir, 'report.json')
    fig_dir = os.path.join(out_dir, 'figures') if figures else ''
    proc = subprocess.run([executable_path('mosts_analysis', 'energy_report'), bag,
                           '--json', js] + (['--figures', fig_dir] if figures else []),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (f'energy_report exited {proc.returncode}:\n'
                                  f'{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}')
    with open(js, encoding='utf-8') as fh:
        return json.load(fh), fig_dir, proc.stdout


def uncovered_segments(report: dict, min_coverage: float = 0.95) -> list:
    """Mission segments the bag's motor/state does not cover (samples over less than
    ``min_coverage`` of the segment's span): a recording that started late loses the
    start of the energy account."""
    bad = []
    for s in report.get('segments', []):
        span = s['t_end'] - s['t_start']
        if s['index'] < 0 or s['type'] in ('idle', 'done', 'aborted') or span <= 0.0:
            continue
        if s['duration'] < min_coverage * span:
            bad.append((s['label'], round(s['duration'], 3), round(span, 3)))
    return bad


# -- one mission through the whole graph ---------------------------------------------------
@dataclass
class MissionRun:
    """What a mission through the graph left: the client's outcome, the exit codes, the
    logs, the bag (read), its energy account and figures."""
    hardware: str
    folder: str
    bag: str
    domain_id: int = -1
    outcome: object = None              # mission_client.Outcome
    codes: dict = field(default_factory=dict)
    tracebacks: list = field(default_factory=list)
    logs: str = ''
    view: BagView | None = None
    report: dict = field(default_factory=dict)
    report_text: str = ''
    figures: str = ''
    wall: dict = field(default_factory=dict)   # wall time of each phase [s]

    def final_pose(self):
        """(x, y, yaw) of the last odometry in the bag."""
        odom = self.view.last('/odom')
        assert odom is not None, 'no odometry in the bag'
        p = odom.pose.pose.position
        return float(p.x), float(p.y), yaw_of(odom.pose.pose.orientation)

    def mission_rows(self) -> list:
        return self.report.get('missions', [])


def run_mission(hardware: str, *, use_sim_time: bool, real_time_factor: float = 1.0,
                mission: str = PAPER_MISSION, timeout: float = 240.0,
                extra_params: dict | None = None) -> MissionRun:
    """The whole graph as processes (recorded), one mission sent when the recorder
    records, followed to its end (or ``timeout`` s, or a process dying), every process
    stopped with SIGINT, then the bag read and accounted. A graph that does not come up
    fails here; how the mission went is for the tests to judge."""
    folder = new_folder(f'e2e-{hardware}')
    bag = os.path.join(folder, 'bag')
    graph = Graph(GraphOptions(hardware=hardware, use_sim_time=use_sim_time,
                               real_time_factor=real_time_factor, record=True, bag=bag,
                               log_dir=os.path.join(folder, 'logs'),
                               extra_params=extra_params or {}))
    run = MissionRun(hardware, folder, bag, graph.domain_id)
    t0 = time.monotonic()
    runner = None
    try:
        with ros_domain(graph.domain_id):
            # rclpy is imported by the client module: after the domain is set (as demo.py)
            from mosts_bringup.nodes.mission_client import RECORDED_BEFORE_START, Runner
            graph.start()
            runner = Runner()
            missing = runner.wait_graph(STARTUP, recorded=RECORDED_BEFORE_START)
            assert missing is None, f'the graph did not come up: missing {missing}\n' \
                + graph.logs()
            run.wall['startup'] = time.monotonic() - t0
            assert runner.send(mission_file=mission), \
                f'mission not accepted: {runner.outcome.message}\n' + graph.logs()
            t1 = time.monotonic()
            while not runner.done() and time.monotonic() - t1 < timeout \
                    and not graph.dead():
                runner.spin(0.1)
            run.outcome = runner.result()
            run.wall['mission'] = time.monotonic() - t1
    finally:
        if runner is not None:
            runner.close()
        t2 = time.monotonic()
        run.codes = graph.stop(EXIT_TIMEOUT)
        run.wall['stop'] = time.monotonic() - t2
        procs = list(graph.procs.values())
        run.tracebacks = tracebacks(procs)
        run.logs = logs_of(procs)
        release_domain(graph.domain_id)
    t3 = time.monotonic()
    run.view = BagView(bag, decode=('/odom', '/mission/state'))
    run.report, run.figures, run.report_text = energy_report(bag, folder)
    run.wall['report'] = time.monotonic() - t3
    run.wall['total'] = time.monotonic() - t0
    print(f'\n[e2e] {hardware} run in {folder}: ' + ', '.join(
        f'{k} {v:.1f} s' for k, v in run.wall.items()))
    return run


# -- the test's own subscriber -------------------------------------------------------------------
def mission_fixture(hardware: str, use_sim_time: bool, name: str):
    """
    Return a module fixture ``name``: one recorded paper mission (:func:`run_mission`).

    Its folder is removed after the module, or kept when a test that used it failed.
    """
    @pytest.fixture(scope='module', name=name)
    def _run(request):
        failed = failures()
        run = run_mission(hardware, use_sim_time=use_sim_time)
        yield run
        remove_unless_failed(run.folder, request, failed)
    return _run


class Watcher:
    """Subscribes in this process, on its own rclpy context and thread, and keeps every
    message with its arrival time (system clock, as the graph's stamps without sim
    time): ``self.got[topic]`` is a list of (arrival, msg). Queues are deep, so a test
    process that falls behind on a loaded machine loses nothing (DDS keeps receiving
    meanwhile)."""

    def __init__(self, domain_id: int, topics: dict, name: str = 'e2e_watcher'):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.got: dict = {}
        for topic, (cls, qos) in topics.items():
            store = self.got.setdefault(topic, [])
            self.node.create_subscription(
                cls, topic, lambda m, s=store: s.append((time.time(), m)), qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - the context is going away
                if self._stop:
                    return
                raise

    def since(self, topic: str, t: float) -> list:
        """Messages on ``topic`` that arrived after ``t`` (system clock)."""
        msgs = self.got[topic]
        k = len(msgs)
        while k > 0 and msgs[k - 1][0] > t:
            k -= 1
        return msgs[k:]

    def close(self):
        self._stop = True
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)
