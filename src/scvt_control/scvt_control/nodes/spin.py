"""One ``main()`` for the graph's rclpy nodes: Ctrl-C and SIGTERM end a node cleanly.

Why not ``rclpy.spin(node)`` with rclpy's own signal handling (rclpy 7.1.6, Jazzy):
its handler shuts the context down from the signal and Python then raises
KeyboardInterrupt at whatever bytecode the main thread is running. Inside the executor
building its wait set that surfaces as RCLError ("the given context is not valid"); inside
a ``with lock:`` or a thread-pool submit it can leave a lock held; and a node cannot send
a last safe command from ``destroy_node`` because the context is already gone. Here a
signal only sets a flag; the spin loop checks it at least every ``poll`` seconds (in rcl_wait
the GIL is free, Python runs the handler when the wait returns), then the node is
destroyed while the context still works, then the context is shut down (goal loops that
check ``rclpy.ok()`` end).

A node that does not end within ``exit_timeout`` seconds of the signal writes every
thread's stack to stderr (its log) and exits with code 1 (``faulthandler``, a C watchdog
thread: it works while the interpreter waits on a stuck worker thread at exit). At any
time ``kill -USR1 <pid>`` writes the stacks without stopping the node.
"""
from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
import time
from typing import Callable, Mapping

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.signals import SignalHandlerOptions

# start-up errors that end a node with a one-line fatal log (no traceback), and the code
STARTUP_ERRORS: Mapping[type, int] = {ValueError: 1, ParameterException: 1}


def run_node(node_factory: Callable[[], object], name: str, args=None, *,
             threads: int = 1, executor_kind: str = 'single',
             fatal: Mapping[type, int] = STARTUP_ERRORS,
             poll: float = 0.1, goal_timeout: float = 2.0, exit_timeout: float = 5.0) -> int:
    """Create the node, spin it until SIGINT/SIGTERM (or the context ends), clean up.

    ``threads`` > 1 spins a MultiThreadedExecutor with that many workers (nodes with
    nested actions), else the executor ``executor_kind`` names (see make_executor). An
    exception of a type in ``fatal`` (raised while creating the node or from a callback)
    is logged as FATAL in one line and gives its exit code; any other exception
    propagates (a traceback: a bug). Returns the exit code (0 after a signal).

    A node with action goals that run for a while may define ``begin_shutdown()`` (called
    once on the signal: end the goals, command the safe state) and ``goals_active()``
    (True while a goal callback runs): the executor goes on spinning, at most
    ``goal_timeout`` seconds, until the goals have ended and their results went out.
    """
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop = threading.Event()

    def _on_signal(_signum, _frame):
        stop.set()

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = executor = None
    rc = 0
    try:
        node = node_factory()
        executor = make_executor(threads, executor_kind)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=poll)
        if rclpy.ok():
            _finish_goals(node, executor, goal_timeout)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except tuple(fatal) as exc:
        rclpy.logging.get_logger(name).fatal(str(exc))
        rc = next(code for kind, code in fatal.items() if isinstance(exc, kind))
    finally:
        # from here on the node must end: a stuck thread is reported, not waited for
        faulthandler.dump_traceback_later(exit_timeout, exit=True, file=sys.stderr)
        try:
            if executor is not None:
                _stop_executor(executor)
            if node is not None:
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
    return rc


EXECUTOR_ENV = 'MOSTS_EXECUTOR'


def make_executor(threads: int = 1, kind: str = 'single'):
    """The executor a node spins: a MultiThreadedExecutor for ``threads`` > 1, else
    ``kind`` ('single': rclpy's SingleThreadedExecutor; 'events': rclpy's EventsExecutor,
    rclpy.experimental since 7.1.4, its wait and timers in C++). The environment variable
    MOSTS_EXECUTOR (single | events) overrides ``kind`` for every single-threaded node
    (benchmarks). An rclpy without the EventsExecutor gets the SingleThreadedExecutor.

    Why events for the 1 kHz nodes: the SingleThreadedExecutor rebuilds its wait set in
    Python at every wake-up. Over the paper mission (sim graph, 2 runs each, alternated)
    the shift controller took 31-34 % of a core with it against 45-50 %, the recorder
    15-16 % against 20-23 %, the plant 30 % against 32-35 %; loop period and latency
    were the same within the (slowed) machine's noise.
    """
    if threads > 1:
        return MultiThreadedExecutor(num_threads=threads)
    kind = os.environ.get(EXECUTOR_ENV) or kind
    if kind not in ('single', 'events'):
        raise ValueError(f'executor kind must be single or events, got {kind!r}')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:              # rclpy < 7.1.4
            return SingleThreadedExecutor()
        return EventsExecutor()
    return SingleThreadedExecutor()


def _stop_executor(executor) -> None:
    """No more callbacks, and the running ones finished, before the node is destroyed (a
    callback still running then fails on a destroyed handle: 'exception never retrieved'
    at exit). rclpy 7.1.6's Executor.shutdown does not wait for them (its
    wait is skipped once the flag is set) and MultiThreadedExecutor never shuts its
    thread pool down (fixed upstream by ros2/rclpy#1309): done here."""
    # (called from the thread that spun: nothing new is dispatched meanwhile) first the
    # workers finish; a finished callback triggers the executor's guard condition, which
    # Executor.shutdown destroys
    pool = getattr(executor, '_executor', None)      # MultiThreadedExecutor's workers
    if pool is not None and hasattr(pool, 'shutdown'):
        pool.shutdown(wait=True)
    executor.shutdown(timeout_sec=1.0)


def _finish_goals(node, executor, timeout: float) -> None:
    """Let a node end its running goals (results and a safe command still go out)."""
    begin = getattr(node, 'begin_shutdown', None)
    active = getattr(node, 'goals_active', None)
    if begin is None:
        return
    begin()
    if active is None:
        return
    deadline = time.monotonic() + timeout
    while active() and time.monotonic() < deadline and rclpy.ok():
        executor.spin_once(timeout_sec=0.02)
    # the action server sends the result after the goal callback returned
    settle = time.monotonic() + 0.1
    while time.monotonic() < settle and rclpy.ok():
        executor.spin_once(timeout_sec=0.02)
