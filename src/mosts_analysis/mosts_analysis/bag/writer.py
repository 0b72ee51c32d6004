"""
Recorder core: writes serialized CDR messages into a rosbag2 bag (rosbags Writer).

Pure Python, no rclpy: the recorder node (``mosts_analysis.nodes.recorder``) subscribes
(raw) and hands (topic, receive time, bytes) to :class:`BagRecorder`; the QoS it offers
a topic it found by discovery comes from :func:`adapted_qos`, its diagnostics from
:meth:`BagRecorder.status`.

Format: rosbag2 metadata version 9, MCAP storage with zstd chunk compression (or
sqlite3), full message definitions (ros2msg with dependencies) and type hashes
embedded, so Foxglove, PlotJuggler, ``mcap`` and rosbags' AnyReader read our custom
types without registration.

Crash safety. rosbags writes metadata.yaml and the MCAP summary only on close, keeps
MCAP chunks of 1 MiB in memory and keeps sqlite3 in one transaction until close. So
:meth:`BagRecorder.flush` (called every ``flush_period``, default 1 s) closes the
pending MCAP chunk and flushes the file (sqlite3: commits), which bounds what a
SIGKILL loses to one flush period; ``bag_salvage`` turns the unclosed recording into
a complete bag. This uses rosbags internals (McapWriter.chunk / close_chunk / bio,
Sqlite3Writer.conn) of the pinned version: :func:`check_rosbags_internals` verifies
them and the recorder refuses to start (with the reason) if they changed.
"""
from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import time

from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from .types import ensure_type, make_typestore

__all__ = ['BagRecorder', 'RecorderError', 'check_rosbags_internals', 'PINNED_ROSBAGS',
           'make_qos', 'adapted_qos', 'select_topics', 'STORAGES', 'COMPRESSIONS']

PINNED_ROSBAGS = '0.11.9'
STORAGES = ('mcap', 'sqlite3')
COMPRESSIONS = ('zstd', 'none')


class RecorderError(RuntimeError):
    """The recording cannot be started or continued (message says why)."""


def check_rosbags_internals() -> None:
    """Raise RecorderError if the rosbags internals flush() relies on are missing."""
    from importlib.metadata import version  # noqa: PLC0415

    from rosbags.rosbag2.storage_mcap import McapWriter  # noqa: PLC0415
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer  # noqa: PLC0415

    have = version('rosbags')
    for name in ('close_chunk', 'write', 'close'):
        if not callable(getattr(McapWriter, name, None)):
            raise RecorderError(f'rosbags {have}: McapWriter.{name} missing '
                                f'(recorder written against {PINNED_ROSBAGS})')
    import inspect  # noqa: PLC0415
    src = inspect.getsource(McapWriter.__init__)
    if 'self.chunk' not in src or 'self.bio' not in src:
        raise RecorderError(f'rosbags {have}: McapWriter has no chunk/bio attributes')
    src = inspect.getsource(Sqlite3Writer.__init__)
    if 'self.conn' not in src:
        raise RecorderError(f'rosbags {have}: Sqlite3Writer has no conn attribute')


def make_qos(reliability='reliable', durability='volatile', history='keep_last', depth=10,
             deadline_ns=None, lifespan_ns=None, liveliness='automatic',
             lease_ns=None) -> Qos:
    """Make a rosbags Qos from names / numbers (rmw enum values also accepted)."""
    def enum(E, v):
        if isinstance(v, int):
            return E(v)
        return E.__members__[str(v).upper()]
    inf = 9223372036854775807

    def tm(ns):
        ns = inf if ns is None else int(ns)
        if ns >= inf or ns < 0:
            return QosTime(9223372036, 854775807)
        return QosTime(*divmod(ns, 1_000_000_000))
    return Qos(enum(QosHistory, history), int(depth), enum(QosReliability, reliability),
               enum(QosDurability, durability), tm(deadline_ns), tm(lifespan_ns),
               enum(QosLiveliness, liveliness), tm(lease_ns), False)


def adapted_qos(offered) -> tuple:
    """
    Return the (reliability, durability) names that hear every publisher of a topic.

    These are the names a subscription takes, as ``ros2 bag record`` adapts them: reliable only
    if every publisher is reliable, transient local only if every publisher is. ``offered``: one
    (reliability, durability) pair of names per publisher.
    """
    offered = list(offered)
    reliable = bool(offered) and all(r == 'reliable' for r, _d in offered)
    latched = bool(offered) and all(d == 'transient_local' for _r, d in offered)
    return ('reliable' if reliable else 'best_effort',
            'transient_local' if latched else 'volatile')


def select_topics(graph, own_node: str) -> list:
    """
    Select what a recorder subscribes to of the topics discovery found.

    ``graph``: [(name, [types], [(publisher node, reliability, durability), ...])]. A
    topic is taken once another node than ``own_node`` publishes it: (name, msgtype,
    (reliability, durability) to subscribe with, [(reliability, durability) offered],
    ''), or refused with a reason in the last place: (name, '', None, [], reason).
    """
    out = []
    for name, types, pubs in graph:
        offered = [(r, d) for node, r, d in pubs if node != own_node]
        if not offered:
            continue                  # no publisher yet (or only this recorder)
        if len(types) != 1:
            out.append((name, '', None, [], f'several types {list(types)}; not recorded'))
            continue
        out.append((name, types[0], adapted_qos(offered), offered, ''))
    return out


