"""
rclpy QoS profiles of the graph contract (scvt_core.interfaces): one owner per QoS.

``publisher`` and ``subscription`` make a node's endpoint of a contract topic with its
name (``~/`` for the topics the node owns) and its QoS.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from scvt_core import interfaces

__all__ = ['profile', 'of', 'publisher', 'subscription']

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}


def profile(q: interfaces.QoS, depth: int | None = None) -> QoSProfile:
    """Return the QoSProfile of a contract QoS (``depth`` overrides its depth)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth or q.depth,
                      reliability=_RELIABILITY[q.reliability],
                      durability=_DURABILITY[q.durability])


def of(topic: interfaces.Topic, depth: int | None = None) -> QoSProfile:
    """Return the QoSProfile of a topic of the contract."""
    return profile(topic.qos, depth)


def publisher(node, msg_type, topic: interfaces.Topic):
    """Create ``node``'s publisher of a contract topic (its own name, its QoS)."""
    return node.create_publisher(msg_type, topic.own_name, of(topic))


def subscription(node, msg_type, topic: interfaces.Topic, callback):
    """Create ``node``'s subscription to a contract topic (its name, its QoS)."""
    return node.create_subscription(msg_type, topic.name, callback, of(topic))
