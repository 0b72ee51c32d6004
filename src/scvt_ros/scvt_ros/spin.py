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
    node = executor = relay = None
    rc = 0
    try:
        node = node_factory()
        executor = make_executor(threads, executor_kind)
        executor.add_node(node)
        if threads > 1:
            relay = ClockRelay.attach(node)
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
            if relay is not None:
                relay.close()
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
        return WaitingMultiThreadedExecutor(num_threads=threads)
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


class WaitingMultiThreadedExecutor(MultiThreadedExecutor):
    """rclpy 7.1.6's MultiThreadedExecutor, except that a callback handed to a worker
    thread is not handed out again before that worker has taken it.

    The stock one keeps each new handler in its task list, and its wait
    (``_wait_for_ready_callbacks``) yields every listed task that is not executing yet
    before it waits: a handler still queued for a worker comes back without a wait, is
    queued again, and the spinning thread takes the GIL from the very worker that
    should run it (ros2/rclpy#1452; fixed upstream after Jazzy's 7.1.x, 9695271e /
    #1547). With a 1 kHz /clock (use_sim_time) the variator planner ran its 250 Hz tick
    at 14-197 per second with gaps of 0.1-0.86 s, the shift controller went to HOLD for
    a stale reference 1-8 times per mission, and 2 of 8 missions ended in a runaway;
    this executor alone: 102-190 ticks per second, gaps of at most 0.14 s, still 2 HOLDs
    per mission (the rest of the cure is ClockRelay, below); on the wall clock 245-250
    per second, gaps of at most 26 ms. Here a handler leaves the task list while it
    waits for its worker; a coroutine that suspends (awaits) goes back on the list when
    its worker lets go of it, to be resumed as before. Executors without the internals
    this relies on behave as the stock one.
    """

    def __init__(self, num_threads: int | None = None, **kwargs):
        super().__init__(num_threads=num_threads, **kwargs)
        self._own_queue = hasattr(self, '_tasks') and hasattr(self, '_tasks_lock')

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        if not self._own_queue:
            return super()._spin_once_impl(timeout_sec, wait_condition)
        from rclpy.executors import (ConditionReachedException, ShutdownException,
                                     TimeoutException)
        try:
            handler, entity, node = self.wait_for_ready_callbacks(
                timeout_sec, None, wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException,
                ConditionReachedException):
            return
        entry = None
        with self._tasks_lock:
            for i, listed in enumerate(self._tasks):
                if listed[0] is handler:
                    entry = self._tasks.pop(i)
                    break
        self._executor.submit(self._run_task, handler, entry)
        self._futures.append(handler)
        for future in self._futures[:]:
            if future.done():
                self._futures.remove(future)
                future.result()  # raise any exceptions

    def _run_task(self, task, entry) -> None:
        try:
            task()
        finally:
            if entry is not None and not task.done():
                # suspended (or taken by another worker meanwhile): listed again, and
                # the wait is woken to hand it out
                with self._tasks_lock:
                    self._tasks.append(entry)
                try:
                    self._guard.trigger()
                except Exception:  # noqa: BLE001 - executor shut down meanwhile
                    pass


class ClockRelay:
    """/clock for a node spun by a MultiThreadedExecutor, taken on a thread of its own.

    With use_sim_time, rclpy's TimeSource subscribes the node itself to /clock: at the
    plant's 1 kHz every message is one more pass of the node's executor, which for the
    MultiThreadedExecutor means a wait set built in Python and a thread-pool hand-off,
    under the GIL the node's own timers need (with WaitingMultiThreadedExecutor alone
    the planner's 250 Hz tick ran 102-190 times per second on /clock; with this relay
    too 158-200, gaps of at most 65 ms, no stale-reference HOLD in 5 missions, all
    complete: a ROS-time timer of 4 ms on a 1 ms /clock fires every 5 ms; CPU over the
    paper mission, planner 23-24 % and sequencer 14-15 % of a core against 34-65 % and
    43-70 % before, 2 runs each). Here a helper node (``_<name>_clock``, hidden) in the
    same process takes /clock with a SingleThreadedExecutor on its own thread and hands
    each message to the node's TimeSource, whose own subscription is dropped. The node's
    timers still wake only when due (rcl's clock-jump callback). A later
    ``use_sim_time`` change still switches the TimeSource (this relay forwards only while
    ROS time is active). ``attach`` returns None, and nothing changes, when the node is
    not on sim time or rclpy lacks the TimeSource internals this uses."""

    def __init__(self, node, time_source):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        self._ts = time_source
        self._helper = rclpy.create_node(f'_{node.get_name()}_clock',
                                         namespace=node.get_namespace(),
                                         context=node.context,
                                         start_parameter_services=False)
        self._helper.create_subscription(
            Clock, '/clock', self._on_clock,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(self._helper)
        # the node's own subscription goes, and does not come back on a use_sim_time change
        time_source._subscribe_to_clock_topic = lambda: None
        if time_source._clock_sub is not None:
            node.destroy_subscription(time_source._clock_sub)
            time_source._clock_sub = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='clock_relay', daemon=True)
        self._thread.start()

    @classmethod
    def attach(cls, node) -> 'ClockRelay | None':
        ts = getattr(node, '_time_source', None)
        if (ts is None or not ts.ros_time_is_active or not hasattr(ts, '_clock_sub')
                or not hasattr(ts, '_subscribe_to_clock_topic')):
            return None
        return cls(node, ts)

    def _on_clock(self, msg) -> None:
        if self._ts.ros_time_is_active:
            self._ts.clock_callback(msg)

    def _spin(self) -> None:
        while not self._stop.is_set() and self._executor.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - the context ended under us (shutdown)
                if self._stop.is_set() or not self._executor.context.ok():
                    return
                raise

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._helper.destroy_node()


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
