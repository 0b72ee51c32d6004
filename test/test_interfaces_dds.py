"""Every custom type of scvt_msgs crosses between two separate processes over DDS.

The workspace is built by `make setup` (which `make test` runs first); this test uses the
built interface package from the install space, a peer process that echoes every type,
and checks each field survives the round trip exactly (random values, NaN included).
"""
import math
import os
import random
import subprocess
import sys
import time

import pytest

from mosts_testing import call_service, free_domain_id, ros_env

HERE = os.path.dirname(os.path.abspath(__file__))

DOMAIN = free_domain_id()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)

import rclpy  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from mosts_testing.echo_interfaces import all_types  # noqa: E402


def _fill(msg, rng):
    """Random values in every field (recursively), including NaN in one float."""
    for fname, ftype in msg.get_fields_and_field_types().items():
        cur = getattr(msg, fname)
        if ftype in ('double', 'float'):
            setattr(msg, fname, rng.choice([rng.uniform(-1e3, 1e3), -1e300, 1e-300, math.nan]))
        elif ftype.startswith(('uint', 'int')):
            bits = int(''.join(c for c in ftype if c.isdigit()))
            lo, hi = (0, 2 ** bits - 1) if ftype.startswith('u') else (-2 ** (bits - 1), 2 ** (bits - 1) - 1)
            setattr(msg, fname, rng.randint(lo, hi))
        elif ftype == 'boolean':
            setattr(msg, fname, rng.random() < 0.5)
        elif ftype == 'string':
            setattr(msg, fname, ''.join(rng.choice('abcXYZ µθφ_-') for _ in range(rng.randint(0, 20))))
        elif hasattr(cur, 'get_fields_and_field_types'):
            _fill(cur, rng)
    return msg


def _equal(a, b):
    for fname in a.get_fields_and_field_types():
        x, y = getattr(a, fname), getattr(b, fname)
        if hasattr(x, 'get_fields_and_field_types'):
            if not _equal(x, y):
                return False
        elif isinstance(x, float):
            if not (x == y or (math.isnan(x) and math.isnan(y))):
                return False
        elif x != y:
            return False
    return True


@pytest.fixture(scope='module')
def peer():
    proc = subprocess.Popen([sys.executable, '-m', 'mosts_testing.echo_interfaces'],
                            env=ros_env(DOMAIN), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, start_new_session=True)
    yield proc
    proc.send_signal(2)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


@pytest.fixture(scope='module')
def node(peer):
    rclpy.init()
    n = rclpy.create_node('interface_roundtrip_test')
    yield n
    n.destroy_node()
    rclpy.shutdown()


def _spin_until(node, pred, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not pred():
        rclpy.spin_once(node, timeout_sec=0.05)
    return pred()


def test_filler_touches_every_field():
    """Guard for the test itself: filled messages differ from defaults in every field."""
    rng = random.Random(3)
    for name, cls in all_types():
        a, b = _fill(cls(), rng), cls()
        for fname, ftype in a.get_fields_and_field_types().items():
            if ftype == 'std_msgs/Header' or ftype in ('boolean',):
                continue
            assert not _equal_field(getattr(a, fname), getattr(b, fname)) or ftype.startswith(('uint', 'int')), (name, fname)


def _equal_field(x, y):
    if hasattr(x, 'get_fields_and_field_types'):
        return _equal(x, y)
    if isinstance(x, float) and math.isnan(x):
        return isinstance(y, float) and math.isnan(y)
    return x == y


def test_every_type_round_trips_between_processes(node):
    rng = random.Random(7)
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    types = all_types()
    assert len(types) >= 9 + 2 + 9
    got, sent, pubs = {}, {}, {}
    for name, cls in types:
        pubs[name] = node.create_publisher(cls, f'echo/in/{name}', qos)
        node.create_subscription(cls, f'echo/out/{name}',
                                 lambda m, n=name: got.setdefault(n, m), qos)
        sent[name] = _fill(cls(), rng)
    # wait for discovery of every echo subscriber, then publish until all came back
    assert _spin_until(node, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30), \
        'echo peer not discovered'
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and len(got) < len(types):
        for name, _ in types:
            if name not in got:
                pubs[name].publish(sent[name])
        _spin_until(node, lambda: len(got) == len(types), 0.5)
    missing = sorted(set(n for n, _ in types) - set(got))
    assert not missing, f'never came back: {missing}'
    for name, _ in types:
        assert _equal(sent[name], got[name]), f'{name} changed on the way'


def test_nan_field_survives(node):
    from scvt_msgs.msg import ScvtState
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    pub = node.create_publisher(ScvtState, 'echo/in/ScvtState', qos)
    node.create_subscription(ScvtState, 'echo/out/ScvtState', got.append, qos)
    m = ScvtState(input_force=float('nan'), output_force=float('inf'), variator_angle=0.25)
    assert _spin_until(node, lambda: pub.get_subscription_count() > 0, 20)
    deadline = time.monotonic() + 20
    while not got and time.monotonic() < deadline:
        pub.publish(m)
        _spin_until(node, lambda: bool(got), 0.3)
    assert got and math.isnan(got[0].input_force) and got[0].output_force == math.inf
    assert got[0].variator_angle == 0.25


def test_service_call_between_processes(node):
    from scvt_msgs.srv import SetPlantState
    cli = node.create_client(SetPlantState, 'echo/set_plant_state')
    resp = call_service(cli, SetPlantState.Request(variator_angle=0.125, x=1.5, yaw=-0.75),
                        lambda pred, t: _spin_until(node, pred, t), 20.0)
    assert resp.success and resp.message == '0.125 1.5 -0.75'


def test_graph_processes_talk_udp_not_shared_memory(node, peer):
    """The graph's processes run with the workspace's Fast DDS profile (UDP on loopback,
    no shared-memory transport: config/fastdds_localhost_udp.xml says why), and still
    talk to this one (the round trips above): the peer maps no Fast DDS shared memory."""
    from mosts_testing import dds_profile
    env = ros_env(DOMAIN)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == os.environ.get(
        'FASTRTPS_DEFAULT_PROFILES_FILE', dds_profile())
    if env['FASTRTPS_DEFAULT_PROFILES_FILE'] != dds_profile():
        pytest.skip('an own Fast DDS profile is set: ' + env['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert _spin_until(node, lambda: node.count_subscribers('echo/in/ScvtState') > 0, 20)
    maps = open(f'/proc/{peer.pid}/maps').read()
    assert '/dev/shm/fastrtps' not in maps
