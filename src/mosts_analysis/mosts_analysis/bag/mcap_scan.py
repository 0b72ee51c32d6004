"""
A tolerant MCAP scanner, for MCAP files that may be truncated, unclosed or corrupt.

It reads every complete chunk, and what can be decompressed of a cut last chunk.

Pure Python (numpy, zstd/lz4). Chunks are decompressed whole and their messages
located with the chunk's message indexes when those are complete and consistent
(vectorized), else by walking the records; a chunk that cannot be read is named in the
issues and skipped, the rest is kept.
"""
from __future__ import annotations

import struct
import zlib

import numpy as np

from .raw import BagError, Piece, RawTopic

__all__ = ['MCAP_MAGIC', 'scan_mcap', 'add_mcap_topics']

MCAP_MAGIC = b'\x89MCAP0\r\n'

_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_REC = struct.Struct('<BQ')


def _str(buf, pos):
    n = _U32.unpack_from(buf, pos)[0]
    return bytes(buf[pos + 4:pos + 4 + n]).decode('utf8', 'replace'), pos + 4 + n


def _parse_schema(buf, pos, end):
    sid = _U16.unpack_from(buf, pos)[0]
    name, p = _str(buf, pos + 2)
    enc, p = _str(buf, p)
    n = _U32.unpack_from(buf, p)[0]
    data = bytes(buf[p + 4:p + 4 + n]).decode('utf8', 'replace')
    return sid, (name, enc, data)


def _parse_channel(buf, pos, end):
    cid, sid = struct.unpack_from('<HH', buf, pos)
    topic, p = _str(buf, pos + 4)
    enc, p = _str(buf, p)
    mlen = _U32.unpack_from(buf, p)[0]
    p += 4
    mend = p + mlen
    meta = {}
    while p < mend:
        k, p = _str(buf, p)
        v, p = _str(buf, p)
        meta[k] = v
    return cid, (sid, topic, enc, meta)


def _gather(u8: np.ndarray, offs: np.ndarray, n: int, dtype) -> np.ndarray:
    """Values of ``n`` bytes at byte offsets ``offs`` (unaligned), one index each."""
    if offs.size == 0:
        return np.zeros(0, dtype)
    view = np.lib.stride_tricks.as_strided(u8, shape=(max(u8.size - n + 1, 0), n),
                                           strides=(1, 1), writeable=False)
    return np.ascontiguousarray(view[offs]).view(dtype).reshape(-1)


def _decompress(compression: str, data, partial: bool = False) -> bytes:
    if compression == '':
        return bytes(data)
    if compression == 'zstd':
        from backports import zstd  # noqa: PLC0415
        if partial:
            return zstd.ZstdDecompressor().decompress(bytes(data))
        return zstd.decompress(bytes(data))
    if compression == 'lz4':
        import lz4.frame  # noqa: PLC0415
        if partial:
            d = lz4.frame.LZ4FrameDecompressor()
            return d.decompress(bytes(data))
        return lz4.frame.decompress(bytes(data))
    raise ValueError(f'unsupported MCAP chunk compression {compression!r}')


class _McapState:

    def __init__(self):
        self.schemas: dict = {}
        self.channels: dict = {}
        self.pieces: dict = {}      # channel id -> list[Piece]
        self.issues: list = []
        self.statistics: dict | None = None
        self.metadata: dict = {}

    def add(self, cid, piece):
        self.pieces.setdefault(cid, []).append(piece)


def _walk_records(u8: np.ndarray, buf, start: int, end: int, st: _McapState,
                  collect_messages: bool):
    """
    Walk over the records in buf[start:end] in Python.

    Returns (msg positions per channel, position where a record ran past end (or None)).
    """
    pos = start
    found: dict = {}
    while pos < end:
        if pos + 9 > end:
            return found, pos
        op, ln = _REC.unpack_from(buf, pos)
        rend = pos + 9 + ln
        if rend > end:
            return found, pos
        c = pos + 9
        if op == 0x05:
            if not collect_messages:
                found.setdefault(-1, []).append(pos)
                return found, None
            cid = _U16.unpack_from(buf, c)[0]
            found.setdefault(cid, []).append(pos)
        elif op == 0x03:
            sid, sch = _parse_schema(buf, c, rend)
            if sid:
                st.schemas[sid] = sch
        elif op == 0x04:
            cid, ch = _parse_channel(buf, c, rend)
            st.channels[cid] = ch
        pos = rend
    return found, None


