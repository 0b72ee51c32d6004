"""
recorder: record the MOSTS graph's topics into a rosbag2 bag (MCAP + zstd, or sqlite3).

One node, named ``recorder``: thin shell around
:class:`mosts_analysis.bag.writer.BagRecorder`. It subscribes, on itself, to the topics
of ``topics`` (default: every recorded topic of the graph contract,
``scvt_core.interfaces.recorded_topics()``), each with the QoS of the contract
(``scvt_ros.qos.of``; keep-last ``queue_depth``) and raw (serialized CDR, never
deserialized), from the start: a latched topic's last message arrives whenever its
publisher comes up. A topic of ``topics`` outside the contract, and with
``all_topics`` every topic another node publishes, is subscribed once discovery (every
``discovery_period``) sees a publisher, with the QoS adapted to the publishers as
``ros2 bag record`` does. Each message is one callback that hands (receive time, bytes)
to the core; the log time is the system time at the callback, or the node clock with
use_sim_time. (rclpy 7.1's EventsExecutor fails on callbacks that take the message
info, so the middleware's receive stamp is not used.)

Every ``flush_period`` the pending chunk goes to disk, so a SIGKILL loses at most that
much (``bag_salvage`` makes a complete bag of the rest); SIGINT/SIGTERM record what is
queued and close the bag. An existing output is refused (exit code 2), parameters out of
range are refused at start-up (exit code 1) and when set.

Parameters (config/recorder.yaml): output, topics, all_topics, storage, compression,
flush_period, queue_depth, discovery_period.
"""
from __future__ import annotations

import importlib
import os
import time

from diagnostic_msgs.msg import DiagnosticArray
from mosts_analysis.bag.writer import BagRecorder, make_qos, RecorderError, select_topics
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from scvt_core import interfaces
from scvt_ros import qos
from scvt_ros.diagnostics import publish_status
from scvt_ros.spin import run_node, STARTUP_ERRORS

FLUSH_RANGE = (0.05, 60.0)


def _msg_class(msgtype: str):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _names(profile) -> tuple:
    """(reliability, durability) of an rclpy QoS profile, as the contract names them."""
    return ('reliable' if profile.reliability == ReliabilityPolicy.RELIABLE else 'best_effort',
            'transient_local' if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            else 'volatile')


def _range(lo, hi):
    return [FloatingPointRange(from_value=lo, to_value=hi)]


