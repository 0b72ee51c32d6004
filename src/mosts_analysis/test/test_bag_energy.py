"""Energy account from bags: analytic integral, segments, gaps, fast path vs reference."""
import math

from mosts_analysis.bag import fastcdr
from mosts_analysis.bag.decode import BagDecoder
from mosts_analysis.bag.storage import open_bag, Piece
from mosts_analysis.bag.synth import SyntheticRun, write_synthetic_bag
from mosts_analysis.bag.types import make_typestore
from mosts_analysis.energy_report import report
import numpy as np
import pytest


@pytest.fixture(scope='module')
def store():
    return make_typestore()


@pytest.fixture(scope='module')
def synthetic(tmp_path_factory, store):
    path = tmp_path_factory.mktemp('energy') / 'run'
    run = write_synthetic_bag(path, SyntheticRun(duration=10.0), store=store)
    return path, run


def test_energy_matches_analytic_integral(synthetic):
    path, run = synthetic
    acc, _run, _bag = report(path, baseline=False)
    exact = run.energy_exact()
    # trapezoid at 1 kHz on these smooth signals: error ~ h^2/12 * |f''| ~ 1e-8 relative
    assert acc['energy'] == pytest.approx(exact, rel=1e-7)
    assert acc['samples'] == run.t.size
    assert acc['gaps'] == []
    assert acc['average_power'] == pytest.approx(exact / run.t[-1], rel=1e-7)
    assert acc['distance'] == pytest.approx(run.speed * run.t[-1], rel=1e-9)
    assert acc['distance_source'].endswith('odom')


def test_segments_partition_the_run(synthetic):
    path, run = synthetic
    acc, _run, _bag = report(path, baseline=False)
    segs = acc['segments']
    assert [s['index'] for s in segs] == [0, 1, 2, 3]
    assert sum(s['energy'] for s in segs) == pytest.approx(acc['energy'], rel=1e-12)
    bounds = list(run.segment_times) + [run.t[-1]]
    for s, a, b in zip(segs, bounds[:-1], bounds[1:]):
        assert s['t_start'] == pytest.approx(a, abs=1e-9)
        assert s['energy'] == pytest.approx(run.energy_exact(a, b), rel=1e-6)


def test_fast_path_equals_reference_path(synthetic):
    path, _run = synthetic
    fast, _r, _b = report(path, baseline=False)
    ref, _r, _b = report(path, baseline=False, generic=True)
    assert fast['bag']['used']['motor']['decode'] == 'bulk'
    assert ref['bag']['used']['motor']['decode'] == 'generic'
    assert fast['energy'] == pytest.approx(ref['energy'], rel=1e-9)
    for a, b in zip(fast['segments'], ref['segments']):
        assert a['energy'] == pytest.approx(b['energy'], rel=1e-9)


def test_gap_is_reported_not_bridged(tmp_path, store):
    run = SyntheticRun(duration=6.0)
    write_synthetic_bag(tmp_path / 'gap', run, drop=(3.0, 3.5), store=store)
    acc, _r, _b = report(tmp_path / 'gap', baseline=False)
    assert len(acc['gaps']) == 1
    a, b = acc['gaps'][0]
    assert a == pytest.approx(3.0, abs=1.5e-3) and b == pytest.approx(3.5, abs=1.5e-3)
    expected = run.energy_exact(0.0, a) + run.energy_exact(b, run.t[-1])
    assert acc['energy'] == pytest.approx(expected, rel=1e-6)
    assert acc['gap_time'] == pytest.approx(0.5, abs=3e-3)


def test_irregular_sampling(tmp_path, store):
    run = SyntheticRun(duration=5.0, jitter=0.4, seed=3)
    write_synthetic_bag(tmp_path / 'jit', run, with_mission=False, store=store)
    acc, _r, _b = report(tmp_path / 'jit', baseline=False)
    assert acc['sampling']['irregular_intervals'] > 100
    assert acc['energy'] == pytest.approx(run.energy_exact(0.0, run.t[-1]), rel=1e-6)
    assert len(acc['segments']) == 1


