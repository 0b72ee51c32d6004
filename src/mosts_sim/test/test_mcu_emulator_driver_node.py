"""
Process level: mosts_driver/driver (lifecycle node) against mcu_emulator over a pty.

Generous timing margins only (shared machine); exact bounds are tested in the pure cores.
The driver waits for its robot: a missing port, a port that appears later, a silent MCU
or a protocol mismatch never end its process. The last test runs the driver node in this
process (its own executor) against the emulator process and checks that a 50 Hz timer on
that executor keeps firing while the emulator stalls or is unplugged (the driver's port
I/O runs in a timer of the same executor and never waits); the p99 jitter is printed,
not asserted (src/mosts_driver/bench/bench_timer_jitter.py gives the figure).
"""
import math
import os
import signal
import statistics
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from mosts_driver.nodes.driver import MostsDriver
from mosts_sim.mcu import control_request
from mosts_testing import call_service, free_domain_id, NodeProcess
from mosts_testing.ros_helpers import node_fixture
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.parameter import Parameter as RosParameter
from rclpy.qos import qos_profile_sensor_data
from scvt_core import interfaces
from scvt_core.params import load_parameters
from scvt_msgs.msg import (MotorState, PivotSwitchCommand, PivotSwitchState, ScvtState,
                           ShiftCommand)
from scvt_ros.spin import make_executor
from sensor_msgs.msg import JointState

DOMAIN = free_domain_id()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)


ros = node_fixture('driver_test_probe', name='ros')


def _sigterm_exits_cleanly(drv):
    drv.signal(signal.SIGTERM)
    drv.proc.wait(10)
    assert drv.proc.returncode == 0, drv.output()
    assert 'Traceback' not in drv.output()


