"""The recorder node as a process: no message lost at 1 kHz, latched topics, clean
close on SIGINT/SIGTERM, bounded loss on SIGKILL, salvage of the remains."""
import os
import random
import signal
import time

import pytest

from mosts_testing import NodeProcess, free_domain_id

DOMAIN = free_domain_id()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

rclpy = pytest.importorskip('rclpy')
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from scvt_msgs.msg import MissionState, MotorState, ScvtState, ShiftCommand  # noqa: E402

from mosts_analysis.bag.storage import open_bag  # noqa: E402


@pytest.fixture(scope='module')
def node():
    rclpy.init()
    n = rclpy.create_node('recorder_test_publisher')
    yield n
    n.destroy_node()
    rclpy.try_shutdown()


def _start(tmp_path, name, *params, node_name='recorder'):
    args = ['--ros-args', '-r', f'recorder:__node:={node_name}', '-p', f'output:={tmp_path / name}',
            *sum((['-p', p] for p in params), [])]
    return NodeProcess('mosts_analysis', 'recorder', args, domain_id=DOMAIN, log_dir=str(tmp_path),
                       name=name)


def _out(proc):
    with open(proc.log_path, 'rb') as fh:
        return fh.read().decode('utf8', 'replace')


def _wait_subscribed(node, pub, proc, topic='/motor/state', timeout=60.0):
    """Until THIS recorder process says it subscribed (a subscription count alone could
    come from another process) and the publisher sees it."""
    t0 = time.monotonic()
    while f'subscribed to {topic} ' not in _out(proc) or pub.get_subscription_count() == 0:
        assert proc.alive(), _out(proc)
        assert time.monotonic() - t0 < timeout, 'recorder did not subscribe'
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.3)


def _publish(node, pub, n, rate=1000.0, stop_at=None):
    t0 = time.monotonic()
    msg = MotorState()
    msg.header.frame_id = 'base_link'
    for k in range(n):
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.armature_voltage = 12.0
        msg.armature_current = float(k)
        msg.speed = 700.0
        pub.publish(msg)
        if stop_at is not None and time.monotonic() - t0 >= stop_at:
            return k + 1
        d = t0 + (k + 1) / rate - time.monotonic()
        if d > 0:
            time.sleep(d)
    return n


def test_records_every_message_at_1khz(node, tmp_path):
    latched = node.create_publisher(MissionState, 'mission/state', QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    m = MissionState()
    m.mission_name = 'latched-before-start'
    latched.publish(m)
    pub = node.create_publisher(MotorState, 'motor/state',
                                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    proc = _start(tmp_path, 'full')
    try:
        _wait_subscribed(node, pub, proc)
        n = _publish(node, pub, 5000)
        time.sleep(1.0)
    finally:
        rc = proc.stop()
        node.destroy_publisher(pub)
        node.destroy_publisher(latched)
    out = _out(proc)
    assert rc == 0, out
    assert 'Traceback' not in out
    bag = open_bag(tmp_path / 'full')
    assert not bag.issues, bag.issues
    assert bag.topics['/motor/state'].count == n == 5000
    assert bag.topics['/mission/state'].count >= 1          # latched sample arrived
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'full']) as reader:
        conns = [c for c in reader.connections if c.topic == '/motor/state']
        cur = [reader.deserialize(r, c.msgtype).armature_current
               for c, _t, r in reader.messages(connections=conns)]
    assert cur == [float(k) for k in range(5000)]             # in order, none lost


def test_sigkill_loses_at_most_the_flush_period_and_salvage_restores(node, tmp_path, capsys):
    flush = 0.5
    pub = node.create_publisher(MotorState, 'motor/state',
                                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    proc = _start(tmp_path, 'killed', f'flush_period:={flush}')
    try:
        _wait_subscribed(node, pub, proc)
        kill_after = random.uniform(1.5, 3.0)
        n_before_kill = _publish(node, pub, 100000, stop_at=kill_after)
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
          f'lost {lost} (= {lost / 1000.0:.3f} s at 1 kHz; flush period {flush} s)')
    # bound: one flush period plus scheduling slack of this loaded test machine
    assert lost <= (flush + 0.3) * 1000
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
        assert proc.wait_for_output('recording to', timeout=60), _out(proc)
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
        proc.signal(signal.SIGTERM)
        proc.proc.wait(30)
    finally:
        rc = proc.stop()
    assert rc == 0, _out(proc)
    assert 'Traceback' not in _out(proc)
    assert (tmp_path / 'term' / 'metadata.yaml').exists()
    again = _start(tmp_path, 'term')
    try:
        again.proc.wait(60)
    finally:
        again.stop()
    out = _out(again)
    assert again.proc.returncode != 0
    assert 'exists already' in out and 'Traceback' not in out


def test_three_1khz_streams_at_once(node, tmp_path):
    """scvt/state, motor/state and scvt/shift_command at 1 kHz each: none lost."""
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(MotorState, 'motor/state', qos),
            node.create_publisher(ScvtState, 'scvt/state', qos),
            node.create_publisher(ShiftCommand, 'scvt/shift_command', qos)]
    msgs = [MotorState(), ScvtState(), ShiftCommand()]
    proc = _start(tmp_path, 'three')
    n = 3000
    try:
        for p, topic in zip(pubs, ('/motor/state', '/scvt/state', '/scvt/shift_command')):
            _wait_subscribed(node, p, proc, topic)
        t0 = time.monotonic()
        for k in range(n):
            stamp = node.get_clock().now().to_msg()
            for p, m in zip(pubs, msgs):
                m.header.stamp = stamp
                p.publish(m)
            d = t0 + (k + 1) / 1000.0 - time.monotonic()
            if d > 0:
                time.sleep(d)
        time.sleep(1.0)
    finally:
        rc = proc.stop()
        for p in pubs:
            node.destroy_publisher(p)
    assert rc == 0, _out(proc)
    bag = open_bag(tmp_path / 'three')
    counts = {t: bag.topics[t].count for t in ('/motor/state', '/scvt/state',
                                                '/scvt/shift_command')}
    assert counts == dict.fromkeys(counts, n), counts
