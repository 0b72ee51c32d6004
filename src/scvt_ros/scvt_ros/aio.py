"""
Waiting without blocking: futures an action coroutine awaits on a single-threaded executor.

The executor keeps serving every other callback meanwhile.
"""
from __future__ import annotations

import multiprocessing
import signal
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
    process is spawned, not forked (a fork copies rclpy's and the middleware's threads
    in whatever state they are), and ignores SIGINT: the node decides when it ends. A
    timer of the node polls its pipe, so no thread waits. An exception raised by ``fn``
    is set on the future (awaiting it raises); a worker that dies without an answer sets
    a RuntimeError. Cancelling the future ends the process. ``fn``, its arguments and
    its result must pickle.
    """
    ctx = multiprocessing.get_context('spawn')
    receiver, sender = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_call, args=(sender, fn, args, kwargs), daemon=True)
    proc.start()
    sender.close()
    fut = Future()
    timer = None
    closed: list = []

    def check():
        ended = lambda: fut.done() or fut.cancelled()  # noqa: E731
        if not ended() and receiver.poll():
            try:
                ok, value = receiver.recv()
            except (EOFError, OSError):      # closed without an answer: it is ending
                closed.append(True)
            else:
                if ok:
                    fut.set_result(value)
                else:
                    fut.set_exception(value)
        # an answer sent just before the exit is read at the next tick
        if not ended() and not proc.is_alive() and (closed or not receiver.poll()):
            fut.set_exception(RuntimeError(
                f'the worker process ended without an answer (exit code {proc.exitcode})'))
        if ended():                      # an answer, or cancelled by the caller
            node.destroy_timer(timer)
            receiver.close()
            if proc.is_alive():
                proc.terminate()
            proc.join(0.0)
    timer = node.create_timer(poll, check)
    return fut


def _call(conn, fn: Callable, args: tuple, kwargs: dict) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        answer = (True, fn(*args, **kwargs))
    except Exception as exc:  # noqa: BLE001 - the caller gets it
        answer = (False, exc)
    conn.send(answer)
    conn.close()
