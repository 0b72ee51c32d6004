"""A process of the graph killed mid-mission: the others notice, command the safe state,
report it, and the bag up to that point stays readable.

- plant killed (SIGKILL): the shift controller's state goes stale; within 100 ms of the
  kill it commands HOLD (ShiftCommand.MODE_HOLD, the graph's safe
  action) and says so on shift_controller/status (STATE_STALE).
- shift controller killed: the plant's own command watchdog (set to 60 ms here; the
  hardware's is 200 ms) locks the variator (HOLD: θ̇ = 0 exactly) within 100 ms of the
  last command, on the plant's clock (simulated time; the graph runs on /clock here).
"""
import os
import tempfile
import threading
import time

from mosts_bringup.launcher import Graph, GraphOptions
from mosts_testing import wait_until


def _start(tmp, extra=None, use_sim_time=False):
    g = Graph(GraphOptions(hardware='sim', use_sim_time=use_sim_time, record=True,
                           bag=os.path.join(tmp, 'bag'), log_dir=os.path.join(tmp, 'logs'),
                           extra_params=extra or {}))
    os.environ['ROS_DOMAIN_ID'] = str(g.domain_id)
    g.start()
    return g


class Watch:
    """Subscribes state and commands in this process, with receive times."""

    def __init__(self):
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from diagnostic_msgs.msg import DiagnosticArray
        from scvt_msgs.msg import ScvtState, ShiftCommand, ShiftControllerStatus
        self.rclpy = rclpy
        nice = _thread_nice(0)   # the DDS threads inherit it
        rclpy.init()
        self.node = rclpy.create_node('fault_watch')
        self.states, self.cmds, self.status, self.diag = [], [], [], []
        # Deep queues: this Python process lags by up to a second on a loaded machine
        # (DDS keeps receiving meanwhile). Its threads get the control path's nice value
        # (the graph's nodes run at nice -10): starved behind them, it lost states and
        # commands in CI runs and read the gaps as late HOLDs.
        deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(ScvtState, 'scvt/state',
                                      lambda m: self.states.append((time.monotonic(), m)),
                                      deep)
        # 5 s of 1 kHz commands (with 100 a CI run lost the first second of the HOLD after
        # a kill and read it as 'FORCE commanded after the plant died')
        self.node.create_subscription(ShiftCommand, 'scvt/shift_command',
                                      lambda m: self.cmds.append((time.monotonic(), m)),
                                      QoSProfile(depth=5000,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        self.node.create_subscription(ShiftControllerStatus, 'shift_controller/status',
                                      lambda m: self.status.append((time.monotonic(), m)),
                                      deep)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      lambda m: self.diag.append((time.monotonic(), m)), 100)
        self._stop = False
        self._t = threading.Thread(target=self._spin, daemon=True)
        self._t.start()
        _thread_nice(nice)            # this (the test's) thread as it was

    def _spin(self):
        while not self._stop:
            self.rclpy.spin_once(self.node, timeout_sec=0.01)

    def close(self):
        self._stop = True
        self._t.join(2.0)
        self.node.destroy_node()
        self.rclpy.shutdown()


def _thread_nice(nice):
    """Set the calling thread's nice value (Linux: per thread, inherited by the threads
    it starts); the previous one. Not permitted: unchanged (the nodes' nice is refused
    then too)."""
    old = os.getpriority(os.PRIO_PROCESS, 0)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError:
        pass
    return old


def _sec(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def _readable(bag):
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(bag)]) as r:
        return sum(c.msgcount for c in r.connections)


def _plant_diag(arr):
    """The plant's simulation status as a dict, or None."""
    for st in arr.status:
        if st.name == 'plant: simulation':
            return {kv.key: kv.value for kv in st.values}
    return None