def test_sqlite3_bag(tmp_path, store):
    run = SyntheticRun(duration=3.0)
    write_synthetic_bag(tmp_path / 'sq', run, storage='sqlite3', store=store)
    acc, _r, bag = report(tmp_path / 'sq', baseline=False)
    assert bag.storage == 'sqlite3'
    assert acc['energy'] == pytest.approx(run.energy_exact(), rel=1e-7)


def _pieces(raws):
    lens = np.array([len(r) for r in raws], np.int64)
    offs = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
    return [Piece(np.frombuffer(b''.join(raws), np.uint8), offs, lens,
                  np.arange(len(raws), dtype=np.int64))]


def test_bulk_layouts_match_the_deserializer(store):
    T = store.types['builtin_interfaces/msg/Time']
    H = store.types['std_msgs/msg/Header']
    P = store.types['scvt_msgs/msg/PivotSwitchState']
    rng = np.random.default_rng(1)
    raws = [bytes(store.serialize_cdr(
        P(H(T(k, 7 * k), 'base_link'), k % 4, bool(k % 2), int(k % 3) - 1,
          float(rng.normal()), bool(k % 5 == 0)), 'scvt_msgs/msg/PivotSwitchState'))
        for k in range(50)]
    lay = fastcdr.compile_layout(store, 'scvt_msgs/msg/PivotSwitchState', raws[0])
    rec = fastcdr.decode_fixed(lay, _pieces(raws))
    fastcdr.verify_layout(store, lay, rec, list(enumerate(raws)))   # every message
    assert rec['motor_direction'].tolist() == [int(k % 3) - 1 for k in range(50)]
    J = store.types['sensor_msgs/msg/JointState']
    names = ['input_shaft', 'left_wheel_joint', 'right_wheel_joint', 'variator_joint']
    raws = [bytes(store.serialize_cdr(J(H(T(k, 0), ''), names, rng.normal(size=4),
                                        rng.normal(size=4), np.zeros(0)),
                                      'sensor_msgs/msg/JointState')) for k in range(20)]
    lay = fastcdr.compile_layout(store, 'sensor_msgs/msg/JointState', raws[0])
    rec = fastcdr.decode_fixed(lay, _pieces(raws))
    fastcdr.verify_layout(store, lay, rec, list(enumerate(raws)))


def test_layout_change_falls_back_to_generic(tmp_path, store):
    """
    A frame_id that changes length mid-bag breaks the single fixed layout.

    It is detected, and the messages are decoded correctly (one layout per size, or the generic
    path) -- identical to the per-message reference.
    """
    T = store.types['builtin_interfaces/msg/Time']
    H = store.types['std_msgs/msg/Header']
    M = store.types['scvt_msgs/msg/MotorState']
    raws = [bytes(store.serialize_cdr(M(H(T(k, 0), 'base_link' if k < 5 else 'b'),
                                        12.0, float(k), 1.0), 'scvt_msgs/msg/MotorState'))
            for k in range(10)]
    lay = fastcdr.compile_layout(store, 'scvt_msgs/msg/MotorState', raws[0])
    with pytest.raises(fastcdr.LayoutError):
        fastcdr.decode_fixed(lay, _pieces(raws))
    from mosts_analysis.bag.writer import BagRecorder
    rec = BagRecorder(tmp_path / 'b', typestore=store)
    h = rec.add_topic('/motor/state', 'scvt_msgs/msg/MotorState')
    for k, r in enumerate(raws):
        rec.write(h, k, r)
    rec.close()
    bag = open_bag(tmp_path / 'b')
    dec = BagDecoder(bag)
    arr = dec.decode('/motor/state', ['armature_current', 'header.frame_id'])
    assert arr.method == 'bulk (2 layouts)'
    assert arr['armature_current'].tolist() == [float(k) for k in range(10)]
    assert arr['header.frame_id'].tolist() == ['base_link'] * 5 + ['b'] * 5
    ref = dec.decode('/motor/state', ['armature_current', 'header.frame_id'], generic=True)
    assert ref.method == 'generic'
    assert ref['header.frame_id'].tolist() == arr['header.frame_id'].tolist()


