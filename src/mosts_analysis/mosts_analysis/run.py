"""
From a bag to the series of one recorded MOSTS run (:class:`RunData`).

Pure Python, no rclpy. Topics are found by type and name suffix, so bags recorded in a
namespace (``/robot1/motor/state``) and by ``ros2 bag record`` (absolute names) work.
Times are seconds from the first motor/state header stamp (receive times where the
stamps are all zero).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scvt_core import interfaces
from scvt_core import vehicle as vehicle_mod

from .bag.decode import BagDecoder

__all__ = ['MissingTopicError', 'RunData', 'pick_topic', 'load_run', 'TOPICS']

# role -> (type, name suffix)
TOPICS = {
    'motor': ('scvt_msgs/msg/MotorState', 'motor/state'),
    'scvt': ('scvt_msgs/msg/ScvtState', 'scvt/state'),
    'odom': ('nav_msgs/msg/Odometry', 'odom'),
    'joints': ('sensor_msgs/msg/JointState', 'joint_states'),
    'mission': ('scvt_msgs/msg/MissionState', 'mission/state'),
}
_STAMP = ['header.stamp.sec', 'header.stamp.nanosec']
_LEFT, _RIGHT = interfaces.JOINT_NAMES[1], interfaces.JOINT_NAMES[2]


class MissingTopicError(LookupError):
    """A topic the account needs is not in the bag (message names it)."""


@dataclass
class RunData:
    """Series of one run; times in seconds relative to ``t0_ns`` (header stamps)."""

    t0_ns: int
    motor_t: np.ndarray
    voltage: np.ndarray
    current: np.ndarray
    motor_speed: np.ndarray
    scvt_t: np.ndarray | None = None
    variator_angle: np.ndarray | None = None
    input_speed: np.ndarray | None = None
    left_output_speed: np.ndarray | None = None
    right_output_speed: np.ndarray | None = None
    wheel_t: np.ndarray | None = None           # wheel speeds (from scvt/state or joints)
    wheel_left: np.ndarray | None = None
    wheel_right: np.ndarray | None = None
    wheel_source: str = ''
    joint_t: np.ndarray | None = None           # wheel joint positions (joint_states)
    left_wheel_position: np.ndarray | None = None
    right_wheel_position: np.ndarray | None = None
    odom_t: np.ndarray | None = None
    odom_x: np.ndarray | None = None
    odom_y: np.ndarray | None = None
    mission_t: np.ndarray | None = None
    mission_index: np.ndarray | None = None
    mission_type: np.ndarray | None = None
    mission_label: np.ndarray | None = None
    mission_names: np.ndarray | None = None     # mission_name of each sample
    mission_elapsed: np.ndarray | None = None
    mission_name: str = ''
    notes: list = field(default_factory=list)


def pick_topic(bag, decoder, msgtype, suffix):
    cands = [n for n, t in bag.topics.items() if t.msgtype == msgtype]
    if not cands:
        return None
    named = [n for n in cands if n.rstrip('/').endswith(suffix)]
    usable = [n for n in (named or cands) if decoder.available(n)]
    if not usable:
        return None
    # the one with most messages
    return max(usable, key=lambda n: bag.topics[n].count)


def _stamps(arr, note_list):
    ns = arr.stamp_ns()
    if ns.size and np.all(ns == 0):
        note_list.append(f'{arr.topic}: header stamps are all zero; used receive time')
        return arr.log_time.astype(np.int64)
    return ns


def _joint_rows(decoder, topic, generic, progress):
    """
    Return the left and right wheel positions and velocities of joint_states.

    (arrays, left and right wheel positions and velocities) of joint_states: bulk when every
    message has the same layout, else one message at a time. Messages that do not name both
    wheel joints are left out.
    """
    if not generic:
        try:
            arr = decoder.decode(topic, None, progress=progress)
        except (ValueError, KeyError):           # no fixed layout: the generic path
            arr = None
        if arr is not None:
            cols = arr.columns
            k = 0
            while f'name[{k}]' in cols:
                k += 1
            names = np.stack([np.asarray(cols[f'name[{j}]'], str) for j in range(k)], 1) \
                if k else np.zeros((arr.count, 0), str)
            out = [np.full(arr.count, np.nan) for _ in range(4)]
            rows = np.zeros(arr.count, bool)
            left = np.ones(arr.count, bool)
            while left.any():                    # one pass per distinct list of names
                first = int(np.argmax(left))
                key = names[first].tolist()
                sel = left & np.all(names == names[first], axis=1)
                left &= ~sel
                if _LEFT not in key or _RIGHT not in key:
                    continue
                a, b = key.index(_LEFT), key.index(_RIGHT)
                rows |= sel
                for n, quantity in enumerate(('position', 'position', 'velocity', 'velocity')):
                    col = cols.get(quantity)
                    j = a if n % 2 == 0 else b
                    if col is not None and col.ndim == 2 and j < col.shape[1]:
                        out[n][sel] = col[sel, j]
            return arr, rows, out
    arr = decoder.decode(topic, _STAMP + ['name', 'position', 'velocity'], generic=True,
                         progress=progress)
    out = [np.full(arr.count, np.nan) for _ in range(4)]
    rows = np.zeros(arr.count, bool)
    for k in range(arr.count):
        names = list(arr['name'][k])
        if _LEFT not in names or _RIGHT not in names:
            continue
        rows[k] = True
        a, b = names.index(_LEFT), names.index(_RIGHT)
        for n, quantity in enumerate(('position', 'position', 'velocity', 'velocity')):
            v = np.asarray(arr[quantity][k], float)
            j = a if n % 2 == 0 else b
            if j < v.size:
                out[n][k] = v[j]
    return arr, rows, out


def _load_joints(run, decoder, jt, sec, notes, generic, progress, used):
    arr, rows, (pl, pr, wl, wr) = _joint_rows(decoder, jt, generic, progress)
    used['joints'] = (jt, arr.method, arr.count, arr.failed, arr.note)
    if not rows.any():
        notes.append(f'{jt}: no message names {_LEFT} and {_RIGHT}')
        return
    t = sec(_stamps(arr, notes))[rows]
    pl, pr, wl, wr = pl[rows], pr[rows], wl[rows], wr[rows]
    if np.any(np.isfinite(pl)):
        run.joint_t, run.left_wheel_position, run.right_wheel_position = t, pl, pr
    if run.wheel_t is None and np.any(np.isfinite(wl)):
        run.wheel_t, run.wheel_left, run.wheel_right = t, wl, wr
        run.wheel_source = jt


def load_run(bag, params, decoder: BagDecoder | None = None, progress=None,
             generic: bool = False) -> tuple[RunData, dict]:
    """
    Decode the topics of the account.

    Returns (run, info) where info names the topics used, the decode method per topic and
    counts.
    """
    decoder = decoder or BagDecoder(bag)
    used = {}
    notes = []
    mt = pick_topic(bag, decoder, *TOPICS['motor'])
    if mt is None:
        have = ', '.join(sorted(bag.topics)) or 'none'
        why = [f'{n}: {r}' for n, r in decoder.skipped.items()
               if bag.topics[n].msgtype == TOPICS['motor'][0]]
        raise MissingTopicError(
            'bag has no usable motor/state (scvt_msgs/msg/MotorState) topic: the energy '
            f'account needs it. Topics in the bag: {have}'
            + (f' (unusable: {"; ".join(why)})' if why else ''))
    motor = decoder.decode(mt, _STAMP + ['armature_voltage', 'armature_current', 'speed'],
                           generic=generic, progress=progress)
    used['motor'] = (mt, motor.method, motor.count, motor.failed, motor.note)
    if motor.count == 0:
        raise MissingTopicError(f'{mt} holds no messages: nothing to account')
    m_ns = _stamps(motor, notes)
    t0 = int(m_ns.min()) if m_ns.size else 0
    sec = lambda ns: (np.asarray(ns, np.int64) - t0) * 1e-9  # noqa: E731
    run = RunData(t0, sec(m_ns), motor['armature_voltage'].astype(float),
                  motor['armature_current'].astype(float), motor['speed'].astype(float),
                  notes=notes)

    st = pick_topic(bag, decoder, *TOPICS['scvt'])
    if st is not None:
        s = decoder.decode(st, _STAMP + ['variator_angle', 'input_speed', 'left_output_speed',
                                         'right_output_speed'],
                           generic=generic, progress=progress)
        used['scvt'] = (st, s.method, s.count, s.failed, s.note)
        if s.count:
            run.scvt_t = sec(_stamps(s, notes))
            run.variator_angle = s['variator_angle'].astype(float)
            run.input_speed = s['input_speed'].astype(float)
            run.left_output_speed = s['left_output_speed'].astype(float)
            run.right_output_speed = s['right_output_speed'].astype(float)
            run.wheel_t = run.scvt_t
            run.wheel_left = vehicle_mod.output_to_wheel_speed(run.left_output_speed,
                                                               params.vehicle)
            run.wheel_right = vehicle_mod.output_to_wheel_speed(run.right_output_speed,
                                                                params.vehicle)
            run.wheel_source = st
    else:
        notes.append('no scvt/state: no variator angle (no spin-loss estimate); wheel '
                     'speeds from joint_states')
    jt = pick_topic(bag, decoder, *TOPICS['joints'])
    if jt is not None:
        _load_joints(run, decoder, jt, sec, notes, generic, progress, used)
    else:
        notes.append('no joint_states: load work from the wheel speeds')
    ot = pick_topic(bag, decoder, *TOPICS['odom'])
    if ot is not None:
        o = decoder.decode(ot, _STAMP + ['pose.pose.position.x', 'pose.pose.position.y'],
                           generic=generic, progress=progress)
        used['odom'] = (ot, o.method, o.count, o.failed, o.note)
        if o.count:
            run.odom_t = sec(_stamps(o, notes))
            run.odom_x = o['pose.pose.position.x'].astype(float)
            run.odom_y = o['pose.pose.position.y'].astype(float)
    else:
        notes.append('no odom: distance from the wheel speeds')
    mi = pick_topic(bag, decoder, *TOPICS['mission'])
    if mi is not None:
        m = decoder.decode(mi, _STAMP + ['mission_name', 'segment_index', 'segment_type',
                                         'segment_label', 'elapsed'],
                           generic=generic, progress=progress)
        used['mission'] = (mi, m.method, m.count, m.failed, m.note)
        if m.count:
            run.mission_t = sec(_stamps(m, notes))
            run.mission_index = np.asarray(m['segment_index'], np.int64)
            run.mission_type = np.asarray(m['segment_type'], np.int64)
            run.mission_label = np.asarray(m['segment_label'], object)
            run.mission_names = np.asarray(m['mission_name'], object)
            run.mission_elapsed = np.asarray(m['elapsed'], float)
            named = [str(n) for n in run.mission_names if str(n)]
            run.mission_name = named[0] if named else ''
    info = {'topics': used, 'skipped': dict(decoder.skipped)}
    return run, info
