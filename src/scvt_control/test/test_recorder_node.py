"""The recorder node as a process: no message lost at 1 kHz, latched topics, clean
close on SIGINT/SIGTERM, bounded loss on SIGKILL, salvage of the remains."""
import os
import random
import signal
import time

import pytest

from scvt_control.testing import NodeProcess, free_domain_id

DOMAIN = free_domain_id()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

rclpy = pytest.importorskip('rclpy')
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from scvt_msgs.msg import MissionState, MotorState  # noqa: E402

from scvt_control.bag.storage import open_bag  # noqa: E402


@pytest.fixture(scope='module')
def node():
    rclpy.init()
    n = rclpy.create_node('recorder_test_publisher')
    yield n
    n.destroy_node()
    rclpy.try_shutdown()


def _start(tmp_path, name, *params):
    args = ['--ros-args', '-p', f'output:={tmp_path / name}', *sum((['-p', p] for p in params), [])]
    return NodeProcess('scvt_control', 'recorder', args, domain_id=DOMAIN, log_dir=str(tmp_path),
                       name=name)


def _out(proc):
    with open(proc.log_path, 'rb') as fh:
        return fh.read().decode('utf8', 'replace')


def _wait_subscribed(node, pub, proc, timeout=30.0):
    t0 = time.monotonic()
    while pub.get_subscription_count() == 0:
        assert proc.alive(), proc.output()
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
    from scvt_control.bag.salvage import main as salvage_main
    assert salvage_main([str(tmp_path / 'killed'), '-o', str(tmp_path / 'restored')]) == 0
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'restored']) as reader:
        conns = [c for c in reader.connections if c.topic == '/motor/state']
        cur = [reader.deserialize(r, c.msgtype).armature_current
               for c, _t, r in reader.messages(connections=conns)]
    assert cur == [float(k) for k in range(got)]


def test_sigterm_closes_and_existing_output_is_refused(tmp_path):
    proc = _start(tmp_path, 'term')
    assert proc.wait_for_output('recording to', timeout=30), proc.output()
    proc.signal(signal.SIGTERM)
    proc.proc.wait(15)
    rc = proc.stop()
    assert rc == 0, _out(proc)
    assert (tmp_path / 'term' / 'metadata.yaml').exists()
    again = _start(tmp_path, 'term')
    again.proc.wait(30)
    again.stop()
    out = _out(again)
    assert again.proc.returncode != 0
    assert 'exists already' in out and 'Traceback' not in out
