"""
/diagnostics of the MOSTS nodes: one DiagnosticStatus per message, stamped and published.

A level is a DiagnosticStatus level or its name as the cores give it: 'ok', 'warn', 'error'.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ['LEVELS', 'publish_status']

LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
          'error': DiagnosticStatus.ERROR}


def publish_status(node, publisher, name: str, hardware_id: str, level, message: str,
                   values, stamp=None) -> None:
    """
    Publish one status on ``publisher`` (the node's /diagnostics).

    ``values``: (key, value) pairs or a mapping, written as strings. ``stamp``: a
    builtin_interfaces/Time, or the node's clock now.
    """
    items = values.items() if isinstance(values, dict) else values
    status = DiagnosticStatus(level=LEVELS.get(level, level), name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=str(k), value=str(v)) for k, v in items])
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = node.get_clock().now().to_msg() if stamp is None else stamp
    publisher.publish(arr)