def test_same_size_different_string_lengths_stay_bulk(tmp_path, store):
    """
    Messages of one size whose strings differ in length decode in bulk.

    Such messages (mission/state: 'run 1' and 'idle' pad to the same size) have different
    layouts: grouped by layout, not only by size, they decode in bulk, identical to the
    per-message reference, without a note (no 'generic path: string or sequence lengths differ'
    in the report).
    """
    T = store.types['builtin_interfaces/msg/Time']
    H = store.types['std_msgs/msg/Header']
    M = store.types['scvt_msgs/msg/MissionState']
    names = [('paper', 'run 1'), ('paper', 'idle'), ('paperX', 'run 12'), ('pap', 'ru')]
    raws = [bytes(store.serialize_cdr(M(H(T(k, 0), 'base_link'), names[k % 4][0], k, 9, k % 6,
                                        names[k % 4][1], 0.5, 0.1 * k, 0.0),
                                      'scvt_msgs/msg/MissionState')) for k in range(40)]
    sizes = {len(r) for r in raws[:3]}
    assert len(sizes) == 1, 'the first three share one size (padding), with other lengths'
    from mosts_analysis.bag.writer import BagRecorder
    rec = BagRecorder(tmp_path / 'm', typestore=store)
    h = rec.add_topic('/mission/state', 'scvt_msgs/msg/MissionState')
    for k, r in enumerate(raws):
        rec.write(h, k, r)
    rec.close()
    dec = BagDecoder(open_bag(tmp_path / 'm'))
    paths = ['header.stamp.sec', 'mission_name', 'segment_index', 'segment_type',
             'segment_label', 'elapsed']
    arr = dec.decode('/mission/state', paths)
    assert arr.method.startswith('bulk') and arr.note == '', (arr.method, arr.note)
    assert arr['segment_label'].tolist() == [names[k % 4][1] for k in range(40)]
    assert arr['mission_name'].tolist() == [names[k % 4][0] for k in range(40)]
    assert arr['segment_index'].tolist() == list(range(40))
    ref = dec.decode('/mission/state', paths, generic=True)
    for p in paths:
        assert ref[p].tolist() == arr[p].tolist(), p


def test_non_finite_samples_counted(tmp_path, store):
    from mosts_analysis.bag.writer import BagRecorder
    from mosts_analysis.bag.synth import STAMP0_NS, bulk_serialize, _stamp
    M = store.types['scvt_msgs/msg/MotorState']
    n = 1001
    t = np.arange(n) * 1e-3
    cur = np.full(n, 2.0)
    cur[500] = math.nan
    ns = STAMP0_NS + np.round(t * 1e9).astype(np.int64)
    raws = bulk_serialize(store, 'scvt_msgs/msg/MotorState', M(_stamp(store, 0), 0., 0., 0.),
                          n, {'header.stamp.sec': ns // 10**9, 'header.stamp.nanosec':
                              ns % 10**9, 'armature_voltage': np.full(n, 10.0),
                              'armature_current': cur})
    rec = BagRecorder(tmp_path / 'nan', typestore=store)
    h = rec.add_topic('/motor/state', 'scvt_msgs/msg/MotorState')
    for k in range(n):
        rec.write(h, int(ns[k]), raws[k])
    rec.close()
    acc, _r, _b = report(tmp_path / 'nan', baseline=False)
    assert acc['non_finite'] == 1
    assert acc['energy'] == pytest.approx(20.0, rel=1e-9)   # 20 W for 1 s, bridged 2 ms
