"""
Waiting without blocking: futures an action coroutine awaits on a single-threaded executor.

The executor keeps serving every other callback meanwhile.
"""
from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
import tempfile
from typing import Callable

from rclpy.task import Future

__all__ = ['sleep', 'wait_until', 'in_process']


def sleep(node, seconds: float) -> Future:
    """Return a future done ``seconds`` from now on the node's clock (a one-shot timer)."""
    fut = Future()
    timer = None

    def fire():
        node.destroy_timer(timer)
        if not fut.done():
            fut.set_result(True)
    timer = node.create_timer(max(seconds, 1e-4), fire)
    return fut


async def wait_until(node, predicate: Callable[[], bool], timeout: float,
                     period: float = 0.05) -> bool:
    """Return True as soon as ``predicate()`` is, False after ``timeout`` seconds (node clock)."""
    clock = node.get_clock()
    deadline = clock.now().nanoseconds + int(timeout * 1e9)
    while not predicate():
        if clock.now().nanoseconds >= deadline:
            return predicate()
        await sleep(node, period)
    return True


def in_process(node, fn: Callable, *args, poll: float = 0.05, **kwargs) -> Future:
    """
    Return a future of ``fn(*args, **kwargs)``, computed in a process of its own.

    For work of seconds (an optimisation) that would otherwise hold the executor. The
    worker (:mod:`scvt_ros.worker`) is a new Python process, not a fork (a fork copies
    rclpy's and the middleware's threads in whatever state they are), in a process group of
    its own, so a terminal's Ctrl-C reaches the node only and the node decides when the
    worker ends. A timer of the node reads its answer without waiting, so no thread
    waits. An exception raised by ``fn`` is set on the future (awaiting it raises); a
    worker that ends without an answer sets a RuntimeError. Cancelling the future ends
    the worker. ``fn``, its arguments and its result must pickle.
    """
    fd, path = tempfile.mkstemp(prefix='scvt_worker_', suffix='.pickle')
    with os.fdopen(fd, 'wb') as fh:
        pickle.dump((fn, args, kwargs), fh)
    proc = subprocess.Popen([sys.executable, '-m', 'scvt_ros.worker', path],
                            stdout=subprocess.PIPE, start_new_session=True)
    os.set_blocking(proc.stdout.fileno(), False)
    fut = Future()
    timer = None
    answer: list = []
    eof: list = []

    def read() -> None:
        while not eof:
            try:
                data = os.read(proc.stdout.fileno(), 65536)
            except BlockingIOError:
                return
            if data:
                answer.append(data)
            else:
                eof.append(True)

    def check():
        ended = lambda: fut.done() or fut.cancelled()  # noqa: E731
        if not ended():
            read()
            if eof and proc.poll() is not None:
                try:
                    ok, value = pickle.loads(b''.join(answer))
                except Exception:  # noqa: BLE001 - no (whole) answer
                    ok, value = False, RuntimeError(
                        'the worker process ended without an answer (exit code '
                        f'{proc.returncode})')
                if ok:
                    fut.set_result(value)
                else:
                    fut.set_exception(value)
        if ended():                      # an answer, or cancelled by the caller
            node.destroy_timer(timer)
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            proc.stdout.close()
            with contextlib.suppress(FileNotFoundError):     # the worker removes it
                os.unlink(path)
    timer = node.create_timer(poll, check)
    return fut