def _wait_closed_loop(w, g, timeout=60.0):
    """Until the loop is closed: the controller's last 200 commands are FORCE and the
    plant reports (after them) that it applies FORCE with its watchdog clear. Counting
    messages is not enough: on a loaded machine discovery can take seconds, and the
    controller commands HOLD until it has fresh state."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        cmds = w.cmds[-200:]
        if len(cmds) == 200 and all(m.mode == m.MODE_FORCE for _, m in cmds):
            t0 = cmds[0][0]
            for t, arr in reversed(w.diag):
                if t < t0:
                    break
                d = _plant_diag(arr)
                if d and d.get('watchdog_hold') == 'False' and d.get('shift_mode') == '0':
                    return
        time.sleep(0.05)
    raise AssertionError('the loop never closed (FORCE commands applied by the plant)\n'
                         + g.logs())


def _mode_runs(cmds, t0):
    """(stamp, mode) commands as runs of one mode: [mode, first, last stamp - t0 [s], n]."""
    runs = []
    for t, mode in cmds:
        if runs and runs[-1][0] == mode:
            runs[-1][2], runs[-1][3] = round(t - t0, 4), runs[-1][3] + 1
        else:
            runs.append([mode, round(t - t0, 4), round(t - t0, 4), 1])
    return runs


def _bag_rows(bag, topic, row):
    """``row(msg)`` of every recorded message on ``topic``."""
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(bag)]) as r:
        conns = [c for c in r.connections if c.topic == topic]
        return [row(r.deserialize(raw, conn.msgtype))
                for conn, _, raw in r.messages(connections=conns)]


def _bag_commands(bag):
    """The recorded shift commands as (stamp, mode)."""
    return _bag_rows(bag, '/scvt/shift_command', lambda m: (_sec(m.header.stamp), int(m.mode)))


def _bag_states(bag):
    """The recorded ScvtState as (stamp, variator_velocity)."""
    return _bag_rows(bag, '/scvt/state',
                     lambda m: (_sec(m.header.stamp), float(m.variator_velocity)))


def test_plant_killed_controller_holds_and_reports():
    # Judged on the controller's own stamps (it stamps each command when it decides it;
    # one machine, system clock), not on receive times here, and on two witnesses: this
    # process and the bag. This process watches three 1 kHz streams in Python and can fall
    # a second behind on a loaded machine (CI runs saw the final HOLD run "last only
    # 0.46 s" 1.5 s after the kill in receive times, then, in stamps, no command at all
    # from 1 ms to 1.0 s after the kill); a command either witness saw was sent.
    from scvt_msgs.msg import ShiftCommand
    FORCE, HOLD = ShiftCommand.MODE_FORCE, ShiftCommand.MODE_HOLD
    tmp = tempfile.mkdtemp(prefix='mosts-fault-plant-')
    bag = os.path.join(tmp, 'bag')
    g = _start(tmp, {'plant': {'diagnostics_period': 0.1}})
    w = None
    try:
        w = Watch()
        _wait_closed_loop(w, g)
        time.sleep(0.5)
        t_kill_wall = time.time()            # before the kill: an upper bound on latency
        g.procs['plant'].kill()
        # until the commands the controller decided 1.5 s after the kill have arrived
        arrived = wait_until(lambda: w.cmds and
                             _sec(w.cmds[-1][1].header.stamp) >= t_kill_wall + 1.5, 20.0)
        assert arrived, ('the controller stopped commanding when the plant died',
                         g.logs())
        watched = [(_sec(m.header.stamp), int(m.mode)) for _, m in w.cmds]
        last_stamp = max(_sec(m.header.stamp) for _, m in w.states)
        stale = [m for _, m in w.status
                 if _sec(m.header.stamp) > last_stamp and m.state == m.STATE_STALE]
        # the controller's own step periods after the kill (a stall shows here)
        periods = [m.loop_period for _, m in w.status if _sec(m.header.stamp) > t_kill_wall]
        for name in ('shift_controller', 'variator_planner', 'pivot_sequencer', 'recorder'):
            assert g.procs[name].alive(), f'{name} died with the plant'
    finally:
        if w is not None:
            w.close()
        g.stop()
    assert _readable(bag) > 1000
    recorded = _bag_commands(bag)
    cmds = sorted(set(watched) | set(recorded))
    t_end = watched[-1][0] if watched else t_kill_wall
    cmds = [c for c in cmds if c[0] <= t_end]
    evidence = {'(mode, from, to [s after kill], n): watched':
                _mode_runs([c for c in sorted(watched) if c[0] > t_kill_wall - 0.2],
                           t_kill_wall),
                'recorded': _mode_runs([c for c in sorted(recorded)
                                        if c[0] > t_kill_wall - 0.2], t_kill_wall),
                'longest controller step after the kill [s]': max(periods, default=None)}
    # the commands end in one unbroken run of HOLD (never force while the plant is gone);
    # its first command marks when the controller noticed
    assert cmds[-1][1] == HOLD, ('last command not HOLD', evidence)
    k = len(cmds) - 1
    while k > 0 and cmds[k - 1][1] == HOLD:
        k -= 1
    assert k > 0 and cmds[k - 1][1] == FORCE, ('no FORCE before the final HOLD run', evidence)
    hold_stamp = cmds[k][0]
    assert cmds[-1][0] - hold_stamp >= 1.0, ('FORCE commanded after the plant died', evidence)
    # The HOLD comes after the plant's last measured state and at most 100 ms after the
    # kill (a stream gap just before the kill can put it before the kill: the state was
    # stale already).
    latency = hold_stamp - t_kill_wall
    print(f'HOLD decided {1e3 * latency:.1f} ms after the kill '
          f'({1e3 * (hold_stamp - last_stamp):.1f} ms after the last state was measured; '
          f'{len(watched)} commands watched, {len(recorded)} recorded)')
    assert last_stamp < hold_stamp <= t_kill_wall + 0.100, evidence
    assert stale, 'STATE_STALE not reported on shift_controller/status'


def test_controller_killed_plant_watchdog_holds():
    # The plant stands in for the MCU, whose watchdog runs on its own clock: simulated time
    # for the simulated plant. The graph runs on it here (use_sim_time, /clock from the
    # plant), the plant's diagnostics say when (sim time) it took its last shift command,
    # and its state stamps say when the variator locked. Wall-clock receive times in this
    # process would measure the machine's load (the plant falls behind real time on a busy
    # machine; its diagnostics say by how much) and are only printed.
    tmp = tempfile.mkdtemp(prefix='mosts-fault-ctl-')
    g = _start(tmp, {'plant': {'command_timeout': 0.06, 'initial_variator_angle': 0.05,
                               'diagnostics_period': 0.1}},
               use_sim_time=True)
    w = None
    try:
        w = Watch()
        _wait_closed_loop(w, g)
        time.sleep(0.5)
        g.procs['shift_controller'].kill()
        t_kill = time.monotonic()

        def watchdog_report():
            for t, arr in reversed(w.diag):
                d = _plant_diag(arr)
                if t > t_kill and d and d.get('watchdog_hold') == 'True':
                    return d
            return None

        def seen_after(t_sim):
            return any(_sec(m.header.stamp) > t_sim for _, m in w.states[-50:])

        # the plant's report of the HOLD, then half a second (sim) of states after it
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            d = watchdog_report()
            if d and seen_after(float(d['last_shift_command_time']) + 0.5):
                break
            time.sleep(0.05)
        d = watchdog_report()
        assert d, ('the plant never reported the watchdog HOLD', g.logs())
        t_cmd = float(d['last_shift_command_time'])
        watched = [(_sec(m.header.stamp), m.variator_velocity) for _, m in w.states]
        assert watched[-1][0] > t_cmd + 0.5, \
            ('the plant stopped publishing', watched[-1][0] - t_cmd, g.logs())
        assert g.procs['plant'].alive()
    finally:
        if w is not None:
            w.close()
        g.stop()
    bag = os.path.join(tmp, 'bag')
    assert _readable(bag) > 1000
    # states seen here or recorded (a lagging witness loses some; see Watch)
    recorded = _bag_states(bag)
    after = sorted(c for c in set(watched) | set(recorded) if t_cmd < c[0] <= watched[-1][0])
    # first state whose variator velocity is exactly 0 (locked), and it stays locked
    k = next((i for i, c in enumerate(after) if c[1] == 0.0), None)
    assert k is not None, 'variator never locked (HOLD) after the controller died'
    t_lock = after[k][0]
    latency = t_lock - t_cmd
    before = after[k - 1][0] - t_cmd if k else None
    print(f'plant HOLD {1e3 * latency:.1f} ms (plant time) after its last shift command '
          f'(last moving state {before} s after it; {len(watched)} states watched, '
          f'{len(recorded)} recorded; achieved real-time factor '
          f'{d["real_time_factor_achieved"]})')
    assert 0.06 - 1e-9 <= latency <= 0.100, (latency, 'last moving state', before)
    assert all(v == 0.0 for _, v in after[k:]), 'the variator moved again after the HOLD'
