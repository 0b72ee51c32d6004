"""
The recorder node as a process, on the graph's recorded topics.

One node in the graph, every message of the graph's recorded topics at their contract
rates, the contract's QoS, clean close on SIGTERM, bounded loss on SIGKILL and salvage of
the remains, parameters validated.
"""
import json
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time

from mosts_analysis.bag.storage import open_bag
from mosts_testing import free_domain_id, NodeProcess, ros_env
import pytest

DOMAIN = free_domain_id()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

rclpy = pytest.importorskip('rclpy')

from mosts_testing.ros_helpers import node_fixture  # noqa: E402, I100
from scvt_core import interfaces  # noqa: E402
from scvt_msgs.msg import MissionState, MotorState  # noqa: E402
from scvt_ros import qos  # noqa: E402

STREAM = Path(__file__).resolve().parents[1] / 'bench' / 'contract_stream.py'
RATE = 250.0                        # motor/state in the contract
assert interfaces.MOTOR_STATE.rate == f'{RATE:g} Hz'


node = node_fixture('recorder_test_publisher')


def _start(tmp_path, name, *params, node_name='recorder'):
    # as `ros2 launch` names a node: the process-wide __node remap
    args = ['--ros-args', '-r', f'__node:={node_name}', '-p', f'output:={tmp_path / name}',
            *sum((['-p', p] for p in params), [])]
    return NodeProcess('mosts_analysis', 'recorder', args, domain_id=DOMAIN,
                       log_dir=str(tmp_path), name=name)


def _spin_until(node, pred, timeout, proc=None):
    deadline = time.monotonic() + timeout
    while not pred():
        if proc is not None:
            assert proc.alive(), proc.output()
        assert time.monotonic() < deadline, 'timed out'
        rclpy.spin_once(node, timeout_sec=0.05)


def _recorder_subs(node, topic):
    return [i for i in node.get_subscriptions_info_by_topic(topic) if i.node_name == 'recorder']


def _others(node):
    return sorted((n, ns) for n, ns in node.get_node_names_and_namespaces()
                  if n != node.get_name())


def test_one_node_records_every_message_at_the_contract_rates(node, tmp_path):
    latched = node.create_publisher(MissionState, interfaces.MISSION_STATE.name,
                                    qos.of(interfaces.MISSION_STATE))
    latched.publish(MissionState(mission_name='latched-before-start'))
    proc = _start(tmp_path, 'full')
    try:
        assert proc.wait_for_output('recording to', timeout=60), proc.output()
        # `ros2 node list`: the recorder is one node, and the only one of its process
        _spin_until(node, lambda: _others(node), 30, proc)
        time.sleep(1.0)
        rclpy.spin_once(node, timeout_sec=0.1)
        assert _others(node) == [('recorder', '/')]
        # each subscription with the QoS of its topic in the contract
        for t, want in (('/scvt/state', interfaces.SCVT_STATE),
                        ('/mission/state', interfaces.MISSION_STATE),
                        ('/odom', interfaces.ODOM)):
            _spin_until(node, lambda: _recorder_subs(node, t), 30, proc)
            (info,) = _recorder_subs(node, t)
            prof = qos.of(want)
            assert (info.qos_profile.reliability, info.qos_profile.durability) == \
                (prof.reliability, prof.durability), t
        stream = subprocess.run(
            [sys.executable, str(STREAM), '--seconds', '4', '--wait-subscribers', '60',
             '--json'], capture_output=True, text=True, env=ros_env(DOMAIN), timeout=120)
        assert stream.returncode == 0, stream.stderr
        doc = json.loads(stream.stdout.splitlines()[-1])
        time.sleep(0.5)
        proc.signal(signal.SIGTERM)
        proc.proc.wait(30)
    finally:
        rc = proc.stop()
        node.destroy_publisher(latched)
    out = proc.output()
    assert rc == 0, out
    assert 'Traceback' not in out
    bag = open_bag(tmp_path / 'full')
    assert not bag.issues, bag.issues
    published = doc['published']
    assert published['/motor/state'] >= 0.8 * RATE * 4
    got = {t: bag.topics[t].count if t in bag.topics else 0 for t in published}
    own = got.pop('/diagnostics') - published.pop('/diagnostics')
    assert own >= 1                  # the stream's and the recorder's own diagnostics
    # latched: the test's message from before the start, then the stream's
    assert got.pop('/mission/state') == published.pop('/mission/state') + 1
    assert got == published
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'full']) as reader:
        conns = [c for c in reader.connections if c.topic == '/motor/state']
        cur = [reader.deserialize(r, c.msgtype).armature_current
               for c, _t, r in reader.messages(connections=conns)]
    assert cur == [float(k) for k in range(len(cur))]           # in order, none lost


def _publish(node, pub, rate, stop_at):
    t0 = time.monotonic()
    msg = MotorState()
    k = 0
    while time.monotonic() - t0 < stop_at:
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.armature_current = float(k)
        pub.publish(msg)
        k += 1
        d = t0 + k / rate - time.monotonic()
        if d > 0:
            time.sleep(d)
    return k


