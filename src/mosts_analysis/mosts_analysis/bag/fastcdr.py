"""
Bulk decoding of CDR messages whose layout is fixed (numpy structured dtypes).

Pure Python (numpy + a rosbags typestore for the field definitions). A message type
whose strings and sequences have the same lengths in every message (e.g. a
``std_msgs/Header`` with a constant ``frame_id``) has the same byte layout in every
message. :func:`compile_layout` walks the first message once (XCDR1 little endian,
alignment relative to the end of the 4-byte encapsulation header, as Fast DDS and
rosbags write it) and produces a structured dtype with explicit offsets plus the
positions of every length field. :func:`decode_fixed` then checks, vectorized, that
every message has the same size, encapsulation and length fields, and views all of
them at once. :func:`verify_layout` compares the result with the library's
deserializer on a sample; callers fall back to the generic path on any mismatch.
"""
from __future__ import annotations

import struct

import numpy as np

from rosbags.typesys.base import Nodetype

__all__ = ['LayoutError', 'Layout', 'compile_layout', 'decode_fixed', 'verify_layout',
           'decode_generic', 'get_path']

_PRIM = {
    'bool': '?', 'byte': 'u1', 'char': 'u1', 'int8': 'i1', 'uint8': 'u1',
    'int16': '<i2', 'uint16': '<u2', 'int32': '<i4', 'uint32': '<u4',
    'int64': '<i8', 'uint64': '<u8', 'float32': '<f4', 'float64': '<f8',
}


class LayoutError(ValueError):
    """The message type or the sample has no fixed layout."""


class Layout:

    def __init__(self, msgtype, size, fields, checks):
        self.msgtype = msgtype
        self.size = size                  # bytes per message (incl. 4-byte header)
        self.fields = fields              # [(path, dtype, offset, shape)]
        self.checks = checks              # [(offset, expected uint32)] length fields
        names = [f[0] for f in fields]
        formats = [np.dtype((f[1], f[3])) if f[3] else np.dtype(f[1]) for f in fields]
        offsets = [f[2] for f in fields]
        self.dtype = np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                               'itemsize': size})


