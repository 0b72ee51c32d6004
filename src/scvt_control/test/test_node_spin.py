"""scvt_control.nodes.spin.make_executor: which executor a node spins."""

import pytest

from scvt_control.testing import free_domain_id

DOMAIN = free_domain_id()

import rclpy  # noqa: E402
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor  # noqa: E402

from scvt_control.nodes.spin import EXECUTOR_ENV, make_executor  # noqa: E402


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
