"""
Decode the topics of a :class:`~.storage.RawBag`: bulk (fixed layout) or generic.

Pure Python (numpy + rosbags typesys/serde), no rclpy. Types come from the definitions
embedded in the bag (so a bag from any recorder decodes without type registration);
for a bag without definitions the Jazzy store plus scvt_msgs is used. A topic whose
definition cannot be parsed (e.g. the service-event channels ``ros2 bag record -a``
writes in Jazzy) is skipped and named in ``skipped``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from rosbags.typesys import get_typestore, Stores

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

    def store_for(self, topic):
        """
        Return the typestore that knows the type of ``topic``.

        The bag's definitions, else Jazzy + scvt_msgs; KeyError if none does.
        """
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
        store = self.store_for(topic)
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
        if col.dtype.kind == 'S':
            # strings repeat (frame ids, joint names, labels): each is decoded once
            uniq, inv = np.unique(np.asarray(col), return_inverse=True)
            cols[pth] = np.char.decode(uniq, 'utf8', 'replace').astype(object)[inv.reshape(-1)]
        else:
            cols[pth] = np.array(col)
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


def _u32_at(pieces, buf_id, offs, idx, off):
    """Return the little-endian uint32 at byte ``off`` of each message ``idx`` (global indices)."""
    out = np.empty(idx.size, np.uint32)
    bid = buf_id[idx]
    for b in np.unique(bid).tolist():
        m = bid == b
        pos = offs[idx[m]] + off
        four = pieces[b].buf[pos[:, None] + np.arange(4)]
        out[m] = np.ascontiguousarray(four).view('<u4').reshape(-1)
    return out


def _bulk(store, rt, paths):
    """
    Decode in bulk, with one fixed layout or one layout per group of messages.

    One fixed layout, or -- when strings or sequences vary in length -- one layout per group of
    messages with the same size and length fields, scattered back into message order.
    """
    from .storage import Piece  # noqa: PLC0415
    pieces = [p for p in rt.pieces if len(p)]
    sizes = np.concatenate([p.lengths for p in pieces])
    usizes = np.unique(sizes)
    if usizes.size == 1:
        layout = fastcdr.compile_layout(store, rt.msgtype, pieces[0].message(0))
        try:
            rec = fastcdr.decode_fixed(layout, pieces)
        except fastcdr.LayoutError:
            if paths is None:
                raise
            rec = None                   # same size, lengths differ: grouped below
        if rec is not None:
            _verify(store, layout, rec, pieces)
            names = layout.dtype.names
            return _columns(rec, names, names if paths is None else paths), rec.size, 'bulk'
    if paths is None:
        raise fastcdr.LayoutError(f'{usizes.size} different message sizes' if usizes.size > 1
                                  else 'string or sequence lengths differ')
    buf_id = np.concatenate([np.full(len(p), k) for k, p in enumerate(pieces)])
    offs = np.concatenate([p.offsets for p in pieces])
    lts = np.concatenate([p.log_time for p in pieces])
    n = sizes.size
    cols = {}
    groups = 0
    for size in usizes.tolist():
        rest = np.nonzero(sizes == size)[0]
        while rest.size:
            groups += 1
            if groups > MAX_LAYOUT_GROUPS:
                raise fastcdr.LayoutError(f'more than {MAX_LAYOUT_GROUPS} layouts')
            k0 = int(rest[0])
            o0 = int(offs[k0])
            first = pieces[int(buf_id[k0])].buf[o0:o0 + size].tobytes()
            layout = fastcdr.compile_layout(store, rt.msgtype, first)
            match = np.ones(rest.size, bool)
            for off, expect in layout.checks:
                match &= _u32_at(pieces, buf_id, offs, rest, off) == expect
            sel, rest = rest[match], rest[~match]
            sub, order = [], []
            for k in np.unique(buf_id[sel]).tolist():
                s2 = sel[buf_id[sel] == k]
                sub.append(Piece(pieces[k].buf, offs[s2], sizes[s2], lts[s2]))
                order.append(s2)
            order = np.concatenate(order)
            rec = fastcdr.decode_fixed(layout, sub)
            _verify(store, layout, rec, sub)
            part = _columns(rec, layout.dtype.names, paths)
            for pth, col in part.items():
                if pth not in cols:
                    cols[pth] = np.empty(n, dtype=object if col.dtype == object else col.dtype)
                elif cols[pth].dtype != col.dtype and col.dtype != object:
                    cols[pth] = cols[pth].astype(np.result_type(cols[pth].dtype, col.dtype))
                cols[pth][order] = col
    return cols, n, f'bulk ({groups} layouts)'
