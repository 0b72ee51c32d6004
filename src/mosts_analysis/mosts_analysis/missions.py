"""
Mission windows of a recorded run, from ``mission/state`` (scvt_msgs/MissionState).

Pure Python (numpy). The variator planner publishes SEGMENT_IDLE before any goal, the
mission's segments (STRAIGHT .. STOPPING) from the goal's acceptance on, then DONE or
ABORTED at its end, held (latched, re-published at 10 Hz) until the next goal.

A mission's window runs from its first active sample (the goal's acceptance) to its
first DONE or ABORTED sample, so its energy does not depend on when the recording
started or stopped around it. A new mission also starts where the mission name changes
or the segment index goes back while a mission is active (a goal replaced the running
one); a mission still active when the bag ends is ``open`` (its window ends with the
data, and the row says so).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ['IDLE', 'DONE', 'ABORTED', 'ACTIVE', 'SEGMENT_NAMES', 'MissionWindow',
           'mission_windows', 'segment_boundaries']

IDLE, STOPPING, DONE, ABORTED = 0, 5, 6, 7
ACTIVE = (1, 2, 3, 4, 5)
SEGMENT_NAMES = {0: 'idle', 1: 'straight', 2: 'switch_to_pivot', 3: 'pivot',
                 4: 'switch_to_drive', 5: 'stopping', 6: 'done', 7: 'aborted'}
# a mission whose first sample in the bag is later than this into the mission started
# before the recording (mission/state comes at 10 Hz: one period and some slack) [s]
STARTED_BEFORE_RECORDING = 0.15


@dataclass
class MissionWindow:
    number: int                 # order in the bag, from 0
    name: str
    t_start: float              # the goal's acceptance: first active sample [s]
    t_end: float                # first DONE / ABORTED sample, or the end of the data [s]
    end: str                    # 'done' | 'aborted' | 'open' | 'replaced' | 'interrupted'
    end_label: str = ''
    notes: list = field(default_factory=list)

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start


def _sorted_samples(mt, mindex, mtype, mnames, mlabel):
    t = np.asarray(mt, float)
    ok = np.nonzero(np.isfinite(t))[0]
    order = ok[np.argsort(t[ok], kind='stable')]
    n = len(t)

    def col(a, default):
        return [default] * n if a is None else list(a)
    idx, typ = col(mindex, 0), col(mtype, IDLE)
    names, labels = col(mnames, ''), col(mlabel, '')
    for k in order.tolist():
        yield float(t[k]), int(idx[k]), int(typ[k]), str(names[k]), str(labels[k]), k


def mission_windows(mt, mindex, mtype, mnames=None, mlabel=None, elapsed=None,
                    t_data_end: float | None = None) -> list:
    """
    Return the missions of a mission/state series (times in seconds), in time order.

    ``t_data_end``: where the data ends (a mission still active there is open).
    """
    if mt is None or len(mt) == 0:
        return []
    out: list = []
    cur = None
    last_idx = -1
    first = True
    for tk, idx, typ, name, label, k in _sorted_samples(mt, mindex, mtype, mnames, mlabel):
        if typ in ACTIVE:
            if cur is not None and (name != cur.name or idx < last_idx):
                cur.t_end, cur.end = tk, 'replaced'
                cur.notes.append(f'replaced by mission {name!r} at {tk:.3f} s without an '
                                 'end state')
                out.append(cur)
                cur = None
            if cur is None:
                cur = MissionWindow(len(out), name, tk, tk, 'open')
                ela = float(elapsed[k]) if elapsed is not None else 0.0
                if first and np.isfinite(ela) and ela > STARTED_BEFORE_RECORDING:
                    cur.notes.append(f'the bag starts {ela:.2f} s into this mission: its '
                                     'window starts with the recording, not at the '
                                     "goal's acceptance")
            last_idx = idx
        elif typ in (DONE, ABORTED):
            if cur is not None:
                cur.t_end, cur.end, cur.end_label = tk, SEGMENT_NAMES[typ], label
                out.append(cur)
                cur = None
        elif typ == IDLE and cur is not None:
            cur.t_end, cur.end = tk, 'interrupted'
            cur.notes.append(f'mission/state went back to idle at {tk:.3f} s without an '
                             'end state')
            out.append(cur)
            cur = None
        first = False
    if cur is not None:
        end = max(cur.t_start, float(t_data_end) if t_data_end is not None else cur.t_start)
        cur.t_end = end
        cur.notes.append('the bag ends before this mission ended: its window ends with '
                         'the data')
        out.append(cur)
    for k, w in enumerate(out):
        w.number = k
    return out


def segment_boundaries(mt, mindex, mtype, mlabel, mnames=None):
    """
    Return where the mission's segment (or the mission) changes, in time order.

    Each change is (t_change, index, type, label).
    """
    if mt is None or len(mt) == 0:
        return []
    out = []
    prev = None
    for tk, idx, typ, name, label, _k in _sorted_samples(mt, mindex, mtype, mnames, mlabel):
        key = (name, idx, typ)
        if key != prev:
            out.append((tk, idx, typ, label))
            prev = key
    return out
