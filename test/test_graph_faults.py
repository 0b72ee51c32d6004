"""A process of the graph killed, and Ctrl-C during a mission: the others command the
safe state (shift HOLD, pivot switch OFF), say so, and the bag stays readable.

One graph for the module (mosts_bringup.launcher, simulated plant, the launch file's
default real-time clock, recorded), watched by a subscriber in this process that keeps
every message with its arrival time:

- the plant killed (SIGKILL) while the shift controller closes the loop on fresh
  states: the controller commands HOLD within 100 ms of the last state (by the stamps
  the controller puts on its commands: the state a command answers, or the time of a
  watchdog step) and reports STALE on its status and diagnostics; a new plant is
  started after;
- the shift controller killed while the plant applies its FORCE commands: the plant's
  own watchdog locks the variator (scvt/state variator_velocity exactly 0, for good)
  within the contract's SHIFT_COMMAND_TIMEOUT and generous slack, and says so on its
  diagnostics; a new controller is started after;
- Ctrl-C (SIGINT to every process at once, as launch does) while a mission drives: the
  goal ends ABORTED 'shutting down', the last shift command is HOLD and the last pivot
  command OFF, every process exits 0, the bag is closed and readable with the mission
  'aborted' (or 'open'). It ends the graph, so it runs last.

First, with every process up: the plant and the controller in processes of their own
keep real time, and the controller sees fresh states.

The plant starts with the variator off neutral (initial_variator_angle), so the
controller has work to do and the variator moves under FORCE (its velocity is not 0)
until the plant's watchdog holds it; the controller's neutral lock is off, so it keeps
regulating under FORCE at neutral.
"""
import os
import time

import pytest

from e2e_support import (BagView, PAPER_MISSION, STARTUP, Watcher, energy_report, failures,
                         logs_of, new_folder, release_domain, remove_unless_failed, restart,
                         ros_domain, signal_all, stamp_of, tracebacks, wait_exits)
from mosts_bringup.launcher import Graph, GraphOptions
from mosts_bringup.process import wait_until
from scvt_core.interfaces import SHIFT_COMMAND_TIMEOUT

HOLD_BOUND = 0.100              # the graph's target: HOLD within 100 ms of the last state [s]
# the plant's watchdog: the contract's timeout, and slack for the command's way and a
# loaded machine (a plant without a working watchdog never locks the variator) [s]
WATCHDOG_BOUND = SHIFT_COMMAND_TIMEOUT + 0.25
OBSERVE = 1.0                   # how long each fault is watched after the kill [s]
# the faults are injected while the controller commands FORCE: at neutral it would lock
# the variator (HOLD) and a kill would find the safe state already commanded
NO_NEUTRAL_LOCK = 0.0
SPLIT_WATCH = 3.0               # how long the split loop is watched [s]
# the achieved real-time factor and stale HOLDs over SPLIT_WATCH, bounds with room for a
# loaded machine (a plant that misreads its answers waits 0.1 s at a time: factor ~0.25,
# about 8 stale HOLDs a second)
SPLIT_MIN_FACTOR = 0.8
SPLIT_MAX_STALE_HOLDS = 6


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def _statuses(arrays, name):
    """(arrival, DiagnosticStatus) of the status called ``name`` in (arrival, array)."""
    return [(a, st) for a, arr in arrays for st in arr.status if st.name == name]


