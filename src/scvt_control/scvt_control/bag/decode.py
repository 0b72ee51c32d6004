"""Decode the topics of a :class:`~.storage.RawBag`: bulk (fixed layout) or generic.

Pure Python (numpy + rosbags typesys/serde), no rclpy. Types come from the definitions
embedded in the bag (so a bag from any recorder decodes without type registration);
for a bag without definitions the Jazzy store plus scvt_msgs is used. A topic whose
definition cannot be parsed (e.g. the service-event channels ``ros2 bag record -a``
writes in Jazzy) is skipped and named in ``skipped``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rosbags.typesys import Stores, get_typestore

from . import fastcdr
from .types import make_typestore, types_from_schema

__all__ = ['TopicArrays', 'BagDecoder']


@dataclass
class TopicArrays:
    topic: str
    msgtype: str
    columns: dict                       # path -> ndarray
    log_time: np.ndarray                # int64 ns, receive time
    method: str                         # 'bulk' | 'generic'
    count: int
    failed: int = 0
    note: str = ''

    def __getitem__(self, path):
        return self.columns[path]

    def stamp_ns(self) -> np.ndarray:
        sec = np.asarray(self.columns['header.stamp.sec'], dtype=np.int64)
        nsec = np.asarray(self.columns['header.stamp.nanosec'], dtype=np.int64)
        return sec * 1_000_000_000 + nsec


@dataclass
class BagDecoder:
    bag: object                         # RawBag
    skipped: dict = field(default_factory=dict)    # topic -> reason
    store: object = None
    fallback: object = None

    def __post_init__(self):
        self.store = get_typestore(Stores.EMPTY)
        self._known: dict = {}
        for name, rt in sorted(self.bag.topics.items()):
            if rt.serialization_format not in ('cdr', ''):
                self.skipped[name] = f'serialization {rt.serialization_format!r} is not CDR'
                continue
            if not rt.schema_encoding or not rt.schema_data:
                continue                                   # fallback store later
            try:
                typs = types_from_schema(rt.msgtype, rt.schema_encoding, rt.schema_data)
                if rt.msgtype not in typs:
                    raise ValueError(f'definition does not define {rt.msgtype}')
                new = {k: v for k, v in typs.items() if k not in self.store.fielddefs}
                self.store.register(new)
                self.store.generate_msgdef(rt.msgtype, ros_version=2)
                self._known[name] = self.store
            except Exception as exc:  # noqa: BLE001
                self.skipped[name] = str(exc).splitlines()[0] if str(exc) else repr(exc)

    def _store_for(self, topic):
        if topic in self._known:
            return self._known[topic]
        rt = self.bag.topics[topic]
        if self.fallback is None:
            self.fallback = make_typestore()
        if rt.msgtype in self.fallback.fielddefs:
            return self.fallback
        raise KeyError(f'no definition of {rt.msgtype} in the bag or the typestore')

    def available(self, topic) -> bool:
        return topic in self.bag.topics and topic not in self.skipped

    def decode(self, topic: str, paths=None, generic: bool = False,
               progress=None) -> TopicArrays:
        """Columns ``paths`` of every message on ``topic`` (all fields if None)."""
        rt = self.bag.topics[topic]
        if topic in self.skipped:
            raise KeyError(f'{topic}: {self.skipped[topic]}')
        store = self._store_for(topic)
        log_time = rt.log_times()
        note = ''
        if not generic and rt.count:
            try:
                first = rt.pieces[[len(p) > 0 for p in rt.pieces].index(True)]
                layout = fastcdr.compile_layout(store, rt.msgtype, first.message(0))
                rec = fastcdr.decode_fixed(layout, rt.pieces)
                n = rec.size
                idx = sorted({0, n // 3, (2 * n) // 3, n - 1})
                samples = []
                pos = 0
                for p in rt.pieces:
                    for k in idx:
                        if pos <= k < pos + len(p):
                            samples.append((k, p.message(k - pos)))
                    pos += len(p)
                fastcdr.verify_layout(store, layout, rec, samples)
                names = layout.dtype.names
                want = names if paths is None else paths
                cols = {}
                for pth in want:
                    if pth in names:
                        col = rec[pth]
                        cols[pth] = (np.char.decode(col, 'utf8', 'replace').astype(object)
                                     if col.dtype.kind == 'S' else np.array(col))
                    else:
                        raise fastcdr.LayoutError(f'field {pth} not in the fixed layout')
                if progress is not None:
                    progress(n)
                return TopicArrays(topic, rt.msgtype, cols, log_time, 'bulk', n)
            except fastcdr.LayoutError as exc:
                note = f'generic path: {exc}'
            except Exception as exc:  # noqa: BLE001 - never lose data to the fast path
                note = f'generic path: {type(exc).__name__}: {exc}'
        if paths is None:
            raise ValueError('generic decode needs explicit paths')
        cols = fastcdr.decode_generic(store, rt.msgtype, rt, list(paths), progress)
        failed = cols.pop('__failed__')
        n = rt.count - failed
        if failed:
            # keep log times aligned with the decoded rows: decode them again per message
            keep = []
            for k, (_t, raw) in enumerate(rt.iter_messages()):
                try:
                    store.deserialize_cdr(raw, rt.msgtype)
                    keep.append(k)
                except Exception:  # noqa: BLE001
                    pass
            log_time = log_time[np.asarray(keep, dtype=np.int64)]
        return TopicArrays(topic, rt.msgtype, cols, log_time, 'generic', n, failed, note)
