"""Read rosbag2 storage files directly: MCAP (own tolerant scanner) and sqlite3.

Pure Python (numpy, sqlite3, zstd/lz4), no rclpy, no rosbags reader. Why not the
rosbags directory reader: it trusts metadata.yaml, and silently yields zero messages
when the QoS in metadata.yaml disagrees with the file; it cannot read a recording that
was never closed (no metadata.yaml, no MCAP summary). Here the storage files are the
truth; metadata.yaml, when present, is only used to find the files and to cross-check
the message counts (disagreements are reported in ``RawBag.issues``).

Messages are not copied one by one: per topic we keep ``Piece`` objects (a chunk's
decompressed buffer plus numpy arrays of the data offsets, lengths and log times) so
fixed-layout messages can be decoded in bulk (:mod:`.fastcdr`).
"""
from __future__ import annotations

import mmap
import sqlite3
import struct
import shutil
import tempfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

__all__ = ['BagError', 'Piece', 'RawTopic', 'RawBag', 'open_bag', 'scan_mcap',
           'read_sqlite3', 'MCAP_MAGIC', 'find_storage_files', 'read_metadata']

MCAP_MAGIC = b'\x89MCAP0\r\n'

_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_REC = struct.Struct('<BQ')


class BagError(Exception):
    """The input is not a readable bag; the message says why (no traceback needed)."""


@dataclass
class Piece:
    """Messages of one topic inside one buffer (a decompressed chunk, or sqlite rows)."""
    buf: np.ndarray            # uint8
    offsets: np.ndarray        # int64, start of each message's CDR data in buf
    lengths: np.ndarray        # int64, CDR data length
    log_time: np.ndarray       # int64 [ns]

    def __len__(self):
        return int(self.offsets.size)

    def message(self, k: int) -> bytes:
        o = int(self.offsets[k])
        return self.buf[o:o + int(self.lengths[k])].tobytes()


@dataclass
class RawTopic:
    topic: str
    msgtype: str
    serialization_format: str = 'cdr'
    schema_encoding: str = ''          # 'ros2msg' | 'ros2idl' | '' (none in the file)
    schema_data: str = ''
    offered_qos_profiles: str = ''
    type_description_hash: str = ''
    pieces: list = field(default_factory=list)

    @property
    def count(self) -> int:
        return sum(len(p) for p in self.pieces)

    def log_times(self) -> np.ndarray:
        if not self.pieces:
            return np.zeros(0, np.int64)
        return np.concatenate([p.log_time for p in self.pieces])

    def iter_messages(self):
        """(log_time, bytes) one by one (generic path)."""
        for p in self.pieces:
            buf, offs, lens, lt = p.buf, p.offsets.tolist(), p.lengths.tolist(), p.log_time.tolist()
            for o, n, t in zip(offs, lens, lt):
                yield t, buf[o:o + n].tobytes()


@dataclass
class RawBag:
    path: str
    storage: str                       # 'mcap' | 'sqlite3'
    files: list
    topics: dict                       # topic -> RawTopic
    metadata: dict | None = None       # rosbag2_bagfile_information, when present
    issues: list = field(default_factory=list)
    truncated: bool = False
    valid_bytes: int = 0
    total_bytes: int = 0
    lost_messages_estimate: int = 0

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())


# --------------------------------------------------------------------------- files
def read_metadata(bagdir: Path) -> dict | None:
    meta = bagdir / 'metadata.yaml'
    if not meta.is_file():
        return None
    try:
        doc = yaml.safe_load(meta.read_text('utf8'))
        info = doc['rosbag2_bagfile_information']
        if not isinstance(info, dict):
            raise TypeError('not a mapping')
        return info
    except Exception as exc:  # noqa: BLE001
        raise BagError(f'{meta}: not a rosbag2 metadata file ({exc})') from None


def find_storage_files(path: Path, info: dict | None) -> list[Path]:
    """Storage files of a bag directory (metadata's list, else what is there)."""
    files: list[Path] = []
    if info and info.get('relative_file_paths'):
        for rel in info['relative_file_paths']:
            f = path / str(rel)
            if f.is_file():
                files.append(f)
    if not files:
        for pat in ('*.mcap', '*.db3', '*.mcap.zstd', '*.db3.zstd'):
            files.extend(sorted(path.glob(pat)))
    return files


