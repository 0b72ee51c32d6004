"""
Read a rosbag2 sqlite3 storage file (any schema version, also one never closed).

Pure Python (sqlite3, numpy). A database with a hot journal left by a killed writer is
recovered on a copy; the recording itself is never modified.
"""
from __future__ import annotations

from pathlib import Path
import shutil
import sqlite3
import tempfile

import numpy as np

from .raw import BagError, Piece, RawTopic

__all__ = ['read_sqlite3']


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
