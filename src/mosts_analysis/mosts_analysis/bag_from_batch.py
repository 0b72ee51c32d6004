"""
Bags from the batch mode: a batch mission run written as a rosbag2 bag.

A mission run by :func:`mosts_sim.batch.run_mission` (the same cores as the node graph, in
one process) and written as a rosbag2 bag in the recorded topics' formats, as the recorder
would have written it from the sim graph.

Topics (:mod:`scvt_core.interfaces`): ``motor/state`` and ``scvt/state`` at
CONTROL_RATE (250 Hz of plant time, from :meth:`scvt_core.plant.Plant.hardware_sample`:
the plant's sensor model, with the options' seeded noise); ``joint_states``, ``odom``
and ``pivot_switch/state`` at SLOW_RATE (50 Hz; pivot_switch/state also at each change,
:class:`scvt_core.hardware.TelemetrySchedule`); ``mission/state`` at 10 Hz and at each
change of segment or phase, from the mission runner's output as the variator planner
publishes it. Stamps are plant time from :data:`~.bag.synth.STAMP0_NS` (or ``stamp0_ns``).

How the samples are taken: ``run_mission`` builds its plant and its mission runner by
the names ``Plant`` and ``MissionRunner`` of :mod:`mosts_sim.batch`. While a recording
runs, those names are bound to subclasses that sample the plant after its steps and
keep the runner's outputs; nothing else of the run changes (a lock serialises the
recordings of one process). The bag's metadata (custom data) carries the parameters
and plant options of the run: ``mosts.params`` (JSON of the dotted names) and
``mosts.options``.

    sim_bag OUT [--mission FILE] [--params FILE] [--losses] [--current-noise A] [--seed N]
"""
from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, field
import json
import sys

import numpy as np
from scvt_core import interfaces
from scvt_core.hardware import TelemetrySchedule
from scvt_core.params import flatten
from scvt_core.planning import MissionResult, Phase

from .bag.synth import _stamp, bulk_serialize, STAMP0_NS
from .bag.types import make_typestore
from .bag.writer import BagRecorder, make_qos

__all__ = ['SimRecording', 'record_mission', 'write_recording', 'bag_from_batch', 'main',
           'FAST_FIELDS']

# HardwareSample fields kept at the fast rate
FAST_FIELDS = ('stamp', 'variator_angle', 'variator_velocity', 'input_speed',
               'left_output_speed', 'right_output_speed', 'armature_voltage',
               'armature_current', 'input_angle', 'left_wheel_angle', 'right_wheel_angle',
               'left_wheel_speed', 'right_wheel_speed', 'x', 'y', 'yaw', 'linear_velocity',
               'yaw_rate', 'pivot_mode', 'pivot_motor_on', 'pivot_direction',
               'pivot_current', 'end_stop', 'slip', 'input_force', 'output_force',
               'traction_margin')
# MissionState segment types (scvt_msgs/MissionState), as the variator planner maps them
_SEG_IDLE, _SEG_STOPPING, _SEG_DONE, _SEG_ABORTED = 0, 5, 6, 7
_SEGMENT = {'straight': 1, 'wait': 1, 'switch_to_pivot': 2, 'pivot': 3, 'switch_to_drive': 4}
MISSION_STATE_PERIOD = 0.1


@dataclass
class SimRecording:
    """A batch run sampled as the hardware interface publishes it."""

    result: object                       # mosts_sim.batch.BatchResult
    params: object                       # MostsParams of the run
    options: object                      # PlantOptions of the run
    fast: dict                           # FAST_FIELDS -> array, one row per fast sample
    slow: np.ndarray                     # fast samples also on the slow topics (bool)
    pivot: np.ndarray                    # fast samples also on pivot_switch/state (bool)
    end_stop: np.ndarray                 # pivot_switch/state's end-stop flag of each
    mission: list = field(default_factory=list)   # (t, name, index, count, type, label,
    #                                                progress, elapsed, distance)


