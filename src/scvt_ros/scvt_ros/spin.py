"""
The one ``main()`` of every MOSTS node: one single-threaded executor, and a safe stop.

The node stops safely on Ctrl-C or SIGTERM. As ``demo_nodes_py``'s mains, with two
differences. rclpy's own signal handler shuts the context down from the signal, after
which a node can no longer end its goals or send a last safe command; here a signal
completes a future the executor spins until (and wakes it). Then the node's
``safe_stop()`` (if it has one) ends its goals and commands the safe state while the
executor still runs, at most ``goal_timeout`` seconds (``stopped()`` tells when it is
done), and only then is the node destroyed and the context shut down. The executor spins
until that future, with a finite timeout, never in a loop of ``spin_once``: while a
coroutine awaits (an action goal), rclpy 7.1's EventsExecutor returns from ``spin_once``
at once, a busy loop (ros2/rclpy#1405, fixed by ros2/rclpy#1469 after Jazzy's 7.1.6), and
without a timeout its ``spin_until_future_complete`` does not notice the future complete.

The executor is rclpy's EventsExecutor (rclpy.experimental, Jazzy's rclpy >= 7.1.4:
its wait set, timers and dispatch in C++), else the SingleThreadedExecutor. Every callback
of the graph is non-blocking (action goals are coroutines), so one thread serves a node.
Measured (docs/benchmarks.md): a timer tick costs about 50 us of CPU on the
EventsExecutor against about 400 us on the SingleThreadedExecutor.

A node that has not ended ``exit_timeout`` seconds after the signal writes every
thread's stack to its log and exits 1 (faulthandler); ``kill -USR1 <pid>`` writes them
at any time.
"""
from __future__ import annotations

import faulthandler
import signal
import sys
import time
from typing import Callable, Mapping

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

__all__ = ['run_node', 'run_nodes', 'make_executor', 'STARTUP_ERRORS']

# start-up errors that end a node with a one-line fatal log (no traceback), and the code
STARTUP_ERRORS: Mapping[type, int] = {ValueError: 1, ParameterException: 1}


def make_executor(context=None):
    """Return rclpy's EventsExecutor where this rclpy has it, else the SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:                  # rclpy < 7.1.4
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def run_node(node_factory: Callable[[], object], name: str, args=None, *,
             before_spin: Callable[[object], None] | None = None, **kwargs) -> int:
    """
    Create the node, spin it until SIGINT/SIGTERM (or the context ends), stop it safely.

    An exception of a type in ``fatal`` (raised while creating the node or from a
    callback) is logged as FATAL in one line and gives its exit code; any other
    exception propagates (a traceback: a bug). ``before_spin(node)`` runs once the node
    is in the executor (a lifecycle node's autostart). Returns the exit code (0 after a
    signal).
    """
    return run_nodes(lambda: (node_factory(),), name, args,
                     before_spin=(None if before_spin is None
                                  else lambda nodes: before_spin(nodes[0])), **kwargs)


def run_nodes(nodes_factory: Callable[[], tuple], name: str, args=None, *,
              fatal: Mapping[type, int] = STARTUP_ERRORS, poll: float = 0.1,
              goal_timeout: float = 2.0, exit_timeout: float = 5.0,
              before_spin: Callable[[tuple], None] | None = None) -> int:
    """
    As :func:`run_node`, for several nodes of one process in one executor.

    ``nodes_factory()`` returns the nodes; on a signal each node's ``safe_stop()`` runs
    in that order, then the executor spins until every node is ``stopped()``.
    """
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop = Future()
    executor = None

    def _on_signal(_signum, _frame):
        if not stop.done():
            stop.set_result(True)
        if executor is not None:
            executor.wake()

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes: tuple = ()
    rc = 0
    try:
        nodes = tuple(nodes_factory())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        # the signal handler runs between two callbacks: a timer makes sure there is one
        nodes[0].create_timer(poll, lambda: None)
        if before_spin is not None:
            before_spin(nodes)
        while not stop.done() and rclpy.ok():
            executor.spin_until_future_complete(stop, timeout_sec=1.0)
        if rclpy.ok():
            _safe_stop(nodes, executor, goal_timeout)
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
                executor.shutdown()
            for node in nodes:
                node.destroy_node()
        finally:
            rclpy.try_shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
    return rc


def _safe_stop(nodes: tuple, executor, timeout: float) -> None:
    """
    Call each node's safe_stop() (end the goals, command the safe state), then spin.

    Spin until each says stopped() and the action results went out, at most ``timeout``
    seconds.
    """
    stoppable = [n for n in nodes if getattr(n, 'safe_stop', None) is not None]
    if not stoppable:
        return
    for node in stoppable:
        node.safe_stop()
    checks = [getattr(n, 'stopped', lambda: True) for n in stoppable]
    done, started, settled = Future(), time.monotonic(), []

    def check():
        now = time.monotonic()
        if done.done() or not (all(c() for c in checks) or now - started >= timeout):
            return
        # the action server sends a result after the goal's coroutine returned: 0.1 s more
        settled.append(now)
        if now - settled[0] >= 0.1:
            done.set_result(True)
    timer = nodes[0].create_timer(0.02, check)
    deadline = time.monotonic() + timeout + 0.5
    # a signal handled between two spins stops rclpy 7.1.6's EventsExecutor while it is
    # not spinning, and the next spin returns at once: spin again until done or deadline
    # (a timeout never below 0, which the SingleThreadedExecutor takes as none)
    while not done.done() and time.monotonic() < deadline:
        executor.spin_until_future_complete(
            done, timeout_sec=max(0.0, deadline - time.monotonic()))
    nodes[0].destroy_timer(timer)
