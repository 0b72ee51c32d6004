"""
scvt_ros.aio.in_process: work of seconds in a process of its own, awaited without a thread.

The node's executor keeps serving its callbacks while the worker runs; the answer, an
exception, a worker that dies and a cancelled future each end the wait the way the
caller can tell apart, and no worker outlives its future. The workers are functions
of the standard library, so the spawned process imports nothing of the test.
"""
import math
import os
import time

import pytest

rclpy = pytest.importorskip('rclpy')
# the imports after the guard are a sorted block of their own (I100 compares across the guard)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from scvt_ros.aio import in_process  # noqa: E402

DEADLINE = 60.0          # a spawned Python on a loaded machine starts in seconds


@pytest.fixture()
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    n = rclpy.create_node('aio_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(n)
    try:
        yield n, executor
    finally:
        executor.shutdown()
        n.destroy_node()
        rclpy.shutdown(context=context)


def _workers() -> list:
    """Return the pids of the scvt_ros.worker children of this process."""
    out = []
    for d in os.listdir('/proc'):
        try:
            with open(f'/proc/{d}/stat') as fh:
                stat = fh.read()
            with open(f'/proc/{d}/cmdline', 'rb') as fh:
                cmd = fh.read()
        except (OSError, ValueError):
            continue
        ppid = int(stat[stat.rindex(')') + 2:].split()[1])
        if ppid == os.getpid() and b'scvt_ros.worker' in cmd:
            out.append(int(d))
    return out


def _spin_until(executor, done, timeout=DEADLINE):
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


def test_the_answer_comes_back(node):
    n, executor = node
    fut = in_process(n, math.fsum, [1.0, 2.0, 3.5])
    assert _spin_until(executor, fut.done)
    assert fut.result() == 6.5


def test_the_executor_serves_other_callbacks_meanwhile(node):
    n, executor = node
    ticks = []
    n.create_timer(0.02, lambda: ticks.append(time.monotonic()))
    fut = in_process(n, time.sleep, 1.0)
    assert _spin_until(executor, fut.done)
    # the worker slept at least 1 s; a blocked executor would have ticked at most once
    assert len(ticks) >= 5, ticks


@pytest.mark.parametrize('fn,arg,error,match', [
    (math.sqrt, -1.0, ValueError, 'math domain error'),     # an exception of the work
    (os._exit, 3, RuntimeError, 'exit code 3'),             # a worker that dies
], ids=['exception', 'worker-dies'])
def test_a_failed_call_raises_from_the_future(node, fn, arg, error, match):
    n, executor = node
    fut = in_process(n, fn, arg)
    assert _spin_until(executor, fut.done)
    with pytest.raises(error, match=match):
        fut.result()


def test_cancelling_ends_the_worker(node):
    n, executor = node
    fut = in_process(n, time.sleep, 600.0)
    assert _spin_until(executor, lambda: bool(_workers()))
    fut.cancel()
    assert _spin_until(executor, lambda: not _workers(), 10.0), _workers()
    assert fut.cancelled() and fut.result() is None


def test_a_terminals_ctrl_c_does_not_reach_the_worker(node):
    n, executor = node
    fut = in_process(n, time.sleep, 1.0)
    assert _spin_until(executor, lambda: bool(_workers()))
    pid = _workers()[0]
    # a process group of its own (start_new_session): a terminal's Ctrl-C goes to the
    # foreground group (the node's), never to the worker
    assert os.getsid(pid) == pid and os.getpgid(pid) != os.getpgrp()
    assert _spin_until(executor, fut.done)
    assert fut.result() is None                  # time.sleep's answer
