"""
Synthetic MOSTS bags with known signals, for tests and benchmarks.

Pure Python (numpy + rosbags typestore). Messages are made in bulk: one message is
serialized with the library, its fixed layout compiled (:mod:`.fastcdr`) and the
fields of all messages filled through the structured dtype -- the inverse of the bulk
decoder, so generating a million messages takes seconds.

Mission progress (``mission/state``) comes in two forms: ``segment_times`` (one mission
from t = 0 on, its segments switching at those times, no end state) or ``missions``
(:class:`SyntheticMission`: IDLE before the first goal, each mission's segments from
its acceptance, DONE or ABORTED held after its end, as the variator planner publishes
them), each at 10 Hz and at every change.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import fastcdr
from .types import make_typestore
from .writer import BagRecorder, make_qos

__all__ = ['bulk_serialize', 'SyntheticRun', 'SyntheticMission', 'write_synthetic_bag',
           'STAMP0_NS', 'JOINT_NAMES', 'DONE', 'ABORTED']

STAMP0_NS = 1_797_000_000_000_000_000
JOINT_NAMES = ('input_shaft_joint', 'left_wheel_joint', 'right_wheel_joint', 'variator_joint')
IDLE, DONE, ABORTED = 0, 6, 7


def bulk_serialize(store, msgtype: str, template, n: int, values: dict) -> list:
    """
    Serialize ``n`` CDR messages equal to ``template`` except the fields in ``values``.

    ``values``: path -> array of n.
    """
    raw = bytes(store.serialize_cdr(template, msgtype))
    layout = fastcdr.compile_layout(store, msgtype, raw)
    rows = np.tile(np.frombuffer(raw, dtype=np.uint8), (n, 1))   # keeps every byte
    rec = rows.view(layout.dtype).reshape(-1)
    for path, v in values.items():
        rec[path] = v
    blob = rows.tobytes()
    size = layout.size
    return [blob[k * size:(k + 1) * size] for k in range(n)]


def _stamp(store, ns):
    T = store.types['builtin_interfaces/msg/Time']
    H = store.types['std_msgs/msg/Header']
    return H(T(*divmod(int(ns), 1_000_000_000)), 'base_link')


@dataclass(frozen=True)
class SyntheticMission:
    """
    One goal of a synthetic run: its window, its end and its segment types.

    Accepted at ``t_start``, ended at ``t_end`` with ``end_type`` (DONE or ABORTED; ``t_end``
    None: still running when the bag ends). The window is shared equally by ``segment_types``
    (MissionState segment types).
    """

    name: str
    t_start: float
    t_end: float | None
    end_type: int = DONE
    segment_types: tuple = (1, 2, 3, 4, 1)


class SyntheticRun:
    """
    A synthetic run with known signals.

    v(t) = v0 + v1 sin(w t), i(t) = i0 + i1 cos(2 w t) at ``rate`` Hz; motor speed wm0 + wm1 t;
    variator angle ``theta``; mission segments switch at ``segment_times`` (or ``missions``);
    the robot drives along x at ``speed``.
    """

    def __init__(self, duration=10.0, rate=1000.0, v0=12.0, v1=0.5, i0=5.0, i1=2.0,
                 w=1.3, segment_times=(0.0, 4.0, 6.0, 9.0), speed=0.8, wheel_gear=4.0,
                 wheel_radius=0.08, jitter=0.0, seed=0, missions=None, wm0=700.0, wm1=0.0,
                 theta=0.05):
        self.duration, self.rate = duration, rate
        self.v0, self.v1, self.i0, self.i1, self.w = v0, v1, i0, i1, w
        self.segment_times = tuple(segment_times)
        self.missions = None if missions is None else tuple(missions)
        self.speed = speed
        self.wm0, self.wm1, self.theta = wm0, wm1, theta
        n = int(round(duration * rate)) + 1
        t = np.arange(n) / rate
        if jitter:
            rng = np.random.default_rng(seed)
            t = t + rng.uniform(-jitter, jitter, n) / rate
            t[0] = 0.0
            t = np.sort(t)
        self.t = t
        self.wheel_speed = speed / wheel_radius          # [rad/s], both wheels
        self.wheel = np.full(n, self.wheel_speed)
        self.output = self.wheel * wheel_gear

    def voltage(self, t):
        return self.v0 + self.v1 * np.sin(self.w * t)

    def current(self, t):
        return self.i0 + self.i1 * np.cos(2 * self.w * t)

    def motor_speed(self, t):
        return self.wm0 + self.wm1 * np.asarray(t, float)

    def energy_exact(self, a=0.0, b=None):
        """∫_a^b v i dt in closed form (v, i > 0 here)."""
        b = self.t[-1] if b is None else b
        v0, v1, i0, i1, w = self.v0, self.v1, self.i0, self.i1, self.w

        def F(t):
            # v0 i0 t - v1 i0 cos(wt)/w + v0 i1 sin(2wt)/(2w)
            # + v1 i1 ∫ sin(wt) cos(2wt) = v1 i1 [cos(wt)/(2w) - cos(3wt)/(6w)]
            return (v0 * i0 * t - v1 * i0 * np.cos(w * t) / w
                    + v0 * i1 * np.sin(2 * w * t) / (2 * w)
                    + v1 * i1 * (np.cos(w * t) / (2 * w) - np.cos(3 * w * t) / (6 * w)))
        return float(F(b) - F(a))

    def mission_states(self):
        """
        Return the rows of mission/state: the 10 Hz grid plus every change.

        Each row is (t, name, index, count, type, label).
        """
        t_last = float(self.t[-1])
        if self.missions is None:
            types = [1, 2, 3, 4, 1, 6]
            out = []
            for tk in np.arange(0.0, t_last + 1e-9, 0.1):
                seg = max(int(np.searchsorted(self.segment_times, tk, 'right')) - 1, 0)
                out.append((float(tk), 'synthetic', seg, len(self.segment_times),
                            types[seg % len(types)], f'segment {seg}'))
            return out
        changes = [(0.0, '', 0, 0, IDLE, 'idle')]
        starts = [m.t_start for m in self.missions[1:]] + [t_last]
        for m, t_next in zip(self.missions, starts):
            end = t_next if m.t_end is None else m.t_end
            k = len(m.segment_types)
            for j, typ in enumerate(m.segment_types):
                changes.append((m.t_start + j * (end - m.t_start) / k, m.name, j, k, typ,
                                f'{m.name} segment {j}'))
            if m.t_end is not None:
                changes.append((m.t_end, m.name, k - 1, k, m.end_type,
                                'mission complete' if m.end_type == DONE else 'aborted'))
        changes.sort(key=lambda c: c[0])
        times = sorted(set(np.round(np.arange(0.0, t_last + 1e-9, 0.1), 9).tolist())
                       | {c[0] for c in changes if c[0] <= t_last})
        out = []
        for tk in times:
            cur = [c for c in changes if c[0] <= tk + 1e-12][-1]
            out.append((tk,) + cur[1:])
        return out


def write_synthetic_bag(path, run: SyntheticRun | None = None, storage='mcap',
                        with_scvt=True, with_odom=True, with_mission=True, with_joints=True,
                        drop=None, store=None):
    """
    Write a bag of ``run`` and return the SyntheticRun.

    ``drop`` = (t_a, t_b) removes motor samples in a gap.
    """
    run = run or SyntheticRun()
    store = store or make_typestore()
    rec = BagRecorder(path, storage=storage, compression='zstd' if storage == 'mcap'
                      else 'none', typestore=store)
    t = run.t
    ns = STAMP0_NS + np.round(t * 1e9).astype(np.int64)
    keep = np.ones(t.size, bool)
    if drop is not None:
        keep &= ~((t > drop[0]) & (t < drop[1]))
    streams = []
    M = store.types['scvt_msgs/msg/MotorState']
    motor = bulk_serialize(store, 'scvt_msgs/msg/MotorState',
                           M(_stamp(store, 0), 0.0, 0.0, 0.0), int(keep.sum()), {
                               'header.stamp.sec': ns[keep] // 1_000_000_000,
                               'header.stamp.nanosec': ns[keep] % 1_000_000_000,
                               'armature_voltage': run.voltage(t[keep]),
                               'armature_current': run.current(t[keep]),
                               'speed': run.motor_speed(t[keep])})
    streams.append(('/motor/state', 'scvt_msgs/msg/MotorState', ns[keep], motor,
                    make_qos('best_effort', depth=5)))
    if with_scvt:
        S = store.types['scvt_msgs/msg/ScvtState']
        scvt = bulk_serialize(store, 'scvt_msgs/msg/ScvtState',
                              S(_stamp(store, 0), run.theta, 0.0, 700.0, 0.0, 0.0, 0.0, 0.0,
                                False, 0.5), t.size, {
                                  'header.stamp.sec': ns // 1_000_000_000,
                                  'header.stamp.nanosec': ns % 1_000_000_000,
                                  'input_speed': run.motor_speed(t),
                                  'left_output_speed': run.output,
                                  'right_output_speed': run.output})
        streams.append(('/scvt/state', 'scvt_msgs/msg/ScvtState', ns, scvt,
                        make_qos('best_effort', depth=5)))
    step = max(1, int(round(run.rate / 50.0)))
    if with_joints:
        J = store.types['sensor_msgs/msg/JointState']
        tj, nj = t[::step], ns[::step]
        wheel_angle = run.wheel_speed * tj
        pos = np.stack([run.wm0 * tj + 0.5 * run.wm1 * tj ** 2, wheel_angle, wheel_angle,
                        np.full(tj.size, run.theta)], 1)
        vel = np.stack([run.motor_speed(tj), np.full(tj.size, run.wheel_speed),
                        np.full(tj.size, run.wheel_speed), np.zeros(tj.size)], 1)
        tmpl = J(_stamp(store, 0), list(JOINT_NAMES), np.zeros(4), np.zeros(4), np.zeros(0))
        joints = bulk_serialize(store, 'sensor_msgs/msg/JointState', tmpl, tj.size, {
            'header.stamp.sec': nj // 1_000_000_000,
            'header.stamp.nanosec': nj % 1_000_000_000, 'position': pos, 'velocity': vel})
        streams.append(('/joint_states', 'sensor_msgs/msg/JointState', nj, joints,
                        make_qos('best_effort', depth=5)))
    if with_odom:
        Od = store.types['nav_msgs/msg/Odometry']
        tmpl = Od(_stamp(store, 0), 'base_link',
                  store.types['geometry_msgs/msg/PoseWithCovariance'](
                      store.types['geometry_msgs/msg/Pose'](
                          store.types['geometry_msgs/msg/Point'](0.0, 0.0, 0.0),
                          store.types['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0)),
                      np.zeros(36)),
                  store.types['geometry_msgs/msg/TwistWithCovariance'](
                      store.types['geometry_msgs/msg/Twist'](
                          store.types['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0),
                          store.types['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0)),
                      np.zeros(36)))
        tmpl.header.frame_id = 'odom'
        ostep = max(1, int(round(run.rate / 100.0)))
        to, no = t[::ostep], ns[::ostep]
        odom = bulk_serialize(store, 'nav_msgs/msg/Odometry', tmpl, to.size, {
            'header.stamp.sec': no // 1_000_000_000,
            'header.stamp.nanosec': no % 1_000_000_000,
            'pose.pose.position.x': run.speed * to})
        streams.append(('/odom', 'nav_msgs/msg/Odometry', no, odom,
                        make_qos('best_effort', depth=5)))
    if with_mission:
        MS = store.types['scvt_msgs/msg/MissionState']
        msgs, mns = [], []
        for tk, name, idx, count, typ, label in run.mission_states():
            nk = STAMP0_NS + int(round(tk * 1e9))
            m = MS(_stamp(store, nk), name, idx, count, typ, label, 0.0, float(tk), 0.0)
            msgs.append(bytes(store.serialize_cdr(m, 'scvt_msgs/msg/MissionState')))
            mns.append(nk)
        streams.append(('/mission/state', 'scvt_msgs/msg/MissionState',
                        np.asarray(mns, np.int64), msgs,
                        make_qos('reliable', 'transient_local', depth=1)))
    handles = [rec.add_topic(name, typ, [qos]) for name, typ, _n, _m, qos in streams]
    # interleave by time as a recorder would
    allt = np.concatenate([s[2] for s in streams])
    src = np.concatenate([np.full(len(s[3]), k) for k, s in enumerate(streams)])
    idx = np.concatenate([np.arange(len(s[3])) for s in streams])
    order = np.lexsort((src, allt))
    write = rec.write
    for k in order.tolist():
        s = src[k]
        write(handles[s], int(allt[k]), streams[s][3][idx[k]])
    rec.close()
    return run
