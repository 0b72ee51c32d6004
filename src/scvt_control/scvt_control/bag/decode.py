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
                cols, n, how = _bulk(store, rt, paths)
                if progress is not None:
                    progress(n)
                return TopicArrays(topic, rt.msgtype, cols, log_time, how, n)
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


MAX_LAYOUT_GROUPS = 64


def _columns(rec, names, want):
    cols = {}
    for pth in want:
        if pth not in names:
            raise fastcdr.LayoutError(f'field {pth} not in the fixed layout')
        col = rec[pth]
        cols[pth] = (np.char.decode(col, 'utf8', 'replace').astype(object)
                     if col.dtype.kind == 'S' else np.array(col))
    return cols


def _verify(store, layout, rec, pieces):
    n = rec.size
    idx = sorted({0, n // 3, (2 * n) // 3, n - 1})
    samples = []
    pos = 0
    for p in pieces:
        for k in idx:
            if pos <= k < pos + len(p):
                samples.append((k, p.message(k - pos)))
        pos += len(p)
    fastcdr.verify_layout(store, layout, rec, samples)


def _bulk(store, rt, paths):
    """Bulk decode: one fixed layout, or -- when sizes differ (strings of varying
    length) -- one layout per message size, scattered back into message order."""
    from .storage import Piece  # noqa: PLC0415
    pieces = [p for p in rt.pieces if len(p)]
    sizes = np.concatenate([p.lengths for p in pieces])
    usizes = np.unique(sizes)
    if usizes.size == 1:
        layout = fastcdr.compile_layout(store, rt.msgtype, pieces[0].message(0))
        rec = fastcdr.decode_fixed(layout, pieces)
        _verify(store, layout, rec, pieces)
        names = layout.dtype.names
        return _columns(rec, names, names if paths is None else paths), rec.size, 'bulk'
    if paths is None or usizes.size > MAX_LAYOUT_GROUPS:
        raise fastcdr.LayoutError(f'{usizes.size} different message sizes')
    buf_id = np.concatenate([np.full(len(p), k) for k, p in enumerate(pieces)])
    offs = np.concatenate([p.offsets for p in pieces])
    lts = np.concatenate([p.log_time for p in pieces])
    n = sizes.size
    cols = {}
    for size in usizes.tolist():
        sel = np.nonzero(sizes == size)[0]
        sub = []
        for k in np.unique(buf_id[sel]).tolist():
            s2 = sel[buf_id[sel] == k]
            sub.append(Piece(pieces[k].buf, offs[s2], sizes[s2], lts[s2]))
        layout = fastcdr.compile_layout(store, rt.msgtype, sub[0].message(0))
        rec = fastcdr.decode_fixed(layout, sub)
        _verify(store, layout, rec, sub)
        order = np.concatenate([s2 for s2 in (sel[buf_id[sel] == k] for k in
                                              np.unique(buf_id[sel]).tolist())])
        part = _columns(rec, layout.dtype.names, paths)
        for pth, col in part.items():
            if pth not in cols:
                cols[pth] = np.empty(n, dtype=object if col.dtype == object else col.dtype)
            elif cols[pth].dtype != col.dtype and col.dtype != object:
                cols[pth] = cols[pth].astype(np.result_type(cols[pth].dtype, col.dtype))
            cols[pth][order] = col
    return cols, n, f'bulk ({usizes.size} layouts)'
