#!/usr/bin/env python3
"""
Publish the graph's recorded topics at their contract rates (a stand-in for the graph).

Every topic of ``scvt_core.interfaces.recorded_topics()`` whose message type is installed
is published with the contract's QoS (``scvt_ros.qos.of``) at the rate the contract
gives (``250 Hz``, ``50 Hz and at each change``, ...; topics without a rate in Hz at
1 Hz). motor/state carries its sequence number in ``armature_current`` (0, 1, 2, ...)
so a reader can tell which messages it lost.

    python contract_stream.py --seconds 20 [--wait-subscribers 30] [--json]

With ``--wait-subscribers S`` it first waits up to S seconds until every publisher has
a subscriber, then 1 s more, before it counts. It prints ``streaming`` when it starts,
and at the end one JSON line: {"published": {topic: count}, "seconds": ..., "skipped":
{topic: reason}} (``--json``), else a table.
"""
from __future__ import annotations

import argparse
import importlib
import json
import re
import sys
import time

__all__ = ['contract_rate', 'streamed_topics', 'main']


def contract_rate(topic) -> float:
    """Return the rate [Hz] of a contract topic (its rate text's leading number; 1 Hz if none)."""
    m = re.match(r'\s*([0-9]+(?:\.[0-9]*)?)\s*Hz', topic.rate)
    return float(m.group(1)) if m else 1.0


def streamed_topics():
    """
    Return the recorded topics whose message type is installed, and the others.

    [(contract topic, message class)] of the recorded topics, and {name: reason} of those whose
    type is not installed.
    """
    from scvt_core import interfaces  # noqa: PLC0415
    out, skipped = [], {}
    for name in interfaces.recorded_topics():
        t = interfaces.topic(name)
        pkg, kind, cls = t.type.split('/')
        try:
            out.append((t, getattr(importlib.import_module(f'{pkg}.{kind}'), cls)))
        except (ImportError, AttributeError) as exc:
            skipped[name] = f'{t.type}: {exc}'
    return out, skipped


def _message(cls, joint_names):
    msg = cls()
    if cls.__name__ == 'JointState':
        msg.name = list(joint_names)
        msg.position = [0.0] * len(joint_names)
        msg.velocity = [0.0] * len(joint_names)
    return msg


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='contract_stream',
                                 description=__doc__.strip().split('\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--wait-subscribers', type=float, default=0.0)
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)

    import rclpy  # noqa: PLC0415
    from scvt_core import interfaces  # noqa: PLC0415
    from scvt_ros import qos  # noqa: PLC0415
    from scvt_ros.spin import make_executor  # noqa: PLC0415

    rclpy.init()
    node = rclpy.create_node('contract_stream')
    topics, skipped = streamed_topics()
    pubs = {t.name: (node.create_publisher(cls, t.name, qos.of(t)),
                     _message(cls, interfaces.JOINT_NAMES)) for t, cls in topics}
    counts = dict.fromkeys(pubs, 0)
    clock = node.get_clock()

    def publish(names):
        stamp = clock.now().to_msg()
        for name in names:
            pub, msg = pubs[name]
            if hasattr(msg, 'header'):
                msg.header.stamp = stamp
            if name == interfaces.MOTOR_STATE.name:
                msg.armature_current = float(counts[name])
            pub.publish(msg)
            counts[name] += 1

    groups: dict = {}
    for t, _cls in topics:
        groups.setdefault(contract_rate(t), []).append(t.name)
    ex = make_executor()
    ex.add_node(node)
    deadline = time.monotonic() + a.wait_subscribers
    while a.wait_subscribers and time.monotonic() < deadline and not all(
            p.get_subscription_count() > 0 for p, _m in pubs.values()):
        ex.spin_once(timeout_sec=0.05)
    settle = time.monotonic() + (1.0 if a.wait_subscribers else 0.0)
    while time.monotonic() < settle:
        ex.spin_once(timeout_sec=0.05)
    # the timers start together: every topic is published from the first period on
    timers = [node.create_timer(1.0 / rate, lambda names=names: publish(names))
              for rate, names in sorted(groups.items())]
    print('streaming', flush=True)
    t0 = time.monotonic()
    end = t0 + a.seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))
    for tm in timers:
        tm.cancel()
    elapsed = time.monotonic() - t0
    # let the last messages leave before the publishers go
    t_out = time.monotonic() + 0.5
    while time.monotonic() < t_out:
        ex.spin_once(timeout_sec=0.05)
    resolved = {node.resolve_topic_name(n): c for n, c in counts.items()}
    if a.json:
        print(json.dumps({'published': resolved, 'seconds': elapsed, 'skipped': skipped}),
              flush=True)
    else:
        for name, c in sorted(resolved.items()):
            print(f'{name:<28} {c:7d}  {c / elapsed:8.1f} Hz')
        for name, why in sorted(skipped.items()):
            print(f'{name:<28} not published: {why}')
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