def _read_bytes(f: Path):
    """Memory map of a storage file; file-compressed (.zstd) files are decompressed."""
    if f.suffix == '.zstd':
        from backports import zstd  # noqa: PLC0415
        return zstd.decompress(f.read_bytes())
    size = f.stat().st_size
    if size == 0:
        return b''
    with f.open('rb') as fh:
        return mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)


# --------------------------------------------------------------------------- MCAP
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
    """Python walk over records in buf[start:end]; returns (msg positions per channel,
    position where a record ran past end (or None))."""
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
    """Messages of one decompressed chunk; uses the chunk's message indexes when they
    are complete and consistent (vectorized), else walks the records."""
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
    """Scan an MCAP byte buffer, tolerating truncation and corrupt chunks.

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
                    stop = _process_chunk_records(dec, [], st, partial=True) if dec else 0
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


def _mcap_to_topics(st: _McapState, topics: dict, name: str, issues: list):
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


# --------------------------------------------------------------------------- sqlite3
def read_sqlite3(f: Path, topics: dict, issues: list) -> dict:
    """Read a rosbag2 sqlite3 file (any schema version, incl. one never closed)."""
    info = {'truncated': False, 'valid_bytes': f.stat().st_size,
            'total_bytes': f.stat().st_size, 'lost_chunks': 0}
    with f.open('rb') as fh:
        head = fh.read(16)
    if head != b'SQLite format 3\x00':
        raise BagError(f'{f}: not an sqlite3 database')
    tmpdir = None
    try:
        try:
            con = sqlite3.connect(f'file:{f}?mode=ro', uri=True)
            con.execute('SELECT count(*) FROM sqlite_master').fetchone()
        except sqlite3.DatabaseError:
            # e.g. a hot journal left by a killed writer: recover on a copy, never
            # modify the recording itself
            tmpdir = tempfile.mkdtemp(prefix='mosts-bag-')
            for src in (f, Path(str(f) + '-journal'), Path(str(f) + '-wal')):
                if src.exists():
                    shutil.copy2(src, Path(tmpdir) / src.name)
            con = sqlite3.connect(str(Path(tmpdir) / f.name))
        try:
            tables = {r[0] for r in con.execute(
                "SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.DatabaseError as exc:
            raise BagError(f'{f}: unreadable sqlite3 database ({exc})') from None
        if 'topics' not in tables or 'messages' not in tables:
            raise BagError(f'{f}: sqlite3 file without rosbag2 topics/messages tables')
        cols = [r[1] for r in con.execute('PRAGMA table_info(topics)')]
        defs = {}
        if 'message_definitions' in tables:
            for typ, enc, data in con.execute(
                    'SELECT topic_type, encoding, encoded_message_definition '
                    'FROM message_definitions'):
                defs[typ] = (enc, data)
        tmap = {}
        for row in con.execute('SELECT * FROM topics'):
            r = dict(zip(cols, row))
            enc, data = defs.get(r['type'], ('', ''))
            rt = topics.get(r['name'])
            if rt is None:
                rt = RawTopic(r['name'], r['type'], r.get('serialization_format', 'cdr'),
                              enc, data, r.get('offered_qos_profiles', '') or '',
                              r.get('type_description_hash', '') or '')
                topics[r['name']] = rt
            tmap[r['id']] = rt
        tid_parts, ts_parts, data_parts = [], [], []
        cur = con.execute('SELECT topic_id, timestamp, data FROM messages ORDER BY id')
        try:
            while True:
                batch = cur.fetchmany(65536)
                if not batch:
                    break
                tids, tss, datas = zip(*batch)          # C-level transpose
                tid_parts.append(np.asarray(tids, np.int64))
                ts_parts.append(np.asarray(tss, np.int64))
                data_parts.append(datas)
        except sqlite3.DatabaseError as exc:
            info['truncated'] = True
            issues.append(f'{f}: database damaged after '
                          f'{sum(p.size for p in tid_parts)} messages ({exc})')
        if tid_parts:
            tids = np.concatenate(tid_parts)
            tss = np.concatenate(ts_parts)
            datas = [d for part in data_parts for d in part]
            lens = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas))
            offs = np.zeros(lens.size, np.int64)
            np.cumsum(lens[:-1], out=offs[1:])
            u8 = np.frombuffer(b''.join(datas), dtype=np.uint8)
            for tid in np.unique(tids).tolist():
                sel = np.nonzero(tids == tid)[0]
                rt = tmap.get(tid)
                if rt is None:
                    issues.append(f'{f}: {sel.size} messages with unknown topic id {tid} '
                                  'skipped')
                    continue
                rt.pieces.append(Piece(u8, offs[sel], lens[sel], tss[sel]))
        con.close()
    finally:
        if tmpdir:
            shutil.rmtree(tmpdir, ignore_errors=True)
    return info


# --------------------------------------------------------------------------- bag
def open_bag(path, verify_crc: bool = True) -> RawBag:
    """Open a bag directory (or a single .mcap / .db3 file) and read every message."""
    p = Path(path)
    if not p.exists():
        raise BagError(f'{p}: no such file or directory')
    if p.is_dir():
        bagdir, info = p, read_metadata(p)
        files = find_storage_files(p, info)
        if not files:
            raise BagError(f'{p}: not a rosbag2 bag (no .mcap or .db3 storage file'
                           f'{", metadata.yaml lists missing files" if info else ""})')
    else:
        bagdir, files = p.parent, [p]
        try:
            info = read_metadata(bagdir)
        except BagError:
            info = None
    topics: dict = {}
    issues: list = []
    truncated = False
    valid = total = lost = 0
    storages = set()
    for f in files:
        name = f.name
        if f.name.endswith('.db3') or f.name.endswith('.db3.zstd'):
            storages.add('sqlite3')
            if f.suffix == '.zstd':
                tmp = tempfile.mkdtemp(prefix='mosts-bag-')
                try:
                    dst = Path(tmp) / f.name[:-5]
                    dst.write_bytes(_read_bytes(f))
                    fi = read_sqlite3(dst, topics, issues)
                finally:
                    shutil.rmtree(tmp, ignore_errors=True)
            else:
                fi = read_sqlite3(f, topics, issues)
        else:
            storages.add('mcap')
            try:
                data = _read_bytes(f)
            except Exception as exc:  # noqa: BLE001
                raise BagError(f'{f}: cannot read ({exc})') from None
            if len(data) == 0:
                raise BagError(f'{f}: empty storage file (0 bytes)')
            st, fi = scan_mcap(data, name, verify_crc=verify_crc)
            issues.extend(st.issues)
            _mcap_to_topics(st, topics, name, issues)
            if not fi['footer'] and not fi['truncated']:
                fi['truncated'] = True
            if fi['truncated']:
                issues.append(f'{name}: file ends without MCAP footer at byte '
                              f'{fi["valid_bytes"]} of {fi["total_bytes"]} (recording '
                              'not closed?): read what is valid')
        truncated |= fi['truncated']
        valid += fi['valid_bytes']
        total += fi['total_bytes']
        lost += fi.get('lost_chunks', 0)
    if info is None:
        issues.append(f'{bagdir}: no metadata.yaml (recording not closed?); read the '
                      'storage files directly')
    else:
        for entry in info.get('topics_with_message_count') or []:
            try:
                name = entry['topic_metadata']['name']
                n = int(entry['message_count'])
            except (KeyError, TypeError, ValueError):
                continue
            got = topics[name].count if name in topics else 0
            if got != n:
                issues.append(f'metadata.yaml gives {n} messages on {name!r}, storage '
                              f'files hold {got}')
    if lost:
        issues.append(f'{lost} chunk(s) could not be read')
    return RawBag(str(p), '+'.join(sorted(storages)), [str(f) for f in files], topics, info,
                  issues, truncated, valid, total)
