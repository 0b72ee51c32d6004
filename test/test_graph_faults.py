"""A process of the graph killed mid-mission: the others notice, command the safe state,
report it, and the bag up to that point stays readable.

- plant killed (SIGKILL): the shift controller's state goes stale; within 100 ms of the
  last state it received it commands HOLD (ShiftCommand.MODE_HOLD, the graph's safe
  action) and says so on shift_controller/status (STATE_STALE).
- shift controller killed: the plant's own command watchdog (set to 60 ms here; the
  hardware's is 200 ms) locks the variator (HOLD: θ̇ = 0 exactly) within 100 ms of the
  last command.
"""
import os
import tempfile
import threading
import time

import e2e_support  # noqa: F401  (puts tools/ on sys.path)
from mosts_graph import Graph, GraphOptions


def _start(tmp, extra=None):
    g = Graph(GraphOptions(hardware='sim', use_sim_time=False, record=True,
                           bag=os.path.join(tmp, 'bag'), log_dir=os.path.join(tmp, 'logs'),
                           extra_params=extra or {}))
    os.environ['ROS_DOMAIN_ID'] = str(g.domain_id)
    g.start()
    return g


class Watch:
    """Subscribes state and commands in this process, with receive times."""

    def __init__(self):
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from scvt_msgs.msg import ScvtState, ShiftCommand, ShiftControllerStatus
        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node('fault_watch')
        self.states, self.cmds, self.status = [], [], []
        self.node.create_subscription(ScvtState, 'scvt/state',
                                      lambda m: self.states.append((time.monotonic(), m)),
                                      qos_profile_sensor_data)
        self.node.create_subscription(ShiftCommand, 'scvt/shift_command',
                                      lambda m: self.cmds.append((time.monotonic(), m)),
                                      QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.node.create_subscription(ShiftControllerStatus, 'shift_controller/status',
                                      lambda m: self.status.append((time.monotonic(), m)),
                                      qos_profile_sensor_data)
        self._stop = False
        self._t = threading.Thread(target=self._spin, daemon=True)
        self._t.start()

    def _spin(self):
        while not self._stop:
            self.rclpy.spin_once(self.node, timeout_sec=0.01)

    def close(self):
        self._stop = True
        self._t.join(2.0)
        self.node.destroy_node()
        self.rclpy.shutdown()


def _sec(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def _readable(bag):
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(bag)]) as r:
        return sum(c.msgcount for c in r.connections)


def test_plant_killed_controller_holds_and_reports():
    tmp = tempfile.mkdtemp(prefix='mosts-fault-plant-')
    g = _start(tmp)
    w = None
    try:
        w = Watch()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (len(w.states) < 500 or len(w.cmds) < 500):
            time.sleep(0.05)
        assert len(w.states) >= 500 and len(w.cmds) >= 500, g.logs()
        time.sleep(1.0)
        g.procs['plant'].kill()
        t_kill = time.monotonic()
        time.sleep(1.5)
        last_state = max(t for t, _ in w.states)
        # the commands end in one unbroken run of HOLD (never force while the plant is
        # gone); its first command marks when the controller noticed
        cmds = list(w.cmds)
        assert cmds and cmds[-1][1].mode == cmds[-1][1].MODE_HOLD, 'last command not HOLD'
        k = len(cmds) - 1
        while k > 0 and cmds[k - 1][1].mode == cmds[k - 1][1].MODE_HOLD:
            k -= 1
        t_hold, first_hold = cmds[k]
        assert cmds[-1][0] - t_hold >= 1.0, 'HOLD run too short: still commanding force'
        # measured on the stamps (system clock, one machine): the controller stamps each
        # command when it decides it; the plant stamped its last state when it measured
        # it. Receive times in this process would add this process's own delays.
        last_stamp = max(_sec(m.header.stamp) for _, m in w.states)
        latency = _sec(first_hold.header.stamp) - last_stamp
        print(f'HOLD decided {1e3 * latency:.1f} ms after the last state was measured '
              f'(received here {1e3 * (t_hold - last_state):.1f} ms after it, '
              f'{1e3 * (t_hold - t_kill):.1f} ms after the kill)')
        assert latency <= 0.100
        stale = [m for t, m in w.status if t > last_state and m.state == m.STATE_STALE]
        assert stale, 'STATE_STALE not reported on shift_controller/status'
        for name in ('shift_controller', 'variator_planner', 'pivot_sequencer', 'recorder'):
            assert g.procs[name].alive(), f'{name} died with the plant'
    finally:
        if w is not None:
            w.close()
        g.stop()
    assert _readable(os.path.join(tmp, 'bag')) > 1000


def test_controller_killed_plant_watchdog_holds():
    tmp = tempfile.mkdtemp(prefix='mosts-fault-ctl-')
    g = _start(tmp, {'plant': {'command_timeout': 0.06, 'initial_variator_angle': 0.05}})
    w = None
    try:
        w = Watch()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (len(w.states) < 500 or len(w.cmds) < 500):
            time.sleep(0.05)
        assert len(w.cmds) >= 500, g.logs()
        time.sleep(1.0)
        g.procs['shift_controller'].kill()
        time.sleep(1.0)
        last_cmd = max(t for t, _ in w.cmds)
        # the plant's stamps are its own; use receive times here: first state after the
        # last command whose variator velocity is exactly 0 (locked) and stays so
        after = [(t, m) for t, m in w.states if t > last_cmd]
        assert after, 'the plant stopped publishing'
        locked = [t for t, m in after if m.variator_velocity == 0.0]
        assert locked, 'variator never locked (HOLD) after the controller died'
        latency = locked[0] - last_cmd
        print(f'plant HOLD {1e3 * latency:.1f} ms after the last shift command')
        assert latency <= 0.100
        tail = [m for t, m in after if t > locked[0] + 0.05]
        assert tail and all(m.variator_velocity == 0.0 for m in tail)
        assert g.procs['plant'].alive()
    finally:
        if w is not None:
            w.close()
        g.stop()
    assert _readable(os.path.join(tmp, 'bag')) > 1000