def test_sigkill_loses_at_most_the_flush_period_and_salvage_restores(node, tmp_path):
    flush = 0.5
    pub = node.create_publisher(MotorState, interfaces.MOTOR_STATE.name,
                                qos.of(interfaces.MOTOR_STATE))
    proc = _start(tmp_path, 'killed', f'flush_period:={flush}')
    try:
        assert proc.wait_for_output('recording to', timeout=60), proc.output()
        _spin_until(node, lambda: pub.get_subscription_count() > 0, 60, proc)
        time.sleep(0.5)
        kill_after = random.uniform(1.5, 3.0)
        n_before_kill = _publish(node, pub, RATE, kill_after)
        proc.signal(signal.SIGKILL)
        proc.proc.wait(10)
    finally:
        proc.stop()
        node.destroy_publisher(pub)
    assert proc.proc.returncode == -signal.SIGKILL
    assert not (tmp_path / 'killed' / 'metadata.yaml').exists()
    bag = open_bag(tmp_path / 'killed')
    got = bag.topics['/motor/state'].count if '/motor/state' in bag.topics else 0
    lost = n_before_kill - got
    print(f'SIGKILL after {kill_after:.2f} s: published {n_before_kill}, on disk {got}, '
          f'lost {lost} (= {lost / RATE:.3f} s at {RATE:g} Hz; flush period {flush} s)')
    assert got > 0
    # bound: one flush period plus scheduling slack of this loaded test machine
    assert lost <= (flush + 0.3) * RATE
    from mosts_analysis.bag.salvage import main as salvage_main
    assert salvage_main([str(tmp_path / 'killed'), '-o', str(tmp_path / 'restored')]) == 0
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'restored']) as reader:
        conns = [c for c in reader.connections if c.topic == '/motor/state']
        cur = [reader.deserialize(r, c.msgtype).armature_current
               for c, _t, r in reader.messages(connections=conns)]
    assert cur == [float(k) for k in range(got)]


def test_parameters_validated_sigterm_closes_existing_output_refused(node, tmp_path):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    # a node name of its own: a recorder SIGKILLed by an earlier test can leave its
    # services in DDS discovery for a while, and a request to that ghost never returns
    proc = _start(tmp_path, 'term', node_name='recorder_param_test')
    try:
        assert proc.wait_for_output('recording to', timeout=60), proc.output()
        client = AsyncParameterClient(node, 'recorder_param_test')
        assert client.wait_for_services(timeout_sec=30.0)
        results = []
        for value in (-1.0, 1000.0, 0.25):
            fut = client.set_parameters([Parameter('flush_period', value=value)])
            rclpy.spin_until_future_complete(node, fut, timeout_sec=20.0)
            results.append(fut.result().results[0])
        assert [r.successful for r in results] == [False, False, True]
        assert 'flush_period' in results[0].reason
        fut = client.set_parameters([Parameter('storage', value='sqlite3')])   # read-only
        rclpy.spin_until_future_complete(node, fut, timeout_sec=20.0)
        assert not fut.result().results[0].successful
        fut = client.get_parameters(['flush_period'])
        rclpy.spin_until_future_complete(node, fut, timeout_sec=20.0)
        assert fut.result().values[0].double_value == 0.25
        proc.signal(signal.SIGTERM)
        proc.proc.wait(30)
    finally:
        rc = proc.stop()
    out = proc.output()
    assert rc == 0, out
    assert 'Traceback' not in out and 'bag closed' in out
    assert (tmp_path / 'term' / 'metadata.yaml').exists()
    assert open_bag(tmp_path / 'term').issues == []
    for name, params, code, reason in (
            ('term', (), 2, 'exists already'),
            ('range', ('flush_period:=1000.0',), 1, 'flush_period'),
            ('storage', ('storage:=tape',), 2, 'storage must be one of')):
        bad = _start(tmp_path, name, *params, node_name=f'recorder_{name}')
        try:
            bad.proc.wait(60)
        finally:
            bad.stop()
        out = bad.output()
        assert bad.proc.returncode == code, out
        assert reason in out and 'Traceback' not in out
    assert not (tmp_path / 'range').exists() and not (tmp_path / 'storage').exists()


def test_all_topics_records_a_topic_outside_the_contract(node, tmp_path):
    """
    With all_topics, a topic outside the contract is recorded once another node publishes it.

    A topic the contract does not know is subscribed once another node publishes it, with the
    QoS of its publisher, beside the contract's topics.
    """
    from std_msgs.msg import String
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    pub = node.create_publisher(String, 'chatter', QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    proc = _start(tmp_path, 'all', 'all_topics:=true', 'topics:=[motor/state]',
                  node_name='recorder_all')
    try:
        assert proc.wait_for_output('subscribed to /chatter ', timeout=60), proc.output()
        _spin_until(node, lambda: pub.get_subscription_count() > 0, 30, proc)
        for k in range(20):
            pub.publish(String(data=f'hello {k}'))
            time.sleep(0.01)
        time.sleep(1.0)
    finally:
        rc = proc.stop()
        node.destroy_publisher(pub)
    assert rc == 0, proc.output()
    assert 'subscribed to /chatter [std_msgs/msg/String] (reliable, transient local' \
        in proc.output()
    bag = open_bag(tmp_path / 'all')
    assert bag.topics['/chatter'].count == 20
    assert '/motor/state' in bag.topics and '/scvt/state' in bag.topics