def compile_layout(store, msgtype: str, sample: bytes) -> Layout:
    """Layout of ``msgtype`` as it is in ``sample`` (a CDR message with its header)."""
    if len(sample) < 4 or sample[0] != 0 or sample[1] != 1:
        raise LayoutError('not little-endian plain CDR')
    fields: list = []
    checks: list = []
    buf = sample
    base = 4

    def align(pos, n):
        rel = pos - base
        return base + ((rel + n - 1) // n) * n

    def walk(typename, pos, prefix):
        try:
            _consts, flds = store.fielddefs[typename]
        except KeyError:
            raise LayoutError(f'unknown type {typename}') from None
        if not flds:                                   # empty struct: one uint8
            return pos + 1
        for fname, (ntype, spec) in flds:
            path = f'{prefix}{fname}'
            pos = walk_field(ntype, spec, pos, path)
        return pos

    def walk_base(tname, pos, path):
        if tname == 'string':
            pos = align(pos, 4)
            if pos + 4 > len(buf):
                raise LayoutError('sample too short')
            n = struct.unpack_from('<I', buf, pos)[0]
            checks.append((pos, n))
            pos += 4
            if n:
                fields.append((path, f'S{n - 1}' if n > 1 else 'S1', pos, ()))
            return pos + n
        if tname == 'wstring':
            raise LayoutError('wstring')
        dt = np.dtype(_PRIM[tname])
        pos = align(pos, dt.itemsize)
        fields.append((path, _PRIM[tname], pos, ()))
        return pos + dt.itemsize

    def walk_field(ntype, spec, pos, path):
        if ntype == Nodetype.BASE:
            return walk_base(spec[0], pos, path)
        if ntype == Nodetype.NAME:
            return walk(spec, pos, path + '.')
        if ntype in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            (etype, espec), count = spec
            if ntype == Nodetype.SEQUENCE:
                pos = align(pos, 4)
                if pos + 4 > len(buf):
                    raise LayoutError('sample too short')
                count = struct.unpack_from('<I', buf, pos)[0]
                checks.append((pos, count))
                pos += 4
            if count == 0:
                return pos
            if etype == Nodetype.BASE and espec[0] in _PRIM:
                dt = np.dtype(_PRIM[espec[0]])
                pos = align(pos, dt.itemsize)
                fields.append((path, _PRIM[espec[0]], pos, (count,)))
                return pos + dt.itemsize * count
            for k in range(count):
                pos = walk_field(etype, espec, pos, f'{path}[{k}]')
            return pos
        raise LayoutError(f'unsupported node type {ntype}')

    end = walk(msgtype, base, '')
    if end > len(buf):
        raise LayoutError('sample shorter than its layout')
    if len(buf) - end > 7:
        raise LayoutError('sample has trailing data')
    return Layout(msgtype, len(buf), fields, checks)


def rows_view(u8: np.ndarray, size: int) -> np.ndarray:
    """
    Return a zero-copy (len - size + 1, size) view whose row k is u8[k:k+size].

    Fancy-indexing it with message offsets gathers whole messages with one index per message.
    """
    n = u8.size - size + 1
    if n <= 0:
        return np.zeros((0, size), np.uint8)
    return np.lib.stride_tricks.as_strided(u8, shape=(n, size), strides=(1, 1),
                                           writeable=False)


def decode_fixed(layout: Layout, pieces) -> np.ndarray:
    """
    Decode all messages of ``pieces`` as one structured array.

    Raises LayoutError if any message does not have exactly this layout.
    """
    out = []
    size = layout.size
    for p in pieces:
        if len(p) == 0:
            continue
        if not np.all(p.lengths == size):
            raise LayoutError('message sizes differ')
        rows = rows_view(p.buf, size)[p.offsets]              # (n, size) gather
        if not (np.all(rows[:, 0] == 0) and np.all(rows[:, 1] == 1)):
            raise LayoutError('encapsulation differs')
        for off, expect in layout.checks:
            got = np.ascontiguousarray(rows[:, off:off + 4]).view('<u4').reshape(-1)
            if not np.all(got == expect):
                raise LayoutError('string or sequence lengths differ')
        out.append(rows.view(layout.dtype).reshape(-1))
    if not out:
        return np.zeros(0, layout.dtype)
    return np.concatenate(out) if len(out) > 1 else out[0]


def get_path(msg, path: str):
    """Attribute path like ``header.stamp.sec`` or ``name[1]`` of a decoded message."""
    obj = msg
    for part in path.split('.'):
        if part.endswith(']'):
            name, idx = part[:-1].split('[')
            obj = getattr(obj, name)[int(idx)]
        else:
            obj = getattr(obj, part)
    return obj


def _equal(a, b) -> bool:
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape:
        return False
    if a.dtype.kind == 'f':
        return bool(np.all((a == b) | (np.isnan(a) & np.isnan(b.astype(float)))))
    return bool(np.all(a == b))


def verify_layout(store, layout: Layout, records: np.ndarray, raw_samples) -> None:
    """
    Compare bulk-decoded ``records[k]`` with the library deserializer on ``raw_samples``.

    ``raw_samples = [(k, bytes)]``; raises LayoutError on any difference.
    """
    for k, raw in raw_samples:
        msg = store.deserialize_cdr(raw, layout.msgtype)
        rec = records[k]
        for path, _dt, _off, _shape in layout.fields:
            ref = get_path(msg, path)
            got = rec[path]
            if isinstance(ref, str):
                if bytes(got).rstrip(b'\x00').decode('utf8', 'replace') != ref:
                    raise LayoutError(f'{path}: bulk {got!r} != reference {ref!r}')
                continue
            if not _equal(got, ref):
                raise LayoutError(f'{path}: bulk {got!r} != reference {ref!r}')


def decode_generic(store, msgtype: str, raw_topic, paths, progress=None) -> dict:
    """
    Decode one message at a time (the reference path) into {path: array}.

    Numbers become float/int arrays, strings object arrays. Messages that fail to deserialize
    are counted in ``'__failed__'``.
    """
    cols = {p: [] for p in paths}
    failed = 0
    deser = store.deserialize_cdr
    for n, (_t, raw) in enumerate(raw_topic.iter_messages()):
        try:
            msg = deser(raw, msgtype)
            vals = [get_path(msg, p) for p in paths]
        except Exception:  # noqa: BLE001 - malformed message: counted, not fatal
            failed += 1
            continue
        for p, v in zip(paths, vals):
            cols[p].append(v)
        if progress is not None and n % 4096 == 0:
            progress(4096)
    out = {}
    for p, v in cols.items():
        if v and isinstance(v[0], str):
            out[p] = np.asarray(v, dtype=object)
        else:
            try:
                out[p] = np.asarray(v, dtype=float if v and isinstance(v[0], float) else None)
            except (ValueError, TypeError):
                out[p] = np.asarray(v, dtype=object)
    out['__failed__'] = failed
    return out