class Rig:
    """The graph, the watcher, and the processes killed so far (their logs)."""

    def __init__(self, folder):
        self.folder = folder
        self.bag = os.path.join(folder, 'bag')
        # compose=False: the faults kill the plant and the controller one at a time
        self.graph = Graph(GraphOptions(
            hardware='sim', use_sim_time=False, record=True, bag=self.bag, compose=False,
            log_dir=os.path.join(folder, 'logs'),
            extra_params={'plant': {'initial_variator_angle': 0.05, 'diagnostics_period': 0.2},
                          'shift_controller': {'diagnostics_period': 0.2,
                                               'neutral_lock': NO_NEUTRAL_LOCK}}))
        self.retired: list = []
        self.watcher = None

    def start(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from scvt_msgs.msg import PivotSwitchCommand, ScvtState, ShiftCommand, \
            ShiftControllerStatus
        best_effort = QoSProfile(depth=20000, reliability=ReliabilityPolicy.BEST_EFFORT)
        reliable = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)
        self.graph.start()
        self.watcher = Watcher(self.graph.domain_id, {
            'scvt/state': (ScvtState, best_effort),
            'scvt/shift_command': (ShiftCommand, reliable),
            'shift_controller/status': (ShiftControllerStatus, best_effort),
            'pivot_switch/command': (PivotSwitchCommand, reliable),
            '/diagnostics': (DiagnosticArray, QoSProfile(depth=2000,
                                                         reliability=ReliabilityPolicy.RELIABLE)),
        }, name='fault_watcher')

    def procs(self):
        return list(self.graph.procs.values()) + self.retired

    def logs(self):
        return logs_of(self.procs())

    def heal(self):
        """A new process for every node that is no longer running (but the recorder,
        whose bag is written once)."""
        for name, p in list(self.graph.procs.items()):
            if name != 'recorder' and not p.alive():
                restart(self.graph, name, self.retired)

    def wait_loop_closed(self, timeout=STARTUP):
        """Until the controller's last 20 commands are FORCE and the plant's diagnostics
        of the last second say its watchdog is clear (it gets the commands). Counting
        messages is not enough: on a loaded machine discovery takes seconds, the
        controller commands HOLD until it has fresh states and a reference, and later
        whenever a state comes too late."""
        since = time.time()
        w = self.watcher

        def closed():
            cmds = w.since('scvt/shift_command', since)[-20:]
            if len(cmds) < 20 or any(m.mode != m.MODE_FORCE for _, m in cmds):
                return False
            plant = _statuses(w.since('/diagnostics', max(since, time.time() - 1.0)),
                              'plant: simulation')
            return bool(plant) and _values(plant[-1][1]).get('watchdog_hold') == 'False'
        assert wait_until(closed, timeout, period=0.005), \
            'the loop never closed (FORCE commands taken by the plant)\n' + self.logs()

    def close(self):
        try:
            self.graph.stop()
        finally:
            if self.watcher is not None:
                self.watcher.close()
            release_domain(self.graph.domain_id)


@pytest.fixture(scope='module')
def rig(request):
    failed = failures()
    folder = new_folder('faults')
    r = Rig(folder)
    try:
        r.start()
        yield r
    finally:
        r.close()
        remove_unless_failed(folder, request, failed)


