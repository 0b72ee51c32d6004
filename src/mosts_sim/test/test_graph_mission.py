"""A short mission through the node graph on the simulated plant, five processes:
plant (mosts_sim) + shift_controller + variator_planner + pivot_sequencer (scvt_control)
+ this test (FollowMission client). A straight run and a 90 deg counter-clockwise pivot.

Tolerances are loose; no wall-clock timing asserted. The plant publishes /clock at half
real time and every node follows it. Opt-in (MOSTS_GRAPH_TEST=1): on the shared 2-core
machine with the other helpers' tests running (load average ~8) it passed 4 of 6 runs;
the failures were the controller going STALE (20-30 ms loop gaps) -> HOLD with the
variator off neutral at the end of the pivot, so the sequencer refused to switch.
"""
import math
import os
import threading
import time

import pytest

rclpy = pytest.importorskip('rclpy')
pytestmark = pytest.mark.skipif(os.environ.get('MOSTS_GRAPH_TEST') != '1',
                                reason='five-process graph test: set MOSTS_GRAPH_TEST=1')

from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402

import mosts_testing as testing  # noqa: E402
from scvt_msgs.action import FollowMission  # noqa: E402

ROOT = testing.workspace_root()
CFG = os.path.join(ROOT, 'config')
DOMAIN = testing.free_domain_id()
# half real time: headroom for five processes on a shared 2-core machine (sim time rules)
RTF = float(os.environ.get('MOSTS_GRAPH_RTF', '0.5'))

MISSION = """
name: graph_short
segments:
  - type: straight
    label: run
    distance: 2.0
    time: 3.0
  - type: pivot
    label: left
    angle_deg: 90
    direction: ccw
    time: 1.5
"""


def node(pkg, exe, *extra):
    return testing.NodeProcess(pkg, exe, ['--ros-args', '--params-file', os.path.join(CFG, 'mosts.yaml'),
                                          '--params-file', os.path.join(CFG, f'{exe}.yaml'), *extra],
                               domain_id=DOMAIN)


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def test_short_mission_through_the_graph():
    os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
    # the plant publishes /clock and every other node follows it (use_sim_time): on a
    # starved machine the simulation slows down and the whole graph with it
    sim = ('-p', 'use_sim_time:=true')
    procs = [node('mosts_sim', 'plant', '-p', 'plant:publish_clock:=true', '-p', f'plant:real_time_factor:={RTF}'),
             node('scvt_control', 'shift_controller', '-p', 'shift_controller:force_source:=state', *sim),
             node('scvt_control', 'pivot_sequencer', *sim),
             node('scvt_control', 'variator_planner', *sim)]
    rclpy.init()
    n = rclpy.create_node('graph_probe')
    odom = []
    n.create_subscription(Odometry, 'odom', lambda m: odom.append(m), qos_profile_sensor_data)
    from scvt_msgs.msg import ShiftControllerStatus
    status = []
    from scvt_msgs.msg import PivotSwitchCommand, PivotSwitchState
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    sw = []
    n.create_subscription(PivotSwitchState, 'pivot_switch/state', lambda m: sw.append(('S', m)), qos_profile_sensor_data)
    n.create_subscription(PivotSwitchCommand, 'pivot_switch/command', lambda m: sw.append(('C', m)),
                          QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
    n.create_subscription(ShiftControllerStatus, 'shift_controller/status', lambda m: status.append(m), qos_profile_sensor_data)
    client = ActionClient(n, FollowMission, 'follow_mission')
    ex = SingleThreadedExecutor()
    ex.add_node(n)
    stop = threading.Event()
    th = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)],
                          daemon=True)
    th.start()
    try:
        assert client.wait_for_server(timeout_sec=30), procs[3].output()
        end = time.monotonic() + 20
        while not odom and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(2.0)                       # let the sequencer see the switch state
        goal = client.send_goal_async(FollowMission.Goal(mission_yaml=MISSION))
        end = time.monotonic() + 15
        while not goal.done() and time.monotonic() < end:
            time.sleep(0.05)
        assert goal.done() and goal.result().accepted, procs[3].output()[-3000:]
        res = goal.result().get_result_async()
        end = time.monotonic() + 40 / RTF
        while not res.done() and time.monotonic() < end:
            time.sleep(0.1)
        assert res.done()
        r = res.result().result
        time.sleep(0.5)
        if os.environ.get('GRAPH_DEBUG') == 'switch':
            lastk = {}
            for kind, m in sw:
                st = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                if kind == 'C':
                    line = ('C', m.direction)
                else:
                    line = ('S', m.mode, m.motor_on, m.motor_direction, round(m.motor_current, 2), m.end_stop)
                if line != lastk.get(kind):
                    print(round(st, 3), *line)
                lastk[kind] = line
        if os.environ.get('GRAPH_DEBUG') == '1':
            for m in status[::max(1, len(status) // 60)]:
                print(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.state, m.reference_mode,
                      round(math.degrees(m.reference_angle), 3), round(math.degrees(m.variator_angle), 3),
                      round(m.shifting_force, 3), round(m.loop_period * 1e3, 2))
        o = odom[-1]
        x, y, yaw = o.pose.pose.position.x, o.pose.pose.position.y, yaw_of(o.pose.pose.orientation)
        print(f'mission: success={r.success} "{r.message}", {r.elapsed:.2f} s, {r.distance:.2f} m, '
              f'E = {r.energy:.1f} J; odom x {x:.3f} y {y:.3f} yaw {math.degrees(yaw):.1f} deg')
        assert r.success, r.message + procs[3].output()[-3000:]
        assert x == pytest.approx(2.0, abs=0.3) and abs(y) < 0.3
        assert math.degrees(yaw) == pytest.approx(90.0, abs=25.0)
        assert r.energy > 0
    finally:
        stop.set()
        th.join(2.0)
        client.destroy()
        n.destroy_node()
        rclpy.try_shutdown()
        rcs = [p.stop() for p in procs]
    assert rcs[0] == 0, open(procs[0].log_path).read()
