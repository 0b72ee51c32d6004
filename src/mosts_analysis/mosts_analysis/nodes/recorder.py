"""recorder: record MOSTS topics into a rosbag2 bag (MCAP + zstd, or sqlite3).

Thin shell around :class:`mosts_analysis.bag.recorder.BagRecorder`. Topics are
discovered like ``ros2 bag record`` does: a topic is subscribed as soon as it has a
publisher, with QoS adapted to the publishers (reliable if every publisher is
reliable, else best effort; transient local if every publisher is, so latched
``mission/state`` and ``pivot_sequencer/state`` arrive), and a deep queue
(``queue_depth``) so a 1 kHz stream is not dropped while the bag flushes. Messages are
taken raw (serialized CDR, no deserialization) and written with the receive time as
log time. They are not dispatched one callback each through the executor (tens of
microseconds per message in rclpy): the subscriptions live on a helper node that is
never spun, and a timer drains every queue with ``take_message`` every
``drain_period`` (a few microseconds per message), so several 1 kHz streams keep up. Every ``flush_period`` the pending chunk goes to disk, so a SIGKILL loses at
most that much; SIGINT/SIGTERM close the bag cleanly.

Parameters (config/recorder.yaml): output, topics, all_topics, storage, compression,
flush_period, queue_depth, discovery_period, drain_period.
"""
from __future__ import annotations

import importlib
import os
import time

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from mosts_analysis.bag.recorder import BagRecorder, RecorderError, make_qos
from scvt_ros.spin import STARTUP_ERRORS, run_node

DEFAULT_TOPICS = [
    'scvt/state', 'motor/state', 'pivot_switch/state', 'odom', 'joint_states',
    'scvt/shift_command', 'scvt/shift_reference', 'shift_controller/status',
    'mission/state', 'pivot_sequencer/state', '/diagnostics',
]


def _msg_class(msgtype: str):
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _dur_ns(d) -> int:
    try:
        return int(d.nanoseconds)
    except AttributeError:
        return 9223372036854775807


def _to_bag_qos(q):
    return make_qos(int(q.reliability), int(q.durability), int(q.history), int(q.depth),
                    _dur_ns(q.deadline), _dur_ns(q.lifespan), int(q.liveliness),
                    _dur_ns(q.liveliness_lease_duration))


def _never_called(_msg):
    """Subscriptions on the taker node are drained by take_message, never spun."""


