"""Batched reception of high-rate topics, for nodes on a shared 2-core machine.

rclpy spends ~100 µs of executor overhead per callback; a node subscribing two 1 kHz
streams burns a third of a core on wake-ups alone. A :class:`Drain` keeps the
subscriptions on a companion node that is never added to an executor, and the owner
calls :meth:`Drain.drain` from a timer it already has (the control tick, a 100 Hz step):
every queued message is taken with ``take_message`` and handed to the same callback
an ordinary subscription would call, in arrival order. Latency is at most one period of
the owner's timer; nothing is lost while the queue depth covers one period.

Topic remappings given on the command line apply (they are global arguments); a
node-specific remap (``node:topic:=other``) would not reach the companion node.
"""
from __future__ import annotations

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

# Best effort (matches sensor-data publishers) with a queue deep enough for 0.2 s of a
# 1 kHz stream between two drains.
DRAINED_SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                                reliability=ReliabilityPolicy.BEST_EFFORT)
# Only the newest sample (the middleware drops the older ones, no Python work for them):
# for a node that judges the latest value at its own, lower rate (wheel speeds for the
# sequencer's 100 Hz state machine and the planner's 250 Hz switch checks).
LATEST_SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                               reliability=ReliabilityPolicy.BEST_EFFORT)


def _never_called(_msg):  # pragma: no cover - the companion node is never spun
    raise AssertionError('drained subscription callback called by an executor')


class Drain:
    """Subscriptions of ``owner`` whose messages are taken in batches by :meth:`drain`."""

    def __init__(self, owner):
        self._owner = owner
        self._node = rclpy.create_node(
            f'{owner.get_name()}_rx', context=owner.context, namespace=owner.get_namespace(),
            start_parameter_services=False, enable_rosout=False)
        self._subs = []   # (subscription, callback)

    def subscribe(self, msg_type, topic, callback, qos):
        sub = self._node.create_subscription(msg_type, topic, _never_called, qos)
        self._subs.append((sub, callback))
        return sub

    def drain(self, limit: int = 5000) -> int:
        """Take every queued message (at most ``limit`` per topic) and call back."""
        n = 0
        for sub, callback in self._subs:
            handle, mtype = sub.handle, sub.msg_type
            for _ in range(limit):
                with handle:
                    got = handle.take_message(mtype, False)
                if got is None:
                    break
                callback(got[0])
                n += 1
        return n

    def destroy(self) -> None:
        try:
            self._node.destroy_node()
        except Exception:  # noqa: BLE001 - context already shut down
            pass