class Recorder(Node):

    def __init__(self):
        super().__init__('recorder')
        ro = {'read_only': True}
        self.declare_parameter('output', '', ParameterDescriptor(
            description='bag directory to create (must not exist); empty: '
                        'bags/mosts_<UTC time> in the working directory', **ro))
        self.declare_parameter('topics', interfaces.recorded_topics(), ParameterDescriptor(
            description='topics to record (relative names resolve in the node namespace); '
                        'default: the recorded topics of the graph contract', **ro))
        self.declare_parameter('all_topics', False, ParameterDescriptor(
            description='also record every topic another node publishes (ros2 bag '
                        'record -a)', **ro))
        self.declare_parameter('storage', 'mcap', ParameterDescriptor(
            description='storage plugin: mcap or sqlite3', **ro))
        self.declare_parameter('compression', 'zstd', ParameterDescriptor(
            description='MCAP chunk compression: zstd or none (sqlite3: none)', **ro))
        self.declare_parameter('flush_period', 1.0, ParameterDescriptor(
            description='period of making the bag durable; bounds what a crash loses [s]',
            floating_point_range=_range(*FLUSH_RANGE)))
        self.declare_parameter('queue_depth', 1000, ParameterDescriptor(
            description='subscription history depth (keep last) per topic', **ro,
            integer_range=[IntegerRange(from_value=1, to_value=100000)]))
        self.declare_parameter('discovery_period', 0.1, ParameterDescriptor(
            description='period of looking for publishers of topics outside the contract '
                        '[s]', **ro, floating_point_range=_range(0.01, 10.0)))
        gp = self.get_parameter
        self._depth = int(gp('queue_depth').value)
        self._all = bool(gp('all_topics').value)
        self._wanted = {self.resolve_topic_name(t) for t in gp('topics').value if t}
        if not self._wanted and not self._all:
            raise ValueError('topics is empty and all_topics is false: nothing to record')
        out = gp('output').value or os.path.join(
            'bags', time.strftime('mosts_%Y%m%d_%H%M%S', time.gmtime()))
        self.recorder = BagRecorder(out, storage=gp('storage').value,
                                    compression=gp('compression').value,
                                    flush_period=float(gp('flush_period').value),
                                    custom_data={'recorder': 'mosts_analysis/recorder'})
        try:
            self._start(float(gp('discovery_period').value))
        except BaseException:
            self.recorder.close()          # a valid (maybe empty) bag, never a broken one
            raise

    def _start(self, discovery_period: float):
        sim = bool(self.get_parameter('use_sim_time').value)
        clock = self.get_clock()
        self._now_ns = (lambda: clock.now().nanoseconds) if sim else time.time_ns
        self._subs: dict = {}
        self._refused: set = set()
        self._contract = {self.resolve_topic_name(t.name): t for t in interfaces.TOPICS}
        self._diag_pub = self.create_publisher(DiagnosticArray, interfaces.DIAGNOSTICS.name,
                                               qos.of(interfaces.DIAGNOSTICS))
        for name in sorted(self._wanted | ({n for n, t in self._contract.items() if t.recorded}
                                           if self._all else set())):
            t = self._contract.get(name)
            if t is not None:
                c = t.qos
                self._subscribe(name, t.type, qos.of(t, self._depth),
                                [(c.reliability, c.durability, 'keep_last', c.depth)])
        self._flush_timer = self.create_timer(self.recorder.flush_period, self._flush)
        self._diag_timer = self.create_timer(1.0, self._diagnostics)
        self._discover_timer = self.create_timer(discovery_period, self._discover)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        waiting = sorted(self._wanted - set(self._subs) - self._refused)
        self.get_logger().info(
            f'recording to {self.recorder.path} ({self.recorder.storage_name}, '
            f'{self.recorder.compression}): ' + ', '.join(sorted(self._subs))
            + (f'; once published: {", ".join(waiting)}' if waiting else '')
            + ('; and every other published topic' if self._all else '')
            + (f'; not recorded: {", ".join(sorted(self._refused))}' if self._refused else ''))
        self._discover()

    # -- subscriptions
    def _subscribe(self, name: str, msgtype: str, profile, offered) -> None:
        """
        Subscribe raw with ``profile``.

        ``offered``: the (reliability, durability[, history, depth]) of each publisher, for the
        bag's metadata.
        """
        try:
            cls = _msg_class(msgtype)
            if not self.recorder.can_record(msgtype):
                raise RecorderError(f'no message definition for {msgtype}')
        except (ImportError, AttributeError, ValueError, RecorderError) as exc:
            self.get_logger().warn(f'{name}: cannot record {msgtype}: {exc}')
            self._refused.add(name)
            return
        handle = self.recorder.add_topic(name, msgtype, [make_qos(*o) for o in offered])
        self._subs[name] = self.create_subscription(cls, name, self._callback(handle),
                                                    profile, raw=True)
        r, d = _names(profile)
        self.get_logger().info(f'subscribed to {name} [{msgtype}] ({r.replace("_", " ")}'
                               f'{", transient local" if d == "transient_local" else ""}, '
                               f'depth {profile.depth})')

    def _callback(self, handle):
        write, now = self.recorder.write_or_count, self._now_ns

        def on_message(data):
            write(handle, now(), data)
        return on_message

    def _discover(self):
        """Topics outside the contract: subscribed once another node publishes them."""
        pending = self._wanted - set(self._subs) - self._refused
        if not pending and not self._all:
            self._discover_timer.cancel()
            return
        graph = [(name, types, [(i.node_name, *_names(i.qos_profile))
                                for i in self.get_publishers_info_by_topic(name)])
                 for name, types in self.get_topic_names_and_types()
                 if name not in self._subs and name not in self._refused
                 and (self._all or name in pending)]
        for name, msgtype, chosen, offered, why in select_topics(graph, self.get_name()):
            if why:
                self.get_logger().warn(f'{name}: {why}')
                self._refused.add(name)
                continue
            self._subscribe(name, msgtype, qos.profile(interfaces.QoS(*chosen, self._depth)),
                            offered)

    # -- timers
    def _flush(self):
        try:
            self.recorder.flush()
        except Exception as exc:  # noqa: BLE001 - e.g. disk full: report, go on recording
            self.get_logger().error(f'flush failed: {exc}', throttle_duration_sec=5.0)

    def _diagnostics(self):
        st = self.recorder.status()
        publish_status(self, self._diag_pub, 'recorder: bag', st['path'],
                       'ok' if st['ok'] else 'error', st['message'], st['values'])

    def _on_parameters_set(self, params):
        for p in params:
            if p.name == 'flush_period':   # the range was checked by its descriptor
                self.recorder.flush_period = float(p.value)
                self._flush_timer.timer_period_ns = int(float(p.value) * 1e9)

    # -- the end (scvt_ros.spin.run_node)
    def safe_stop(self):
        """After SIGINT/SIGTERM run_node spins on a little: what is queued is recorded."""

    def close(self):
        if not self.recorder.closed:
            self.recorder.close()
            text = f'bag closed: {self.recorder.summary()}'
            if self.context.ok():
                self.get_logger().info(text)
            else:  # the context is gone already: rosout cannot take it
                print(f'[recorder] {text}', flush=True)

    def destroy_node(self):
        try:
            self.close()
        finally:
            super().destroy_node()


def main(args=None):
    """Record until SIGINT/SIGTERM; a bag that cannot be written ends it with code 2."""
    return run_node(Recorder, 'recorder', args, fatal={RecorderError: 2, **STARTUP_ERRORS})


if __name__ == '__main__':
    main()
