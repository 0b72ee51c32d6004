"""
Waiting without blocking: futures an action coroutine awaits on a single-threaded executor.

The executor keeps serving every other callback meanwhile.
"""
from __future__ import annotations

from typing import Callable

from rclpy.task import Future

__all__ = ['sleep', 'wait_until']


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