def _pieces_from_positions(u8, found: dict, st: _McapState):
    for cid, plist in found.items():
        offs = np.asarray(plist, dtype=np.int64)
        lens = _gather(u8, offs + 1, 8, '<u8').astype(np.int64)
        lt = _gather(u8, offs + 15, 8, '<u8').astype(np.int64)
        st.add(cid, Piece(u8, offs + 31, lens - 22, lt))


def _process_chunk_records(dec: bytes, index: list, st: _McapState, partial: bool):
    """
    Locate the messages of one decompressed chunk.

    Uses the chunk's message indexes when they are complete and consistent (vectorized), else
    walks the records.
    """
    u8 = np.frombuffer(dec, dtype=np.uint8)
    n = len(dec)
    if index and not partial:
        offs = np.concatenate([o for _c, o in index]).astype(np.int64)
        cids = np.concatenate([np.full(o.size, c, np.int64) for c, o in index])
        ok = offs.size > 0 and bool(np.all((offs >= 0) & (offs + 31 <= n)))
        if ok:
            order = np.argsort(offs, kind='stable')
            offs_s, cids_s = offs[order], cids[order]
            ops = u8[offs_s]
            lens = _gather(u8, offs_s + 1, 8, '<u8').astype(np.int64)
            ends = offs_s + 9 + lens
            chan = _gather(u8, offs_s + 9, 2, '<u2').astype(np.int64)
            ok = (bool(np.all(ops == 5)) and bool(np.all(chan == cids_s))
                  and bool(np.all(ends <= n)) and bool(np.all(ends[:-1] <= offs_s[1:])))
        if ok:
            # the spaces between indexed messages must hold no unindexed message
            gap_starts = np.concatenate([[0], ends])
            gap_ends = np.concatenate([offs_s, [n]])
            for a, b in zip(gap_starts[gap_starts != gap_ends].tolist(),
                            gap_ends[gap_starts != gap_ends].tolist()):
                found, stop = _walk_records(u8, dec, a, b, st, collect_messages=False)
                if found or stop is not None:
                    ok = False
                    break
        if ok:
            lt = _gather(u8, offs_s + 15, 8, '<u8').astype(np.int64)
            for cid in np.unique(cids_s).tolist():
                sel = cids_s == cid
                st.add(cid, Piece(u8, offs_s[sel] + 31, lens[sel] - 22, lt[sel]))
            return None
    found, stop = _walk_records(u8, dec, 0, n, st, collect_messages=True)
    _pieces_from_positions(u8, found, st)
    return stop