def _segment_type(out) -> int:
    if out.finished:
        return _SEG_DONE if out.result == MissionResult.SUCCEEDED else _SEG_ABORTED
    if out.phase == Phase.STOPPING:
        return _SEG_STOPPING
    return _SEGMENT.get(out.segment_type.value, _SEG_IDLE)


def _mission_states(outputs, name, count):
    """
    Return the mission/state rows, with the runner's last output.

    There is a row at each change of (segment, phase) and every 0.1 s of plant time.
    """
    rows = []
    next_t = -np.inf
    last_key = None
    for t, out in outputs:
        key = (out.segment_index, out.phase, out.finished)
        if key != last_key or t >= next_t - 1e-9:
            rows.append((t, name, int(out.segment_index), int(count), _segment_type(out),
                         str(out.label) if not out.finished else
                         ('mission complete' if _segment_type(out) == _SEG_DONE
                          else str(out.message)[:80]),
                         float(out.progress), float(out.elapsed), float(out.distance)))
            if t >= next_t - 1e-9:
                next_t = (t if not np.isfinite(next_t) else next_t) + MISSION_STATE_PERIOD
            last_key = key
    return rows


def record_mission(mission=None, params=None, options=None, losses: bool = True,
                   rate: float = interfaces.CONTROL_RATE, **batch_kw) -> SimRecording:
    """
    Run ``mission`` through the batch mode and sample it at ``rate`` [Hz] of plant time.

    ``mission`` is the paper's by default. ``batch_kw`` go to
    :func:`mosts_sim.batch.run_mission`.
    """
    from mosts_sim import batch as batch_mod  # noqa: PLC0415
    from scvt_core.params import load_parameters  # noqa: PLC0415
    from scvt_core.plant import PlantOptions  # noqa: PLC0415

    params = params or load_parameters()
    options = options or PlantOptions(losses=losses)
    every = round(1.0 / (rate * options.step))
    if every < 1 or abs(every * rate * options.step - 1.0) > 1e-6:
        raise ValueError(f'rate {rate:g} Hz: its period must be a whole number of plant '
                         f'steps of {options.step * 1e3:g} ms')
    rows, outputs = [], []
    steps = [0]

    def on_step(plant):
        # the plant sampled every `every` steps, and at the start
        if steps[0] % every == 0:
            rows.append(plant.hardware_sample(plant.state.t))
        steps[0] += 1

    res = batch_mod.run_mission(mission, params, options=options, on_step=on_step,
                                on_output=lambda t, out: outputs.append((float(t), out)),
                                **batch_kw)
    fast = {f: np.array([getattr(r, f) for r in rows],
                        dtype=bool if f in ('pivot_motor_on', 'end_stop', 'slip') else float)
            for f in FAST_FIELDS}
    sched = TelemetrySchedule(1.0 / interfaces.SLOW_RATE)
    dec = [sched.observe(r) for r in rows]
    count = 0
    if outputs:
        from scvt_core.planning import plan_mission  # noqa: PLC0415
        mission_arg = batch_mod.default_mission() if mission is None else mission
        count = len(plan_mission(mission_arg, params, predict=False).segments)
    return SimRecording(
        result=res, params=params, options=options, fast=fast,
        slow=np.array([d[0] for d in dec], bool), pivot=np.array([d[1] for d in dec], bool),
        end_stop=np.array([d[2] for d in dec], bool),
        mission=_mission_states(outputs, res.mission, count))


def _ns(t, stamp0_ns):
    return stamp0_ns + np.round(np.asarray(t, float) * 1e9).astype(np.int64)