class Recorder(Node):
    def __init__(self):
        super().__init__('recorder')
        ro = dict(read_only=True)
        self.declare_parameter('output', '', ParameterDescriptor(
            description='bag directory to create (must not exist); empty: '
                        'bags/mosts_<UTC time> in the working directory', **ro))
        self.declare_parameter('topics', DEFAULT_TOPICS, ParameterDescriptor(
            description='topics to record (relative names resolve in the node namespace)',
            **ro))
        self.declare_parameter('all_topics', False, ParameterDescriptor(
            description='record every topic that has a publisher (like ros2 bag record -a)',
            **ro))
        self.declare_parameter('storage', 'mcap', ParameterDescriptor(
            description='storage plugin: mcap or sqlite3', **ro))
        self.declare_parameter('compression', 'zstd', ParameterDescriptor(
            description='MCAP chunk compression: zstd or none (sqlite3: none)', **ro))
        self.declare_parameter('flush_period', 1.0, ParameterDescriptor(
            description='period of making the bag durable; bounds what a crash loses [s]',
            floating_point_range=[FloatingPointRange(from_value=0.05, to_value=60.0)]))
        self.declare_parameter('queue_depth', 1000, ParameterDescriptor(
            description='subscription history depth (keep last) per topic', **ro,
            integer_range=[IntegerRange(from_value=1, to_value=100000)]))
        self.declare_parameter('discovery_period', 0.1, ParameterDescriptor(
            description='period of looking for new publishers [s]', **ro,
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=10.0)]))
        self.declare_parameter('drain_period', 0.005, ParameterDescriptor(
            description='period of draining the subscription queues [s]; queue_depth '
                        'must hold one period of the fastest topic', **ro,
            floating_point_range=[FloatingPointRange(from_value=0.0005, to_value=0.5)]))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        gp = self.get_parameter
        out = gp('output').value or os.path.join(
            'bags', time.strftime('mosts_%Y%m%d_%H%M%S', time.gmtime()))
        storage = gp('storage').value
        compression = gp('compression').value
        self._depth = int(gp('queue_depth').value)
        self._all = bool(gp('all_topics').value)
        self._wanted = {self.resolve_topic_name(t) for t in gp('topics').value if t}
        self.recorder = BagRecorder(out, storage=storage, compression=compression,
                                    flush_period=float(gp('flush_period').value),
                                    custom_data={'recorder': 'scvt_control/recorder'})
        try:
            self._setup_after_open(gp)
        except BaseException:
            self.recorder.close()          # a valid (maybe empty) bag, never a broken one
            raise

    def _setup_after_open(self, gp):
        self._subs = {}
        self._write_errors = 0
        self._last_error = ''
        # subscriptions live here; this node is never added to an executor
        self._taker = rclpy.create_node(f'{self.get_name()}_taker', context=self.context,
                                        namespace=self.get_namespace(),
                                        start_parameter_services=False,
                                        enable_rosout=False)
        self._use_receive_stamp = not self.get_parameter('use_sim_time').value
        self._unrecordable = set()
        self._received = 0
        self._t_diag = time.monotonic()
        self._n_diag = 0
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._discover_timer = self.create_timer(float(gp('discovery_period').value),
                                                 self._discover)
        self._flush_timer = self.create_timer(float(gp('flush_period').value), self._flush)
        self._drain_timer = self.create_timer(float(gp('drain_period').value), self._drain)
        self._diag_timer = self.create_timer(1.0, self._diagnostics)
        self.get_logger().info(
            f'recording to {self.recorder.path} ({self.recorder.storage_name}, '
            f'{self.recorder.compression}); topics: '
            + ('all' if self._all else ', '.join(sorted(self._wanted))))
        self._discover()

    def _on_set_parameters(self, params):
        for p in params:
            if p.name == 'flush_period':
                v = p.value
                if p.type_ != Parameter.Type.DOUBLE or not (0.05 <= v <= 60.0):
                    return SetParametersResult(successful=False,
                                               reason='flush_period must be 0.05..60 s')
        for p in params:
            if p.name == 'flush_period' and hasattr(self, 'recorder'):
                self.recorder.flush_period = float(p.value)
                self._flush_timer.cancel()
                self._flush_timer = self.create_timer(float(p.value), self._flush)
        return SetParametersResult(successful=True)

    # -- discovery
    def _discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._unrecordable:
                continue
            if not self._all and topic not in self._wanted:
                continue
            infos = [i for i in self.get_publishers_info_by_topic(topic)
                     if i.node_name != self.get_name() or topic != '/diagnostics']
            if not infos:
                continue
            if len(types) != 1:
                self.get_logger().warn(f'{topic}: several types {types}; not recorded')
                self._unrecordable.add(topic)
                continue
            msgtype = types[0]
            try:
                cls = _msg_class(msgtype)
                if not self.recorder.can_record(msgtype):
                    raise RecorderError(f'no message definition for {msgtype}')
            except (ImportError, AttributeError, ValueError, RecorderError) as exc:
                self.get_logger().warn(f'{topic}: cannot record {msgtype}: {exc}')
                self._unrecordable.add(topic)
                continue
            qs = [i.qos_profile for i in infos]
            reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in qs)
            latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in qs)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                             reliability=ReliabilityPolicy.RELIABLE if reliable
                             else ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                             else DurabilityPolicy.VOLATILE)
            handle = self.recorder.add_topic(topic, msgtype, [_to_bag_qos(q) for q in qs])
            sub = self._taker.create_subscription(cls, topic, _never_called, qos, raw=True)
            self._subs[topic] = (sub, handle)
            self.get_logger().info(
                f'subscribed to {topic} [{msgtype}] '
                f'({"reliable" if reliable else "best effort"}'
                f'{", transient local" if latched else ""}, depth {self._depth})')

    def _drain(self, limit: int = 20000):
        """Take every queued message of every subscription and write it.

        Log time: the middleware's receive stamp (system time); with use_sim_time the
        node clock at the drain (so all messages of one drain share it)."""
        write = self.recorder.write
        now = self.get_clock().now().nanoseconds
        use_rx = self._use_receive_stamp
        for sub, handle in self._subs.values():
            h = sub.handle
            mtype = sub.msg_type
            for _ in range(limit):
                with h:
                    got = h.take_message(mtype, True)
                if got is None:
                    break
                stamp = got[1].get('received_timestamp') if use_rx else None
                try:
                    write(handle, stamp or now, got[0])
                except Exception as exc:  # noqa: BLE001 - e.g. disk full: report, go on
                    self._write_errors += 1
                    self._last_error = f'{type(exc).__name__}: {exc}'
                    self.get_logger().error(f'write failed on {handle.name}: '
                                            f'{self._last_error}',
                                            throttle_duration_sec=1.0)

    def _flush(self):
        try:
            self.recorder.flush()
        except Exception as exc:  # noqa: BLE001
            self.get_logger().error(f'flush failed: {exc}')

    def _diagnostics(self):
        now = time.monotonic()
        n = self.recorder.message_count
        rate = (n - self._n_diag) / max(now - self._t_diag, 1e-9)
        self._t_diag, self._n_diag = now, n
        st = DiagnosticStatus(level=DiagnosticStatus.OK, name='recorder: bag',
                              message=f'recording {len(self._subs)} topics',
                              hardware_id=str(self.recorder.path))
        if self._write_errors:
            st.level = DiagnosticStatus.ERROR
            st.message = f'{self._write_errors} writes failed; last: {self._last_error}'

        st.values = [KeyValue(key='messages', value=str(n)),
                     KeyValue(key='rate', value=f'{rate:.1f}'),
                     KeyValue(key='flushes', value=str(self.recorder.flushes))]
        st.values += [KeyValue(key=t, value=str(h.count))
                      for t, h in sorted(self.recorder.topics.items())]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)

    def close(self):
        if not self.recorder.closed:
            try:
                self._drain()          # what is queued already is not lost
            except Exception:  # noqa: BLE001 - the context may be gone already
                pass
            n = self.recorder.message_count
            self.recorder.close()
            per = ', '.join(f'{t}: {h.count}' for t, h in sorted(self.recorder.topics.items()))
            text = f'bag closed: {self.recorder.path}, {n} messages ({per})'
            if self.context.ok():
                self.get_logger().info(text)
            else:  # the context is gone already: rosout cannot take it
                print(f'[recorder] {text}', flush=True)

    def destroy_node(self):
        try:
            self.close()
        finally:
            self._taker.destroy_node()
            super().destroy_node()


def main(args=None):
    """Record until SIGINT/SIGTERM; a bag that cannot be written ends it with code 2."""
    return run_node(Recorder, 'recorder', args, executor_kind='events',
                    fatal={RecorderError: 2, **STARTUP_ERRORS})


if __name__ == '__main__':
    main()
