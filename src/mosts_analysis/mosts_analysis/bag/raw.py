"""
The in-memory form of a bag read from its storage files (no copies of messages).

Pure Python (numpy). Per topic, ``Piece`` objects hold a buffer (a decompressed MCAP
chunk, or sqlite3 rows joined) and numpy arrays of the messages' data offsets, lengths
and log times, so fixed-layout messages can be decoded in bulk (:mod:`.fastcdr`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ['BagError', 'Piece', 'RawTopic', 'RawBag']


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
            buf, offs, lens, lt = (p.buf, p.offsets.tolist(), p.lengths.tolist(),
                                   p.log_time.tolist())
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
