"""From a bag to the series of one run (:class:`~.account.RunData`).

Pure Python, no rclpy. Topics are found by type and name suffix, so bags recorded in a
namespace (``/robot1/motor/state``) and by ``ros2 bag record`` (absolute names) work.
"""
from __future__ import annotations

import numpy as np

from scvt_core import vehicle as vehicle_mod
from .account import RunData
from .decode import BagDecoder

__all__ = ['MissingTopicError', 'pick_topic', 'load_run', 'TOPICS']

# role -> (type, name suffix)
TOPICS = {
    'motor': ('scvt_msgs/msg/MotorState', 'motor/state'),
    'scvt': ('scvt_msgs/msg/ScvtState', 'scvt/state'),
    'odom': ('nav_msgs/msg/Odometry', 'odom'),
    'joints': ('sensor_msgs/msg/JointState', 'joint_states'),
    'mission': ('scvt_msgs/msg/MissionState', 'mission/state'),
}


class MissingTopicError(LookupError):
    """A topic the account needs is not in the bag (message names it)."""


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


def _stamps(arr, note_list, what):
    ns = arr.stamp_ns()
    if ns.size and np.all(ns == 0):
        note_list.append(f'{arr.topic}: header stamps are all zero; used receive time')
        return arr.log_time.astype(np.int64)
    return ns


def load_run(bag, params, decoder: BagDecoder | None = None, progress=None,
             generic: bool = False) -> tuple[RunData, dict]:
    """Decode the topics of the account. Returns (run, info) where info names the
    topics used, the decode method per topic and counts."""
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
    motor = decoder.decode(mt, ['header.stamp.sec', 'header.stamp.nanosec',
                                'armature_voltage', 'armature_current', 'speed'],
                           generic=generic, progress=progress)
    used['motor'] = (mt, motor.method, motor.count, motor.failed, motor.note)
    if motor.count == 0:
        raise MissingTopicError(f'{mt} holds no messages: nothing to account')
    m_ns = _stamps(motor, notes, 'motor')
    t0 = int(m_ns[np.isfinite(m_ns)].min()) if m_ns.size else 0
    sec = lambda ns: (np.asarray(ns, np.int64) - t0) * 1e-9  # noqa: E731
    run = RunData(t0, sec(m_ns), motor['armature_voltage'].astype(float),
                  motor['armature_current'].astype(float), motor['speed'].astype(float),
                  notes=notes)

    st = pick_topic(bag, decoder, *TOPICS['scvt'])
    if st is not None:
        s = decoder.decode(st, ['header.stamp.sec', 'header.stamp.nanosec', 'variator_angle',
                                'input_speed', 'left_output_speed', 'right_output_speed'],
                           generic=generic, progress=progress)
        used['scvt'] = (st, s.method, s.count, s.failed, s.note)
        if s.count:
            run.scvt_t = sec(_stamps(s, notes, 'scvt'))
            run.variator_angle = s['variator_angle'].astype(float)
            run.left_output_speed = s['left_output_speed'].astype(float)
            run.right_output_speed = s['right_output_speed'].astype(float)
            run.wheel_t = run.scvt_t
            run.wheel_left = vehicle_mod.output_to_wheel_speed(run.left_output_speed,
                                                               params.vehicle)
            run.wheel_right = vehicle_mod.output_to_wheel_speed(run.right_output_speed,
                                                                params.vehicle)
            run.wheel_source = st
    else:
        notes.append('no scvt/state: no variator angle; wheel speeds from joint_states')
    if run.wheel_t is None:
        jt = pick_topic(bag, decoder, *TOPICS['joints'])
        if jt is not None:
            j = decoder.decode(jt, ['header.stamp.sec', 'header.stamp.nanosec', 'name',
                                    'velocity'], generic=True, progress=progress)
            used['joints'] = (jt, j.method, j.count, j.failed, j.note)
            tl, wl, wr = [], [], []
            for k in range(j.count):
                names = list(j['name'][k])
                vel = np.asarray(j['velocity'][k], float)
                try:
                    a, b = names.index('left_wheel_joint'), names.index('right_wheel_joint')
                except ValueError:
                    continue
                if max(a, b) < vel.size:
                    tl.append(k)
                    wl.append(vel[a])
                    wr.append(vel[b])
            if tl:
                ns = _stamps(j, notes, 'joints')[np.asarray(tl)]
                run.wheel_t, run.wheel_left, run.wheel_right = sec(ns), np.array(wl), np.array(wr)
                run.wheel_source = jt
    ot = pick_topic(bag, decoder, *TOPICS['odom'])
    if ot is not None:
        o = decoder.decode(ot, ['header.stamp.sec', 'header.stamp.nanosec',
                                'pose.pose.position.x', 'pose.pose.position.y'],
                           generic=generic, progress=progress)
        used['odom'] = (ot, o.method, o.count, o.failed, o.note)
        if o.count:
            run.odom_t = sec(_stamps(o, notes, 'odom'))
            run.odom_x = o['pose.pose.position.x'].astype(float)
            run.odom_y = o['pose.pose.position.y'].astype(float)
    else:
        notes.append('no odom: distance from the wheel speeds')
    mi = pick_topic(bag, decoder, *TOPICS['mission'])
    if mi is not None:
        m = decoder.decode(mi, ['header.stamp.sec', 'header.stamp.nanosec', 'mission_name',
                                'segment_index', 'segment_type', 'segment_label'],
                           generic=generic, progress=progress)
        used['mission'] = (mi, m.method, m.count, m.failed, m.note)
        if m.count:
            run.mission_t = sec(_stamps(m, notes, 'mission'))
            run.mission_index = np.asarray(m['segment_index'], np.int64)
            run.mission_type = np.asarray(m['segment_type'], np.int64)
            run.mission_label = np.asarray(m['segment_label'], object)
            run.mission_name = str(m['mission_name'][0])
    else:
        notes.append('no mission/state: the run is accounted as one segment')
    info = {'topics': used, 'skipped': dict(decoder.skipped)}
    return run, info