@dataclass
class _Topic:
    name: str
    msgtype: str
    connection: object
    count: int = 0


class BagRecorder:
    """Write raw CDR messages of any number of topics into one bag."""

    def __init__(self, path, storage: str = 'mcap', compression: str = 'zstd',
                 flush_period: float = 1.0, typestore=None, custom_data: dict | None = None):
        if storage not in STORAGES:
            raise RecorderError(f'storage must be one of {STORAGES}, got {storage!r}')
        if compression not in COMPRESSIONS:
            raise RecorderError(f'compression must be one of {COMPRESSIONS}, got {compression!r}')
        if storage == 'sqlite3' and compression != 'none':
            compression = 'none'          # rosbags' sqlite3 has no storage compression
        if not (flush_period > 0):
            raise RecorderError('flush_period must be > 0')
        check_rosbags_internals()
        self.path = Path(path)
        if self.path.exists():
            raise RecorderError(f'{self.path} exists already; not overwriting')
        self.storage_name = storage
        self.compression = compression
        self.flush_period = float(flush_period)
        self.store = typestore or make_typestore()
        self.writer = Writer(self.path, version=9,
                             storage_plugin=StoragePlugin.MCAP if storage == 'mcap'
                             else StoragePlugin.SQLITE3)
        if compression == 'zstd':
            self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for k, v in (custom_data or {}).items():
            self.writer.set_custom_data(str(k), str(v))
        try:
            self.writer.open()
        except Exception as exc:  # noqa: BLE001
            raise RecorderError(f'cannot create bag {self.path}: {exc}') from None
        self.topics: dict = {}
        self._last_flush = time.monotonic()
        self.flushes = 0
        self.closed = False
        self.write_errors = 0
        self.last_error = ''
        self._status_at = (time.monotonic(), 0)

    # -- topics
    def can_record(self, msgtype: str) -> bool:
        return ensure_type(self.store, msgtype)

    def add_topic(self, topic: str, msgtype: str, offered_qos=()) -> _Topic:
        if topic in self.topics:
            return self.topics[topic]
        if not ensure_type(self.store, msgtype):
            raise RecorderError(f'{topic}: no message definition for {msgtype}')
        conn = self.writer.add_connection(topic, msgtype, typestore=self.store,
                                          offered_qos_profiles=list(offered_qos))
        t = _Topic(topic, msgtype, conn)
        self.topics[topic] = t
        # make the schema/channel records durable at once
        self.flush()
        return t

    # -- data
    def write(self, topic: _Topic | str, log_time_ns: int, data) -> None:
        if self.closed:
            raise RecorderError('bag is closed')
        t = self.topics[topic] if isinstance(topic, str) else topic
        self.writer.write(t.connection, int(log_time_ns), data)
        t.count += 1

    def write_or_count(self, topic: _Topic, log_time_ns: int, data) -> bool:
        """
        Write like :meth:`write`, but count a failure instead of raising it.

        A failure (disk full, closed bag) is counted and kept in ``last_error`` instead of
        raised: a recorder goes on with the other messages.
        """
        try:
            self.write(topic, log_time_ns, data)
            return True
        except Exception as exc:  # noqa: BLE001 - reported through status()
            self.write_errors += 1
            self.last_error = f'{topic.name}: {type(exc).__name__}: {exc}'
            return False

    def status(self, now: float | None = None) -> dict:
        """
        Return the diagnostics of the recording.

        They are ok, message, and (key, value) pairs (messages, rate since the last call, flushes,
        then the count of each topic by name).
        """
        now = time.monotonic() if now is None else now
        n = self.message_count
        t_prev, n_prev = self._status_at
        self._status_at = (now, n)
        rate = (n - n_prev) / max(now - t_prev, 1e-9)
        ok = self.write_errors == 0
        message = (f'recording {len(self.topics)} topics' if ok else
                   f'{self.write_errors} writes failed; last: {self.last_error}')
        values = [('messages', str(n)), ('rate', f'{rate:.1f}'),
                  ('flushes', str(self.flushes))]
        values += [(name, str(t.count)) for name, t in sorted(self.topics.items())]
        return {'ok': ok, 'message': message, 'path': str(self.path), 'values': values}

    def summary(self) -> str:
        """One line: where the bag is and how many messages of each topic it holds."""
        per = ', '.join(f'{t}: {h.count}' for t, h in sorted(self.topics.items()))
        return f'{self.path}, {self.message_count} messages ({per})'

    def maybe_flush(self, now: float | None = None) -> bool:
        now = time.monotonic() if now is None else now
        if now - self._last_flush >= self.flush_period:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Make everything written so far durable against a crash of this process."""
        st = self.writer.storage
        if st is None:
            return
        if self.storage_name == 'mcap':
            if st.chunk.bio.tell():
                st.close_chunk()
            st.bio.flush()
        else:
            st.conn.commit()
        self._last_flush = time.monotonic()
        self.flushes += 1

    def fsync(self) -> None:
        st = self.writer.storage
        if st is not None and self.storage_name == 'mcap':
            st.bio.flush()
            os.fsync(st.bio.fileno())

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.writer.close()
