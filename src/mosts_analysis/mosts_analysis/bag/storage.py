"""
Read rosbag2 storage files directly: MCAP (own tolerant scanner) and sqlite3.

Pure Python (numpy, sqlite3, zstd/lz4), no rclpy, no rosbags reader. Why not the
rosbags directory reader: it trusts metadata.yaml, and silently yields zero messages
when the QoS in metadata.yaml disagrees with the file; it cannot read a recording that
was never closed (no metadata.yaml, no MCAP summary). Here the storage files are the
truth; metadata.yaml, when present, is only used to find the files and to cross-check
the message counts (disagreements are reported in ``RawBag.issues``).

The MCAP scanner is :mod:`.mcap_scan`, the sqlite3 reader :mod:`.sqlite_read`, the
in-memory form of a bag (messages are not copied one by one) :mod:`.raw`.
"""
from __future__ import annotations

import mmap
from pathlib import Path
import shutil
import tempfile

import yaml

from .mcap_scan import add_mcap_topics, MCAP_MAGIC, scan_mcap
from .raw import BagError, Piece, RawBag, RawTopic
from .sqlite_read import read_sqlite3

__all__ = ['BagError', 'Piece', 'RawTopic', 'RawBag', 'open_bag', 'scan_mcap',
           'read_sqlite3', 'MCAP_MAGIC', 'find_storage_files', 'read_metadata']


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
            add_mcap_topics(st, topics, name, issues)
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