def test_the_split_loop_keeps_real_time_and_fresh_states(rig):
    """
    The plant and the controller in processes of their own keep the wall clock's pace.

    The plant waits for the controller only while the controller is behind, and each
    command's stamp names the state it answers, so the controller sees fresh states: the
    plant's achieved real-time factor stays near 1 and stale HOLDs are rare.
    """
    w = rig.watcher
    rig.heal()
    rig.wait_loop_closed()
    since = time.time()
    assert wait_until(lambda: time.time() - since >= SPLIT_WATCH, SPLIT_WATCH + 5.0)
    diag = w.since('/diagnostics', since)
    factors = sorted(float(_values(st)['real_time_factor_achieved'])
                     for _, st in _statuses(diag, 'plant: simulation'))
    holds = sum(int(_values(st).get('stale_holds', '0'))
                for _, st in _statuses(diag, 'shift_controller: control loop'))
    print(f'split loop over {SPLIT_WATCH:g} s: real-time factor median '
          f'{factors[len(factors) // 2]:.3f} (min {factors[0]:.3f}), {holds} stale HOLDs')
    assert factors and factors[len(factors) // 2] >= SPLIT_MIN_FACTOR, factors
    assert holds <= SPLIT_MAX_STALE_HOLDS, (holds, rig.logs())


def test_plant_killed_controller_holds_within_100_ms_and_reports_stale(rig):
    w = rig.watcher
    rig.heal()
    rig.wait_loop_closed()
    t_kill = time.time()
    rig.graph.procs['plant'].kill()
    try:
        def done():
            cmds = w.got['scvt/shift_command']
            diag = _statuses(w.since('/diagnostics', t_kill), 'shift_controller: control loop')
            return (cmds and stamp_of(cmds[-1][1]) >= t_kill + OBSERVE
                    and any(_values(st).get('state') == 'STALE' for _, st in diag))
        observed = wait_until(done, 30.0)
        alive = {n: rig.graph.procs[n].alive()
                 for n in ('shift_controller', 'variator_planner', 'pivot_sequencer', 'recorder')}
    finally:
        rig.heal()                                   # a new plant for the next tests
    assert observed, ('no HOLD stream or no STALE diagnostics after the plant died',
                      rig.logs())
    assert all(alive.values()), (alive, rig.logs())

    last_state = max(stamp_of(m) for _, m in w.got['scvt/state'] if stamp_of(m) <= t_kill + 0.5)
    cmds = [(stamp_of(m), m.mode, m.MODE_HOLD) for _, m in w.got['scvt/shift_command']
            if stamp_of(m) <= t_kill + OBSERVE]
    # the commands end in one unbroken run of HOLD: its first one is the decision
    k = len(cmds)
    while k > 0 and cmds[k - 1][1] == cmds[k - 1][2]:
        k -= 1
    assert k < len(cmds), 'the last command before the new plant is not HOLD'
    hold = cmds[k][0]
    tail = [(round(1e3 * (t - last_state), 1), mode) for t, mode, _ in cmds[max(0, k - 5):k + 5]]
    print(f'HOLD decided {1e3 * (hold - last_state):.1f} ms after the last state '
          f'({1e3 * (hold - t_kill):+.1f} ms from the kill); commands around it '
          f'[ms after the last state, mode]: {tail}')
    assert hold - last_state <= HOLD_BOUND, tail
    assert cmds[-1][0] - hold >= 0.5 * OBSERVE, ('HOLD did not last', tail)
    stale = [m for a, m in w.since('shift_controller/status', t_kill)
             if m.state == m.STATE_STALE]
    assert stale, 'no STATE_STALE on shift_controller/status after the plant died'
    diag = [st for _, st in _statuses(w.since('/diagnostics', t_kill),
                                      'shift_controller: control loop')
            if _values(st).get('state') == 'STALE']
    assert diag[0].level == diag[0].ERROR and 'stale' in diag[0].message, \
        (diag[0].level, diag[0].message)


def test_controller_killed_plant_watchdog_holds_the_variator(rig):
    w = rig.watcher
    rig.heal()
    rig.wait_loop_closed()
    t_kill = time.time()
    moving = [m.variator_velocity for _, m in w.got['scvt/state'][-50:]]
    rig.graph.procs['shift_controller'].kill()
    try:
        def done():
            states = w.got['scvt/state']
            diag = _statuses(w.since('/diagnostics', t_kill), 'plant: simulation')
            return (states and stamp_of(states[-1][1]) >= t_kill + OBSERVE
                    and any(_values(st).get('watchdog_hold') == 'True' for _, st in diag))
        observed = wait_until(done, 30.0)
        plant_alive = rig.graph.procs['plant'].alive()
    finally:
        rig.heal()                                   # a new controller for the next test
    assert any(v != 0.0 for v in moving), 'the variator stood still before the kill'
    assert observed, ('the plant stopped publishing or never reported its watchdog',
                      rig.logs())
    assert plant_alive, rig.logs()

    before = [m for a, m in w.got['scvt/shift_command'] if a <= t_kill + 0.5]
    last_cmd = max(stamp_of(m) for m in before)
    states = sorted((stamp_of(m), m.variator_velocity) for _, m in w.got['scvt/state']
                    if last_cmd < stamp_of(m) <= t_kill + OBSERVE)
    k = next((i for i, (_, v) in enumerate(states) if v == 0.0), None)
    assert k is not None, 'the variator never locked (HOLD) after the controller died'
    lock = states[k][0]
    print(f'plant watchdog HOLD {1e3 * (lock - last_cmd):.1f} ms after the last command '
          f'answered ({1e3 * (lock - t_kill):+.1f} ms from the kill; contract '
          f'{1e3 * SHIFT_COMMAND_TIMEOUT:g} ms; the last command was '
          f"{'HOLD' if before[-1].mode == before[-1].MODE_HOLD else 'FORCE'}); "
          f'{len(states) - k} locked states after it')
    assert lock - last_cmd <= WATCHDOG_BOUND
    moved = [(round(t - lock, 4), v) for t, v in states[k:] if v != 0.0]
    assert not moved, ('the variator moved again after the watchdog HOLD', moved[:10])
    diag = [_values(st) for _, st in _statuses(w.since('/diagnostics', t_kill),
                                               'plant: simulation')]
    assert any(v.get('watchdog_hold') == 'True' and v.get('shift_mode') == '1' for v in diag), \
        diag[-3:]


def test_ctrl_c_during_a_mission_aborts_it_holds_and_closes_the_bag(rig):
    from action_msgs.msg import GoalStatus
    w = rig.watcher
    rig.heal()
    rig.wait_loop_closed()
    runner = None
    try:
        with ros_domain(rig.graph.domain_id):
            from mosts_bringup.nodes.mission_client import RECORDED_BEFORE_START, Runner
            runner = Runner()
            missing = runner.wait_graph(STARTUP, recorded=RECORDED_BEFORE_START)
            assert missing is None, f'missing {missing}\n' + rig.logs()
            assert runner.send(mission_file=PAPER_MISSION), runner.outcome.message
            # well into run 1: the wheels drive under FORCE, the switch motor is OFF
            assert runner.spin_until(lambda: runner.node.progress.distance >= 1.0
                                     or runner.done(), 60.0), 'the mission does not drive'
            assert not runner.done(), runner.result().message
            procs = dict(rig.graph.procs)
            t_signal = time.time()
            signal_all(procs)                        # SIGINT, as launch sends on Ctrl-C
            runner.spin_until(runner.done, 30.0)
            outcome = runner.result()
    finally:
        if runner is not None:
            runner.close()
    codes = wait_exits(procs)
    print(f'goal status {outcome.status}: {outcome.message!r}; exit codes {codes}')
    assert outcome.finished, 'no result from follow_mission after Ctrl-C\n' + rig.logs()
    assert outcome.status == GoalStatus.STATUS_ABORTED, outcome.status
    assert 'shutting down' in outcome.message
    shift = w.got['scvt/shift_command']
    pivot = w.got['pivot_switch/command']
    assert shift and shift[-1][1].mode == shift[-1][1].MODE_HOLD, \
        [(round(a - t_signal, 3), m.mode) for a, m in shift[-10:]]
    assert pivot and pivot[-1][1].direction == pivot[-1][1].DIRECTION_OFF, \
        [(round(a - t_signal, 3), m.direction) for a, m in pivot[-10:]]
    assert all(c == 0 for c in codes.values()), (codes, logs_of(procs.values()))
    assert not tracebacks(procs.values()), logs_of(procs.values())

    assert os.path.isfile(os.path.join(rig.bag, 'metadata.yaml')), 'the bag was not closed'
    view = BagView(rig.bag)
    assert view.counts.get('/mission/state', 0) > 0, view.counts
    report, _, _ = energy_report(rig.bag, rig.folder, figures=False)
    assert not report['bag']['truncated'], report['bag']['issues']
    ends = [m['end'] for m in report['missions']]
    assert len(ends) == 1 and ends[0] in ('aborted', 'open'), ends
