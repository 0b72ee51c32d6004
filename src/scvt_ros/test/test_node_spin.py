"""scvt_ros.spin.make_executor: which executor a node spins."""

import pytest

from mosts_testing import free_domain_id

DOMAIN = free_domain_id()

import rclpy  # noqa: E402
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor  # noqa: E402

from scvt_ros.spin import EXECUTOR_ENV, make_executor  # noqa: E402


@pytest.fixture
def ctx(monkeypatch):
    monkeypatch.delenv(EXECUTOR_ENV, raising=False)
    rclpy.init()
    yield
    rclpy.shutdown()


def _events_type():
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return None
    rclpy_ex = EventsExecutor()
    t = type(rclpy_ex)
    rclpy_ex.shutdown()
    return t


def test_kinds(ctx):
    ex = make_executor(4)
    assert isinstance(ex, MultiThreadedExecutor)
    ex.shutdown()
    ex = make_executor(1, 'single')
    assert type(ex) is SingleThreadedExecutor
    ex.shutdown()
    ev = _events_type()
    ex = make_executor(1, 'events')
    assert type(ex) is (ev or SingleThreadedExecutor)
    ex.shutdown()
    with pytest.raises(ValueError):
        make_executor(1, 'static')


def test_environment_overrides_single_threaded_nodes_only(ctx, monkeypatch):
    monkeypatch.setenv(EXECUTOR_ENV, 'single')
    ex = make_executor(1, 'events')
    assert type(ex) is SingleThreadedExecutor
    ex.shutdown()
    ex = make_executor(4, 'events')
    assert isinstance(ex, MultiThreadedExecutor)      # threads win: blocking goals
    ex.shutdown()
    if _events_type() is not None:
        monkeypatch.setenv(EXECUTOR_ENV, 'events')
        ex = make_executor(1, 'single')
        assert type(ex) is _events_type()
        ex.shutdown()
    monkeypatch.setenv(EXECUTOR_ENV, 'bogus')
    with pytest.raises(ValueError):
        make_executor(1)


def test_a_callback_queued_for_a_busy_worker_is_handed_out_once(ctx):
    """WaitingMultiThreadedExecutor: with every worker busy, a ready timer's callback
    waits in the pool's queue; the executor hands it out once and then waits, instead
    of handing the queued callback out again (rclpy 7.1.6's own executor, the same rig:
    7 hand-outs of the one callback in 13 passes)."""
    import threading
    import time

    from scvt_ros.spin import WaitingMultiThreadedExecutor
    node = rclpy.create_node('spin_queue_test')
    ex = WaitingMultiThreadedExecutor(num_threads=2)
    ex.add_node(node)
    release = threading.Event()
    ran = []
    try:
        for _ in range(2):                   # both workers held
            ex._executor.submit(release.wait, 5.0)
        submits = []
        real_submit = ex._executor.submit

        def counting(fn, *args, **kwargs):
            submits.append(fn)
            return real_submit(fn, *args, **kwargs)
        ex._executor.submit = counting
        node.create_timer(0.001, lambda: ran.append(time.monotonic()))
        passes = 0
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
            passes += 1
        assert len(submits) == 1, len(submits)
        assert passes <= 12, passes           # each pass waited (0.05 s), no busy loop
        assert not ran
        release.set()
        end = time.monotonic() + 5.0
        while not ran and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert ran, 'the queued callback never ran'
    finally:
        release.set()
        ex._executor.shutdown(wait=True)
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()


def test_clock_relay_drives_the_node_clock_and_its_timers(ctx):
    """ClockRelay: a node on sim time gets /clock through the relay's own thread (its own
    /clock subscription gone); its ROS-time timers fire as /clock advances; with
    use_sim_time switched off it is back on the system clock."""
    import time

    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from scvt_ros.spin import ClockRelay
    node = rclpy.create_node('relay_test',
                             parameter_overrides=[Parameter('use_sim_time', value=True)])
    source = rclpy.create_node('relay_test_clock_source')
    pub = source.create_publisher(Clock, '/clock', 10)
    relay = ClockRelay.attach(node)
    ex = MultiThreadedExecutor(num_threads=2)
    ex.add_node(node)
    try:
        assert relay is not None
        assert not [s for s in node.subscriptions if s.topic_name == '/clock']
        assert ClockRelay.attach(rclpy.create_node('relay_test_wall')) is None

        def publish(t):
            pub.publish(Clock(clock=Time(sec=int(t), nanosec=int(round((t % 1) * 1e9)))))
        end = time.monotonic() + 10.0
        while node.get_clock().now().nanoseconds < 100e9 and time.monotonic() < end:
            publish(100.0)
            ex.spin_once(timeout_sec=0.01)
        assert node.get_clock().now().nanoseconds == 100_000_000_000
        fired = []
        node.create_timer(0.5, lambda: fired.append(node.get_clock().now().nanoseconds))
        for k in range(1, 301):                 # 3 s of sim time in 10 ms steps
            publish(100.0 + 0.01 * k)
            ex.spin_once(timeout_sec=0.002)
        end = time.monotonic() + 5.0
        while node.get_clock().now().nanoseconds < 103e9 - 1 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        assert abs(node.get_clock().now().nanoseconds - 103e9) < 1e6
        assert 5 <= len(fired) <= 6, fired
        assert all(100.5e9 - 1 <= t <= 103e9 for t in fired), fired
        node.set_parameters([Parameter('use_sim_time', value=False)])
        publish(200.0)
        ex.spin_once(timeout_sec=0.05)
        assert abs(node.get_clock().now().nanoseconds * 1e-9 - time.time()) < 5.0
    finally:
        if relay is not None:
            relay.close()
        ex.shutdown(timeout_sec=1.0)
        source.destroy_node()
        node.destroy_node()