def scan_mcap(data, name: str = 'mcap', verify_crc: bool = True) -> tuple[_McapState, dict]:
    """
    Scan an MCAP byte buffer, tolerating truncation and corrupt chunks.

    Returns (state, info) where info has truncated, valid_bytes, total_bytes,
    lost_chunks.
    """
    total = len(data)
    if total < 8 or bytes(data[:8]) != MCAP_MAGIC:
        raise BagError(f'{name}: not an MCAP file (bad magic)')
    st = _McapState()
    info = {'truncated': False, 'valid_bytes': total, 'total_bytes': total,
            'lost_chunks': 0, 'footer': False}
    pos = 8
    top_msgs: list = []
    recs: list = []
    while pos < total:
        if pos + 9 > total:
            if total - pos == 8 and bytes(data[pos:pos + 8]) == MCAP_MAGIC:
                break
            info.update(truncated=True, valid_bytes=pos)
            break
        op, ln = _REC.unpack_from(data, pos)
        if op == 0 or op > 0x0F and op < 0x80:
            st.issues.append(f'{name}: invalid record opcode 0x{op:02x} at byte {pos}; '
                             'stopped reading there')
            info.update(truncated=True, valid_bytes=pos)
            break
        rend = pos + 9 + ln
        if rend > total:
            info.update(truncated=True, valid_bytes=pos)
            recs.append((op, pos + 9, total, True))
            break
        recs.append((op, pos + 9, rend, False))
        if op == 0x02:
            info['footer'] = True
            pos = rend
            break
        pos = rend
    k = 0
    file_u8 = None
    while k < len(recs):
        op, c, rend, partial = recs[k]
        k += 1
        try:
            if op == 0x03:
                sid, sch = _parse_schema(data, c, rend)
                if sid:
                    st.schemas[sid] = sch
            elif op == 0x04:
                cid, ch = _parse_channel(data, c, rend)
                st.channels[cid] = ch
            elif op == 0x05 and not partial:
                top_msgs.append(c - 9)
            elif op == 0x06:
                index = []
                while k < len(recs) and recs[k][0] == 0x07 and not recs[k][3]:
                    _op, ic, iend, _p = recs[k]
                    cid = _U16.unpack_from(data, ic)[0]
                    blen = _U32.unpack_from(data, ic + 2)[0]
                    arr = np.frombuffer(data, dtype='<u8', count=blen // 8, offset=ic + 6)
                    index.append((cid, arr.reshape(-1, 2)[:, 1].astype(np.int64)))
                    k += 1
                if partial and rend - c < 8 * 3 + 4 + 4:
                    info['lost_chunks'] += 1
                    continue
                usize = _U64.unpack_from(data, c + 16)[0]
                crc = _U32.unpack_from(data, c + 24)[0]
                comp, p = _str(data, c + 28)
                if partial:
                    clen_avail = max(0, rend - (p + 8))
                    try:
                        dec = _decompress(comp, data[p + 8:p + 8 + clen_avail], partial=True)
                    except Exception:  # noqa: BLE001
                        dec = b''
                    if dec:
                        _process_chunk_records(dec, [], st, partial=True)
                    st.issues.append(f'{name}: last chunk truncated; recovered '
                                     f'{len(dec)} of {usize} bytes of it')
                    continue
                clen = _U64.unpack_from(data, p)[0]
                dec = _decompress(comp, data[p + 8:p + 8 + clen])
                if len(dec) != usize:
                    raise ValueError(f'chunk size {len(dec)} != declared {usize}')
                if verify_crc and crc and (zlib.crc32(dec) & 0xFFFFFFFF) != crc:
                    raise ValueError('chunk CRC mismatch')
                _process_chunk_records(dec, index, st, partial=False)
            elif op == 0x0B and not partial:
                st.statistics = _parse_statistics(data, c)
            elif op == 0x0C and not partial:
                mname, p = _str(data, c)
                mlen = _U32.unpack_from(data, p)[0]
                p += 4
                mend = p + mlen
                kv = {}
                while p < mend:
                    kk, p = _str(data, p)
                    vv, p = _str(data, p)
                    kv[kk] = vv
                st.metadata[mname] = kv
        except Exception as exc:  # noqa: BLE001 - one bad record must not lose the rest
            st.issues.append(f'{name}: record 0x{op:02x} at byte {c - 9} unreadable '
                             f'({exc}); skipped')
            if op == 0x06:
                info['lost_chunks'] += 1
    if top_msgs:
        if file_u8 is None:
            file_u8 = np.frombuffer(data, dtype=np.uint8)
        found: dict = {}
        for p0 in top_msgs:
            found.setdefault(_U16.unpack_from(data, p0 + 9)[0], []).append(p0)
        _pieces_from_positions(file_u8, found, st)
    return st, info


def _parse_statistics(data, c):
    count = _U64.unpack_from(data, c)[0]
    p = c + 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8
    blen = _U32.unpack_from(data, p)[0]
    p += 4
    per = {}
    for q in range(p, p + blen, 10):
        cid = _U16.unpack_from(data, q)[0]
        per[cid] = _U64.unpack_from(data, q + 2)[0]
    return {'message_count': count, 'channel_message_counts': per}


def add_mcap_topics(st: _McapState, topics: dict, name: str, issues: list):
    for cid, (sid, topic, enc, meta) in sorted(st.channels.items()):
        schema = st.schemas.get(sid)
        msgtype, senc, sdata = schema if schema else ('', '', '')
        if not msgtype:
            issues.append(f'{name}: channel {topic!r} has no schema (id {sid})')
        rt = topics.get(topic)
        if rt is None:
            rt = RawTopic(topic, msgtype, enc or 'cdr', senc, sdata,
                          meta.get('offered_qos_profiles', ''),
                          meta.get('topic_type_hash', ''))
            topics[topic] = rt
        elif rt.msgtype != msgtype:
            issues.append(f'{name}: topic {topic!r} recorded with two types '
                          f'({rt.msgtype}, {msgtype}); kept {rt.msgtype}')
            continue
        rt.pieces.extend(st.pieces.get(cid, []))
    orphan = set(st.pieces) - set(st.channels)
    for cid in orphan:
        n = sum(len(p) for p in st.pieces[cid])
        issues.append(f'{name}: {n} messages on unknown channel id {cid} skipped')
    if st.statistics:
        for cid, n in st.statistics['channel_message_counts'].items():
            got = sum(len(p) for p in st.pieces.get(cid, []))
            if got != n and cid in st.channels:
                issues.append(f'{name}: MCAP statistics give {n} messages on '
                              f'{st.channels[cid][1]!r}, read {got}')