class Probe:

    def __init__(self, node):
        self.node = node
        self.msgs = {'scvt': [], 'motor': [], 'joints': [], 'odom': [], 'diag': []}
        q = qos_profile_sensor_data
        self.subs = [
            node.create_subscription(ScvtState, 'scvt/state', self.msgs['scvt'].append, q),
            node.create_subscription(MotorState, 'motor/state', self.msgs['motor'].append, q),
            node.create_subscription(JointState, 'joint_states', self.msgs['joints'].append, q),
            node.create_subscription(Odometry, 'odom', self.msgs['odom'].append, q),
            node.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 10),
        ]
        self.shift_pub = node.create_publisher(ShiftCommand, 'scvt/shift_command', 10)
        self.pivot_pub = node.create_publisher(PivotSwitchCommand, 'pivot_switch/command', 10)
        self.setp = node.create_client(SetParameters, 'driver/set_parameters')
        self.change = node.create_client(ChangeState, 'driver/change_state')
        self.get = node.create_client(GetState, 'driver/get_state')

    def _diag(self, m):
        for s in m.status:
            if s.name == 'mosts_driver: link':
                self.msgs['diag'].append((time.monotonic(), s.level,
                                          {kv.key: kv.value for kv in s.values}, s.message))

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.02)

    def spin_until(self, cond, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            rclpy.spin_once(self.node, timeout_sec=0.02)
        return cond()

    # The lifecycle transition each one ends in (for a ChangeState whose response was
    # lost: see call_service).
    _GOAL = {Transition.TRANSITION_CONFIGURE: State.PRIMARY_STATE_INACTIVE,
             Transition.TRANSITION_ACTIVATE: State.PRIMARY_STATE_ACTIVE,
             Transition.TRANSITION_DEACTIVATE: State.PRIMARY_STATE_INACTIVE,
             Transition.TRANSITION_CLEANUP: State.PRIMARY_STATE_UNCONFIGURED}

    def transition(self, tid, timeout=20.0):
        """
        Return whether ChangeState succeeded, asking the node's state before a second request.

        Not idempotent, so not simply sent again: when no response came within 4 s the node's state
        says whether the first request was taken (the target state reached: success) before it is
        sent once more.
        """
        assert self.change.wait_for_service(timeout)
        deadline = time.monotonic() + timeout
        fut = None
        while True:
            if fut is None:
                fut = self.change.call_async(ChangeState.Request(transition=Transition(id=tid)))
            if self.spin_until(fut.done, min(4.0, max(0.0, deadline - time.monotonic()))):
                return fut.result().success
            assert time.monotonic() < deadline, f'no ChangeState response in {timeout} s'
            now = self.state()
            if now == self._GOAL[tid]:
                return True
            if now < State.TRANSITION_STATE_CONFIGURING:     # not still in the transition
                self.change.remove_pending_request(fut)
                fut = None

    def set_param(self, name, value):
        if isinstance(value, float):
            pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        else:
            pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        r = call_service(self.setp, SetParameters.Request(
            parameters=[Parameter(name=name, value=pv)]), self.spin_until)
        return r.results[0]

    def state(self):
        return call_service(self.get, GetState.Request(), self.spin_until).current_state.id

    def destroy(self):
        for s in self.subs:
            self.node.destroy_subscription(s)
        self.node.destroy_publisher(self.shift_pub)
        self.node.destroy_publisher(self.pivot_pub)
        self.node.destroy_client(self.setp)
        self.node.destroy_client(self.change)
        self.node.destroy_client(self.get)


@pytest.fixture
def tmp():
    with tempfile.TemporaryDirectory(prefix='mosts-drv-') as d:
        yield d


def _emulator(tmp, *extra):
    port, ctl = os.path.join(tmp, 'mcu'), os.path.join(tmp, 'mcu.ctl')
    emu = NodeProcess('mosts_sim', 'mcu_emulator',
                      ['--port', port, '--control', ctl, '--telemetry-rate', '250', *extra],
                      domain_id=DOMAIN, log_dir=tmp)
    deadline = time.monotonic() + 20
    while not (os.path.exists(port) and os.path.exists(ctl)):
        assert emu.alive(), emu.output()
        assert time.monotonic() < deadline, 'emulator did not come up'
        time.sleep(0.05)
    return emu, port, ctl


def _driver(tmp, port, *params):
    args = ['--ros-args', '-p', f'port:={port}', '-p', 'min_stale_timeout:=0.1']
    for p in params:
        args += ['-p', p]
    return NodeProcess('mosts_driver', 'driver', args, domain_id=DOMAIN, log_dir=tmp)


def _stats(ctl):
    return control_request(ctl, {'cmd': 'stats'})['stats']


def _diag_since(probe, t0, pred):
    return [d for d in probe.msgs['diag'] if d[0] >= t0 and pred(*d[1:])]


def _publish_until(probe, msg, cond, timeout=5.0, pub=None):
    """Publish ``msg`` every 50 ms until ``cond()`` (a command is valid for 200 ms)."""
    pub = pub or probe.shift_pub
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pub.publish(msg)
        if probe.spin_until(cond, 0.05):
            return True
    return cond()


def test_lifecycle_telemetry_faults_and_clean_shutdown(ros, tmp):
    emu, port, ctl = _emulator(tmp)
    drv = _driver(tmp, port)
    probe = Probe(ros)
    FORCE = ShiftCommand(mode=ShiftCommand.MODE_FORCE, shifting_force=0.2)
    try:
        assert probe.state() == State.PRIMARY_STATE_UNCONFIGURED
        assert probe.transition(Transition.TRANSITION_CONFIGURE)
        probe.spin(0.5)
        assert probe.msgs['scvt'] == []                       # inactive: nothing published
        assert probe.transition(Transition.TRANSITION_ACTIVATE)
        assert probe.spin_until(lambda: len(probe.msgs['scvt']) > 50
                                and probe.msgs['joints'] and probe.msgs['odom'], 15.0)
        s = probe.msgs['scvt'][-1]
        assert math.isnan(s.input_force) and math.isnan(s.output_force)
        assert math.isnan(s.traction_margin) and s.header.frame_id == 'base_link'
        assert s.input_speed > 100.0                        # motor spinning up at 12 V
        m = probe.msgs['motor'][-1]
        assert m.armature_voltage == pytest.approx(12.0, abs=0.01)
        assert probe.msgs['joints'][-1].name == list(interfaces.JOINT_NAMES)
        od = probe.msgs['odom'][-1]
        assert od.header.frame_id == 'odom' and od.child_frame_id == 'base_link'
        # stamped with the MCU's sampling time on the host clock: recent, increasing
        stamps = [x.header.stamp.sec + 1e-9 * x.header.stamp.nanosec
                  for x in probe.msgs['scvt'][-20:]]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        assert abs(time.time() - stamps[-1]) < 5.0

        # commands flow: a FORCE command reaches the MCU; NaN and a force beyond
        # scvt.shifting_force_max are HOLD on the wire (the MCU never sees them)
        assert _publish_until(probe, FORCE, lambda: _stats(ctl)['shift_mode'] == 0)
        for bad in (float('nan'), 100.0):
            assert _publish_until(probe, ShiftCommand(mode=ShiftCommand.MODE_FORCE,
                                                      shifting_force=bad),
                                  lambda: _stats(ctl)['shift_mode'] == 1)
            st = _stats(ctl)
            assert st['last_shift'] == {'mode': 1, 'force': 0.0}, st['last_shift']
            assert st['rx']['rejected'] == 0
            assert _publish_until(probe, FORCE, lambda: _stats(ctl)['shift_mode'] == 0)
        assert 'shift command refused, HOLD' in drv.output()

        # pivot command reaches the MCU; the pivot motor is stopped when commands stop
        assert _publish_until(probe, PivotSwitchCommand(
            direction=PivotSwitchCommand.DIRECTION_TO_PIVOT),
            lambda: _stats(ctl)['pivot_direction'] == 1, pub=probe.pivot_pub)
        assert probe.spin_until(lambda: _stats(ctl)['pivot_direction'] == 0, 5.0)

        # run-time parameter validation: link parameters refused while configured
        r = probe.set_param('port', '/dev/ttyUSB9')
        assert not r.successful and 'configure' in r.reason
        r = probe.set_param('ack_timeout', float('nan'))
        assert not r.successful
        r = probe.set_param('ack_timeout', 0.4)
        assert r.successful, r.reason

        # stall: diagnostics ERROR at once, stale data not republished, diagnostics go
        # on at 1 Hz during the stall (the executor is never held by the port)
        probe.msgs['diag'].clear()
        t_stall = time.monotonic()
        control_request(ctl, {'cmd': 'stall', 'seconds': 2.0})
        assert probe.spin_until(lambda: _diag_since(
            probe, t_stall, lambda lvl, v, _: lvl == DiagnosticStatus.ERROR
            and v.get('link_state') == 'stale'), 5.0)
        t_err = time.monotonic()
        n_scvt = len(probe.msgs['scvt'])
        probe.spin_until(lambda: time.monotonic() - t_err > 1.0, 2.0)
        assert len(probe.msgs['scvt']) - n_scvt < 5
        assert probe.spin_until(lambda: probe.msgs['diag'] and
                                probe.msgs['diag'][-1][1] == DiagnosticStatus.OK, 6.0)
        during = _diag_since(probe, t_stall, lambda lvl, v, _: v.get('link_state') == 'stale')
        assert len(during) >= 2, during

        # unplug + replug: ERROR, then reconnected
        probe.msgs['diag'].clear()
        control_request(ctl, {'cmd': 'unplug', 'seconds': 0.5})
        assert probe.spin_until(lambda: any(v.get('link_state') == 'disconnected'
                                            for _, _, v, _ in probe.msgs['diag']), 5.0)
        assert probe.spin_until(lambda: probe.msgs['diag'] and
                                probe.msgs['diag'][-1][2].get('reconnects') == '1' and
                                probe.msgs['diag'][-1][1] == DiagnosticStatus.OK, 10.0)

        # deactivate: the safe command goes out at once, its ACKs are logged
        assert _publish_until(probe, FORCE, lambda: _stats(ctl)['shift_mode'] == 0)
        assert probe.transition(Transition.TRANSITION_DEACTIVATE)
        assert drv.wait_for_output('safe command acknowledged', 5.0), drv.output()[-3000:]
        st = _stats(ctl)
        assert st['shift_mode'] == 1 and st['pivot_direction'] == 0
        assert probe.transition(Transition.TRANSITION_CLEANUP)
        assert probe.state() == State.PRIMARY_STATE_UNCONFIGURED

        # SIGTERM: clean exit, no traceback
        _sigterm_exits_cleanly(drv)
    finally:
        probe.destroy()
        drv.stop()
        emu.stop()
    with open(emu.log_path) as fh:
        assert 'Traceback' not in fh.read()


def _link_diag(probe, pred, timeout):
    """Spin until a driver diagnostics status satisfies pred(level, values, message)."""
    return probe.spin_until(lambda: any(pred(lvl, v, text)
                                        for _, lvl, v, text in probe.msgs['diag']), timeout)


def test_configure_fails_with_reasons_and_the_process_stays_up(ros, tmp):
    probe = Probe(ros)
    drv = _driver(tmp, os.path.join(tmp, 'no_such_port'))
    emu = None
    try:
        assert not probe.transition(Transition.TRANSITION_CONFIGURE)
        assert probe.state() == State.PRIMARY_STATE_UNCONFIGURED
        assert drv.wait_for_output('does not exist', 5.0)
        assert _link_diag(probe, lambda lvl, v, text: lvl == DiagnosticStatus.ERROR
                          and 'does not exist' in text
                          and 'waiting for a configure transition' in text, 5.0)
        probe.spin(1.5)
        assert drv.alive()
        drv.stop()
        emu, port, ctl = _emulator(tmp, '--protocol-version', '2')
        probe.msgs['diag'].clear()
        drv = _driver(tmp, port, 'autostart:=true')
        assert drv.wait_for_output('protocol version mismatch', 20.0), drv.output()
        # back to unconfigured, the mismatch in diagnostics with the next attempt
        assert _link_diag(probe, lambda lvl, v, text: lvl == DiagnosticStatus.ERROR
                          and 'protocol version mismatch' in text
                          and 'next configure attempt' in text, 10.0)
        assert probe.spin_until(lambda: probe.state() == State.PRIMARY_STATE_UNCONFIGURED,
                                10.0)
        assert probe.msgs['scvt'] == [] and drv.alive()
        assert _stats(ctl)['rx']['shift'] == 0          # never a command to that MCU
    finally:
        probe.destroy()
        drv.stop()
        if emu:
            emu.stop()


def test_autostart_waits_for_a_missing_port_then_telemetry_flows(ros, tmp):
    """
    The driver starts before its robot, waits for it and publishes once the MCU is there.

    It stays up, says what it waits for and when it tries again, and publishes once the MCU
    (started 3 s later) is there.
    """
    probe = Probe(ros)
    port = os.path.join(tmp, 'mcu')
    drv = _driver(tmp, port, 'autostart:=true')
    emu = None
    try:
        assert _link_diag(probe, lambda lvl, v, text: lvl == DiagnosticStatus.ERROR
                          and 'does not exist' in text and f'waiting for {port}' in text
                          and 'next configure attempt in' in text, 15.0)
        t0 = time.monotonic()
        probe.spin_until(lambda: time.monotonic() - t0 > 3.0, 4.0)
        assert drv.alive() and probe.msgs['scvt'] == []
        emu, port, ctl = _emulator(tmp)
        assert probe.spin_until(lambda: len(probe.msgs['scvt']) > 20, 30.0), \
            drv.output()[-3000:]
        assert probe.state() == State.PRIMARY_STATE_ACTIVE
        assert _link_diag(probe, lambda lvl, v, text: lvl == DiagnosticStatus.OK
                          and v.get('link_state') == 'ok', 5.0)
    finally:
        probe.destroy()
        drv.stop()
        if emu:
            emu.stop()


def test_a_silent_mcu_is_waited_for_and_sigterm_still_ends_the_driver(ros, tmp):
    """
    A port whose MCU never says hello: the driver waits, and SIGTERM still ends it cleanly.

    Configured, WARN "waiting for the MCU hello on <port>", ERROR after hello_timeout, nothing
    published, and a clean exit on SIGTERM.
    """
    emu, port, ctl = _emulator(tmp, '--boot-delay', '60')
    probe = Probe(ros)
    drv = _driver(tmp, port, 'autostart:=true', 'hello_timeout:=8.0')
    try:
        assert _link_diag(probe, lambda lvl, v, text: lvl == DiagnosticStatus.WARN
                          and text == f'waiting for the MCU hello on {port}', 15.0), \
            probe.msgs['diag']
        assert _link_diag(probe, lambda lvl, v, text: lvl == DiagnosticStatus.ERROR
                          and text.startswith(f'waiting for the MCU hello on {port}')
                          and v.get('link_state') == 'waiting_hello', 15.0)
        assert probe.state() == State.PRIMARY_STATE_ACTIVE and probe.msgs['scvt'] == []
        _sigterm_exits_cleanly(drv)
    finally:
        probe.destroy()
        drv.stop()
        emu.stop()


# ---- a 50 Hz timer in the driver's process while the MCU stalls / is unplugged ----------

TIMER_PERIOD = 0.02
# An executor that waited for the port would miss the timer for the whole 1 s stall and
# for each reconnect backoff step (50 .. 400 ms); the scheduler of a loaded 2-core
# machine alone gives gaps of up to ~110 ms (seen with a CPU hog running).
BLOCKED_GAP = 0.25


def test_end_stop_of_a_swing_reaches_pivot_switch_state(ros, tmp):
    """
    A whole swing of the emulated pivot switch (plant model) through the driver node.

    The end stop (the plant holds its flag 0.1 s) must be published even when the slow topics
    are decimated far below that (slow_rate 5 Hz = one sample per 0.2 s), and the switch's state
    changes at once, without a message per telemetry frame.
    """
    emu, port, ctl = _emulator(tmp)
    drv = _driver(tmp, port, 'slow_rate:=5.0')
    probe = Probe(ros)
    got = []
    sub = ros.create_subscription(PivotSwitchState, 'pivot_switch/state',
                                  lambda m: got.append((time.monotonic(), m)),
                                  qos_profile_sensor_data)
    try:
        assert probe.transition(Transition.TRANSITION_CONFIGURE)
        assert probe.transition(Transition.TRANSITION_ACTIVATE)
        assert probe.spin_until(lambda: len(probe.msgs['scvt']) > 20, 15.0)
        got.clear()
        t0 = time.monotonic()

        def end_stop_seen():
            return any(m.end_stop for _, m in got)
        while not end_stop_seen() and time.monotonic() - t0 < 8.0:
            probe.pivot_pub.publish(PivotSwitchCommand(
                direction=PivotSwitchCommand.DIRECTION_TO_PIVOT))
            probe.spin(0.05)
        swing = time.monotonic() - t0
        probe.spin(0.5)
        assert end_stop_seen(), [(m.mode, m.motor_on, m.end_stop) for _, m in got]
        hit = next(m for _, m in got if m.end_stop)
        assert hit.mode == PivotSwitchState.MODE_PIVOT
        # the device's swing (pivot.switch_time of config/mosts.yaml) in wall time: never
        # shorter; longer by what the emulator loses when descheduled
        switch_time = load_parameters().pivot.switch_time
        assert 0.9 * switch_time < swing < switch_time + 3.0
        assert got[-1][1].mode == PivotSwitchState.MODE_PIVOT and not got[-1][1].motor_on
        assert sum(1 for _, m in got if m.end_stop) <= 3     # each edge once, no flood
        # 5 Hz samples plus a few edges, not the 250 Hz telemetry
        rate = len(got) / (got[-1][0] - got[0][0])
        assert rate < 15.0, rate
    finally:
        ros.destroy_subscription(sub)
        probe.destroy()
        drv.stop()
        emu.stop()


def _jitter_figures(stamps):
    """(ticks, periods [s], jitter |period - 20 ms| [ms]) of one phase's timer stamps."""
    periods = [b - a for a, b in zip(stamps, stamps[1:])]
    return periods, sorted(abs(p - TIMER_PERIOD) * 1e3 for p in periods)


def _pct(sorted_values, q):
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def test_timer_in_driver_executor_keeps_firing_while_emulator_stalls_or_unplugs(ros, tmp):
    """
    A 50 Hz timer on the driver node's executor keeps firing while the emulator stalls or unplugs.

    Driver node in-process on the executor its main uses, plus a 50 Hz timer on it: normal ->
    emulator stalled (stale, ERROR) -> unplugged (reconnect with backoff) -> normal again. The
    driver's port I/O runs in a timer of the same executor, so the timer never waits for the
    port (max gap << 1 s stall), fires about 50 times a second throughout, and the driver
    reports stale / disconnected and recovers (fresh telemetry, reconnects + 1).
    """
    emu, port, ctl = _emulator(tmp)
    node = MostsDriver(parameter_overrides=[
        RosParameter('port', RosParameter.Type.STRING, port),
        RosParameter('min_stale_timeout', RosParameter.Type.DOUBLE, 0.1)])
    ex = make_executor()
    phase = ['startup']
    stamps = {}                               # phase -> timer call times
    diag = []                                 # (receive time, level, values)

    def on_timer():
        stamps.setdefault(phase[0], []).append(time.monotonic())

    def on_diag(msg):
        for st in msg.status:
            if st.name == 'mosts_driver: link':
                diag.append((time.monotonic(), st.level, {kv.key: kv.value for kv in st.values}))

    def wait(cond, timeout):
        """Spin the driver's executor (this thread) until cond() or timeout."""
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() >= deadline:
                return False
            ex.spin_once(timeout_sec=0.01)
        return True

    def spin_for(seconds):
        wait(lambda: False, seconds)

    def link():
        return node.link_snapshot()

    def diag_since(t0, level, **values):
        return [d for d in list(diag) if d[0] >= t0 and d[1] == level
                and all(d[2].get(k) == v for k, v in values.items())]

    def begin(name):
        phase[0] = name
        return time.monotonic()

    timer = node.create_timer(TIMER_PERIOD, on_timer)
    sub = node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    durations = {}
    try:
        ex.add_node(node)
        assert node.trigger_configure().name == 'SUCCESS'
        assert node.trigger_activate().name == 'SUCCESS'
        assert wait(lambda: link()['frames_ok'] > 50, 5.0)
        assert link()['link_state'] == 'ok'

        # normal, ~1 s
        t0 = begin('normal')
        spin_for(1.0)
        snap = link()
        assert snap['link_state'] == 'ok' and snap['reconnects'] == 0

        # stalled for 1 s: stale within the stale timeout (generous bound), diagnostics
        # ERROR at once, no frames while stalled, fresh again afterwards
        t1 = begin('stall')
        durations['normal'] = t1 - t0
        control_request(ctl, {'cmd': 'stall', 'seconds': 1.0}, reply=False)
        assert wait(lambda: link()['link_state'] == 'stale', 0.5)
        assert wait(lambda: diag_since(t1, DiagnosticStatus.ERROR, link_state='stale'), 0.5)
        frames_stalled = link()['frames_ok']
        spin_for(t1 + 0.8 - time.monotonic())
        assert link()['frames_ok'] == frames_stalled     # nothing arrives
        assert link()['link_state'] == 'stale'
        assert wait(lambda: link()['link_state'] == 'ok', 5.0)
        spin_for(t1 + 1.2 - time.monotonic())

        # unplugged for 0.5 s: disconnected + ERROR, reopened with backoff (50, 100,
        # 200, 400 ms ...) and a fresh hello; the unplug phase lasts until telemetry flows
        t2 = begin('unplug')
        durations['stall'] = t2 - t1
        control_request(ctl, {'cmd': 'unplug', 'seconds': 0.5}, reply=False)
        assert wait(lambda: diag_since(t2, DiagnosticStatus.ERROR,
                                       link_state='disconnected'), 1.0)
        assert wait(lambda: link()['reconnects'] == 1 and link()['link_state'] == 'ok', 5.0)
        spin_for(t2 + 1.0 - time.monotonic())

        # normal again, ~1 s: telemetry fresh (250 Hz), diagnostics OK with reconnects 1
        t3 = begin('recovered')
        durations['unplug'] = t3 - t2
        frames = link()['frames_ok']
        spin_for(1.0)
        assert link()['frames_ok'] - frames > 0.5 * 250
        assert wait(lambda: diag_since(t3, DiagnosticStatus.OK, link_state='ok',
                                       reconnects='1'), 3.0)
        durations['recovered'] = time.monotonic() - t3
        phase[0] = 'end'
        snap = link()
        assert snap['link_state'] == 'ok'
        assert snap['reconnects'] == 1 and snap['disconnects'] == 1
    finally:
        ex.shutdown()
        node.destroy_timer(timer)
        node.destroy_subscription(sub)
        node.destroy_node()
        emu.stop()

    print('\n50 Hz timer in the driver executor (250 Hz telemetry); target p99 < 5 ms:')
    for name in ('normal', 'stall', 'unplug', 'recovered'):
        periods, jit = _jitter_figures(stamps.get(name, []))
        print(f'  {name:9s} {durations[name]:5.2f} s  ticks {len(periods) + 1:3d}  jitter '
              f'p50 {statistics.median(jit):6.3f} ms  p99 {_pct(jit, 0.99):6.3f} ms  '
              f'max {jit[-1]:6.3f} ms  (p99 < 5 ms: {_pct(jit, 0.99) < 5.0})')
    for name in ('normal', 'stall', 'unplug', 'recovered'):
        periods, _ = _jitter_figures(stamps.get(name, []))
        expected = durations[name] / TIMER_PERIOD
        # fired about as often as expected: rcl skips missed periods (no catch-up
        # burst), so a late tick costs a tick or a few, never more
        assert 0.7 * expected <= len(periods) + 1 <= 1.1 * expected + 2, (name, expected)
        assert max(periods) < BLOCKED_GAP, (name, max(periods))