def _sec_nsec(ns):
    return {'header.stamp.sec': ns // 1_000_000_000, 'header.stamp.nanosec': ns % 1_000_000_000}


def _odom_template(store):
    T = store.types
    pose = T['geometry_msgs/msg/PoseWithCovariance'](
        T['geometry_msgs/msg/Pose'](T['geometry_msgs/msg/Point'](0.0, 0.0, 0.0),
                                    T['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0)),
        np.array(interfaces.ODOM_POSE_COVARIANCE, float))
    twist = T['geometry_msgs/msg/TwistWithCovariance'](
        T['geometry_msgs/msg/Twist'](T['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0),
                                     T['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0)),
        np.array(interfaces.ODOM_TWIST_COVARIANCE, float))
    msg = T['nav_msgs/msg/Odometry'](_stamp(store, 0), interfaces.BASE_FRAME, pose, twist)
    msg.header.frame_id = interfaces.ODOM_FRAME
    return msg


def _streams(rec: SimRecording, store, stamp0_ns):
    f = rec.fast
    ns = _ns(f['stamp'], stamp0_ns)
    sensor, latched = (make_qos('best_effort', depth=5),
                       make_qos('reliable', 'transient_local', depth=1))
    reliable = make_qos('reliable', depth=10)
    T = store.types
    S = T['scvt_msgs/msg/ScvtState']
    scvt = bulk_serialize(store, 'scvt_msgs/msg/ScvtState',
                          S(_stamp(store, 0), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0),
                          ns.size, {**_sec_nsec(ns), **{k: f[k] for k in (
                              'variator_angle', 'variator_velocity', 'input_speed',
                              'left_output_speed', 'right_output_speed', 'input_force',
                              'output_force', 'slip', 'traction_margin')}})
    M = T['scvt_msgs/msg/MotorState']
    motor = bulk_serialize(store, 'scvt_msgs/msg/MotorState', M(_stamp(store, 0), 0.0, 0.0, 0.0),
                           ns.size, {**_sec_nsec(ns), 'armature_voltage': f['armature_voltage'],
                                     'armature_current': f['armature_current'],
                                     'speed': f['input_speed']})
    out = [('/scvt/state', 'scvt_msgs/msg/ScvtState', ns, scvt, sensor),
           ('/motor/state', 'scvt_msgs/msg/MotorState', ns, motor, sensor)]
    sl = np.nonzero(rec.slow)[0]
    nsl = ns[sl]
    J = T['sensor_msgs/msg/JointState']
    pos = np.stack([f['input_angle'][sl], f['left_wheel_angle'][sl], f['right_wheel_angle'][sl],
                    f['variator_angle'][sl]], 1)
    vel = np.stack([f['input_speed'][sl], f['left_wheel_speed'][sl],
                    f['right_wheel_speed'][sl], f['variator_velocity'][sl]], 1)
    tmpl = J(_stamp(store, 0), list(interfaces.JOINT_NAMES), np.zeros(4), np.zeros(4),
             np.zeros(0))
    joints = bulk_serialize(store, 'sensor_msgs/msg/JointState', tmpl, sl.size,
                            {**_sec_nsec(nsl), 'position': pos, 'velocity': vel})
    yaw = f['yaw'][sl]
    odom = bulk_serialize(store, 'nav_msgs/msg/Odometry', _odom_template(store), sl.size, {
        **_sec_nsec(nsl), 'pose.pose.position.x': f['x'][sl], 'pose.pose.position.y': f['y'][sl],
        'pose.pose.orientation.z': np.sin(0.5 * yaw), 'pose.pose.orientation.w': np.cos(0.5 * yaw),
        'twist.twist.linear.x': f['linear_velocity'][sl],
        'twist.twist.angular.z': f['yaw_rate'][sl]})
    out += [('/joint_states', 'sensor_msgs/msg/JointState', nsl, joints, sensor),
            ('/odom', 'nav_msgs/msg/Odometry', nsl, odom, reliable)]
    pv = np.nonzero(rec.pivot)[0]
    P = T['scvt_msgs/msg/PivotSwitchState']
    on = f['pivot_motor_on'][pv]
    piv = bulk_serialize(store, 'scvt_msgs/msg/PivotSwitchState',
                         P(_stamp(store, 0), 0, False, 0, 0.0, False), pv.size, {
                             **_sec_nsec(ns[pv]), 'mode': f['pivot_mode'][pv].astype(np.uint8),
                             'motor_on': on,
                             'motor_direction': np.where(on, f['pivot_direction'][pv],
                                                         0).astype(np.int8),
                             'motor_current': f['pivot_current'][pv],
                             'end_stop': rec.end_stop[pv]})
    out.append(('/pivot_switch/state', 'scvt_msgs/msg/PivotSwitchState', ns[pv], piv, sensor))
    if rec.mission:
        MS = T['scvt_msgs/msg/MissionState']
        mns = _ns([m[0] for m in rec.mission], stamp0_ns)
        msgs = []
        for nk, (_t, name, idx, count, typ, label, prog, ela, dist) in zip(mns, rec.mission):
            m = MS(_stamp(store, int(nk)), name, idx, count, typ, label, prog, ela, dist)
            msgs.append(bytes(store.serialize_cdr(m, 'scvt_msgs/msg/MissionState')))
        out.append(('/mission/state', 'scvt_msgs/msg/MissionState', mns, msgs, latched))
    return out


def write_recording(path, rec: SimRecording, storage: str = 'mcap',
                    stamp0_ns: int = STAMP0_NS, store=None, topics=None) -> str:
    """
    Write ``rec`` as a bag at ``path`` (a new directory).

    ``topics``: the names to write (default all: /motor/state, /scvt/state, /joint_states,
    /odom, /pivot_switch/state, /mission/state).
    """
    store = store or make_typestore()
    o = rec.options
    custom = {'mosts.source': 'mosts_analysis.bag_from_batch',
              'mosts.params': json.dumps(flatten(rec.params), sort_keys=True),
              'mosts.options': json.dumps(dataclasses.asdict(o), sort_keys=True, default=str)}
    streams = [s for s in _streams(rec, store, stamp0_ns)
               if topics is None or s[0] in topics]
    bag = BagRecorder(path, storage=storage, compression='zstd' if storage == 'mcap' else 'none',
                      typestore=store, custom_data=custom)
    try:
        handles = [bag.add_topic(name, typ, [qos]) for name, typ, _n, _m, qos in streams]
        allt = np.concatenate([s[2] for s in streams])
        src = np.concatenate([np.full(len(s[3]), k) for k, s in enumerate(streams)])
        idx = np.concatenate([np.arange(len(s[3])) for s in streams])
        write = bag.write
        for k in np.lexsort((src, allt)).tolist():
            s = src[k]
            write(handles[s], int(allt[k]), streams[s][3][idx[k]])
    finally:
        bag.close()
    return str(path)


def bag_from_batch(path, mission=None, params=None, options=None, losses: bool = True,
                   storage: str = 'mcap', **batch_kw) -> SimRecording:
    """:func:`record_mission` then :func:`write_recording` to ``path``."""
    rec = record_mission(mission, params, options, losses, **batch_kw)
    write_recording(path, rec, storage)
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='sim_bag', description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('out', help='bag directory to create')
    ap.add_argument('--mission', help='mission YAML (default config/missions/paper.yaml)')
    ap.add_argument('--params', help='parameter file (default config/mosts.yaml)')
    ap.add_argument('--losses', action='store_true', help='spin loss and bearing friction on')
    ap.add_argument('--current-noise', type=float, default=0.0,
                    help='current sensor noise, std dev [A]')
    ap.add_argument('--seed', type=int, default=0, help='seed of the sensor noise')
    ap.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    a = ap.parse_args(argv)
    try:
        from scvt_core.params import load_parameters  # noqa: PLC0415
        from scvt_core.plant import PlantOptions  # noqa: PLC0415
        params = load_parameters(a.params)
        opts = PlantOptions(losses=a.losses, current_noise=a.current_noise, seed=a.seed)
        rec = bag_from_batch(a.out, a.mission, params, opts, storage=a.storage)
    except (ValueError, OSError, RuntimeError) as exc:
        print(f'sim_bag: {exc}', file=sys.stderr)
        return 2
    r = rec.result
    print(f'{a.out}: mission {r.mission!r} {r.result.value if r.result else "unfinished"}, '
          f'{r.duration:.3f} s, {r.energy:.2f} J, {rec.fast["stamp"].size} samples at '
          f'{interfaces.CONTROL_RATE:g} Hz')
    return 0


if __name__ == '__main__':
    sys.exit(main())
