"""
bag_salvage: turn a truncated / never-closed recording into a complete, readable bag.

    bag_salvage BAG [-o OUT] [--storage mcap|sqlite3]

A recorder killed with SIGKILL (or a power cut) leaves an MCAP file without summary and
footer and no metadata.yaml (or an sqlite3 file without metadata). The storage is
scanned with the tolerant reader (:mod:`.storage`): every complete chunk, and what can
be decompressed of a cut last chunk, is kept. A NEW bag is written at OUT (default
``<BAG>_salvaged``) with rosbags' Writer: same topics, types, embedded definitions,
type hashes, QoS profiles and log times. The input is never modified. Exit codes: 0
salvaged, 2 bad input (not a bag, nothing to salvage), 3 internal error.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
import shutil
import sys

__all__ = ['salvage', 'main', 'SalvageResult']


@dataclass
class SalvageResult:
    output: str
    messages: int
    per_topic: dict
    issues: list = field(default_factory=list)
    skipped: dict = field(default_factory=dict)


def salvage(bag_path, out_path=None, storage: str | None = None,
            compression: str = 'zstd') -> SalvageResult:
    from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: PLC0415
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode  # noqa: PLC0415
    from rosbags.rosbag2.metadata import parse_qos  # noqa: PLC0415

    from .decode import BagDecoder  # noqa: PLC0415
    from .storage import BagError, open_bag  # noqa: PLC0415

    src = Path(bag_path)
    bag = open_bag(src)
    if bag.message_count == 0 and not bag.topics:
        raise BagError(f'{src}: nothing to salvage (no topics, no messages)')
    base = src if src.is_dir() else src.parent
    out = Path(out_path) if out_path else base.with_name(base.name + '_salvaged')
    if out.exists():
        raise BagError(f'{out} exists already; not overwriting (use -o)')
    storage = storage or ('sqlite3' if bag.storage == 'sqlite3' else 'mcap')
    decoder = BagDecoder(bag)
    w = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP if storage == 'mcap'
               else StoragePlugin.SQLITE3)
    if storage == 'mcap' and compression == 'zstd':
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.set_custom_data('salvaged_from', str(src))
    w.open()
    per_topic = {}
    issues = list(bag.issues)
    skipped = {}
    ok = False
    try:
        conns = {}
        for name, rt in sorted(bag.topics.items()):
            try:
                qos = parse_qos(rt.offered_qos_profiles) if rt.offered_qos_profiles else []
            except Exception:  # noqa: BLE001
                qos = []
                issues.append(f'{name}: offered_qos_profiles unreadable; written empty')
            try:
                if rt.schema_data and name not in decoder.skipped:
                    store = decoder.store_for(name)
                    digest = rt.type_description_hash or store.hash_rihs01(rt.msgtype)
                    conns[name] = w.add_connection(name, rt.msgtype, msgdef=rt.schema_data,
                                                   rihs01=digest, offered_qos_profiles=qos)
                elif rt.schema_data:
                    # definition rosbags cannot parse: keep it verbatim anyway
                    conns[name] = w.add_connection(
                        name, rt.msgtype, msgdef=rt.schema_data,
                        rihs01=rt.type_description_hash or 'RIHS01_' + '0' * 64,
                        offered_qos_profiles=qos)
                else:
                    store = decoder.store_for(name)
                    conns[name] = w.add_connection(name, rt.msgtype, typestore=store,
                                                   offered_qos_profiles=qos)
            except Exception as exc:  # noqa: BLE001
                skipped[name] = f'{type(exc).__name__}: {exc}'
                continue
        # log-time order across topics, as a recorder would have written them
        import numpy as np  # noqa: PLC0415
        streams = []
        for name, conn in conns.items():
            rt = bag.topics[name]
            for p in rt.pieces:
                streams.append((conn, p))
        keys = []
        for s, (conn, p) in enumerate(streams):
            keys.append(np.stack([p.log_time, np.full(len(p), s), np.arange(len(p))], 1))
        if keys:
            allk = np.concatenate(keys)
            order = np.lexsort((allk[:, 2], allk[:, 1], allk[:, 0]))
            allk = allk[order]
            for t, s, k in allk.tolist():
                conn, p = streams[s]
                o = int(p.offsets[k])
                w.write(conn, int(t), p.buf[o:o + int(p.lengths[k])].tobytes())
                per_topic[conn.topic] = per_topic.get(conn.topic, 0) + 1
        ok = True
    finally:
        if ok:
            w.close()
        else:
            w.abort()
            shutil.rmtree(out, ignore_errors=True)
    return SalvageResult(str(out), sum(per_topic.values()), per_topic, issues, skipped)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='bag_salvage', description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('bag', help='bag directory (or one .mcap / .db3 file)')
    ap.add_argument('-o', '--output', help='output bag directory (default BAG_salvaged)')
    ap.add_argument('--storage', choices=('mcap', 'sqlite3'),
                    help='storage of the new bag (default: as the input)')
    args = ap.parse_args(argv)
    from .storage import BagError  # noqa: PLC0415
    try:
        res = salvage(args.bag, args.output, args.storage)
    except (BagError, OSError, ValueError) as exc:
        print(f'bag_salvage: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001
        print(f'bag_salvage: internal error: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 3
    print(f'salvaged {res.messages} messages into {res.output}')
    for t, n in sorted(res.per_topic.items()):
        print(f'  {t}: {n}')
    for i in res.issues:
        print(f'  note: {i}')
    for t, r in sorted(res.skipped.items()):
        print(f'  skipped {t}: {r}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
