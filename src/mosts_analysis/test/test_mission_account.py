"""
The energy account per mission on synthetic bags with known signals.

The window from the goal's acceptance to the mission's end, idle before and after apart,
several missions, a bag without mission/state, the flywheel and the other energy terms
against hand computations, and bad input.
"""
import json
import math

from mosts_analysis.account import NO_MISSION_NOTE
from mosts_analysis.bag.storage import open_bag
from mosts_analysis.bag.synth import ABORTED, SyntheticMission, SyntheticRun, \
    write_synthetic_bag
from mosts_analysis.bag.types import make_typestore
from mosts_analysis.energy_report import main as energy_main, report
import numpy as np
import pytest
from scipy.integrate import quad
from scvt_core import spin_loss
from scvt_core.params import load_parameters


@pytest.fixture(scope='module')
def store():
    return make_typestore()


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def _one_mission(duration, **kw):
    return SyntheticRun(duration=duration, missions=[SyntheticMission('paper', 2.0, 8.0)], **kw)


@pytest.fixture(scope='module')
def short_and_long(tmp_path_factory, store):
    """One mission from 2 s to 8 s; recording stopped at 10 s, or at 14 s."""
    d = tmp_path_factory.mktemp('window')
    out = {}
    for name, duration in (('short', 10.0), ('long', 14.0)):
        run = write_synthetic_bag(d / name, _one_mission(duration), store=store)
        acc, _r, _b = report(d / name)
        out[name] = (run, acc)
    return out


def test_window_runs_from_acceptance_to_the_end(short_and_long):
    run, acc = short_and_long['short']
    assert len(acc['missions']) == 1
    m = acc['missions'][0]
    assert (m['name'], m['end']) == ('paper', 'done')
    assert m['t_start'] == pytest.approx(2.0, abs=1e-9)
    assert m['t_end'] == pytest.approx(8.0, abs=1e-9)
    assert m['energy'] == pytest.approx(run.energy_exact(2.0, 8.0), rel=1e-6)
    assert m['idle_before']['energy'] == pytest.approx(run.energy_exact(0.0, 2.0), rel=1e-6)
    assert m['idle_after']['energy'] == pytest.approx(run.energy_exact(8.0, 10.0), rel=1e-6)
    assert acc['idle']['before'] == m['idle_before']['energy']
    assert acc['idle']['after'] == m['idle_after']['energy']
    # the window and the idle stretches partition the bag
    assert m['energy'] + acc['idle']['total'] == pytest.approx(acc['energy'], rel=1e-12)
    assert acc['mission_energy'] == m['energy']
    # the segments of the mission are numbered with it, the idle ones are not
    assert {s['mission'] for s in acc['segments'] if s['type'] == 'idle'} == {None}
    assert {s['mission'] for s in acc['segments'] if s['type'] == 'straight'} == {0}


def test_the_figure_does_not_depend_on_when_recording_stopped(short_and_long):
    (run, short), (_, long_) = short_and_long['short'], short_and_long['long']
    assert long_['energy'] > short['energy'] + 10.0          # the bags differ
    a, b = short['missions'][0], long_['missions'][0]
    for key in ('energy', 'energy_at_start_speed', 'distance', 'startup_current'):
        assert a[key] == pytest.approx(b[key], rel=1e-12), key
    for key in a['terms']:
        assert a['terms'][key] == pytest.approx(b['terms'][key], rel=1e-12, abs=1e-12), key
    # the differential drive on the same window, not on the whole bag
    assert a['baseline']['available'] and a['baseline']['samples'] == 6001
    assert a['baseline']['energy'] == pytest.approx(b['baseline']['energy'], rel=1e-12)
    assert short['baseline']['energy'] == a['baseline']['energy']
    assert short['ratio_to_baseline'] == pytest.approx(
        a['energy'] / a['baseline']['energy'], rel=1e-12)
    assert b['idle_after']['energy'] == pytest.approx(run.energy_exact(8.0, 14.0), rel=1e-6)


def test_several_missions_give_several_rows(tmp_path, store):
    run = SyntheticRun(duration=12.0, missions=[
        SyntheticMission('first', 1.0, 4.0), SyntheticMission('second', 5.0, 8.0, ABORTED),
        SyntheticMission('third', 9.0, None)])
    write_synthetic_bag(tmp_path / 'three', run, store=store)
    acc, _r, _b = report(tmp_path / 'three')
    rows = acc['missions']
    assert [(r['number'], r['name'], r['end']) for r in rows] == [
        (0, 'first', 'done'), (1, 'second', 'aborted'), (2, 'third', 'open')]
    for r, (a, b) in zip(rows, [(1.0, 4.0), (5.0, 8.0), (9.0, 12.0)]):
        assert r['t_start'] == pytest.approx(a, abs=1e-9)
        assert r['t_end'] == pytest.approx(b, abs=1e-9)
        assert r['energy'] == pytest.approx(run.energy_exact(a, b), rel=1e-6)
    assert any('ends before this mission ended' in n for n in rows[2]['notes'])
    assert acc['idle']['between'] == pytest.approx(
        run.energy_exact(4.0, 5.0) + run.energy_exact(8.0, 9.0), rel=1e-6)
    assert rows[1]['idle_before'] == rows[0]['idle_after']          # the same stretch
    assert acc['mission_energy'] + acc['idle']['total'] == pytest.approx(acc['energy'],
                                                                         rel=1e-12)
    assert acc['baseline']['energy'] == pytest.approx(
        sum(r['baseline']['energy'] for r in rows), rel=1e-12)


def test_a_replaced_goal_starts_a_new_row(tmp_path, store):
    """
    A goal that replaces the running one (no end state in between) is a row of its own.

    The first ends where the second starts.
    """
    run = SyntheticRun(duration=8.0, missions=[SyntheticMission('a', 1.0, None),
                                               SyntheticMission('b', 4.0, 7.0)])
    write_synthetic_bag(tmp_path / 'rep', run, store=store)
    rows = report(tmp_path / 'rep', baseline=False)[0]['missions']
    assert [(r['name'], r['end']) for r in rows] == [('a', 'replaced'), ('b', 'done')]
    assert rows[0]['t_end'] == pytest.approx(4.0, abs=1e-9)
    assert rows[0]['energy'] == pytest.approx(run.energy_exact(1.0, 4.0), rel=1e-6)


def test_bag_without_mission_state_is_one_whole_bag_row(tmp_path, store, capsys):
    run = write_synthetic_bag(tmp_path / 'nomission', SyntheticRun(duration=4.0),
                              with_mission=False, store=store)
    acc, _r, _b = report(tmp_path / 'nomission')
    assert acc['whole_bag'] and len(acc['missions']) == 1
    m = acc['missions'][0]
    assert m['end'] == 'whole bag'
    assert m['energy'] == pytest.approx(run.energy_exact(), rel=1e-7)
    assert m['energy'] == acc['energy'] == acc['mission_energy']
    assert acc['idle']['total'] == 0.0
    assert NO_MISSION_NOTE in acc['notes']
    assert energy_main([str(tmp_path / 'nomission'), '--no-baseline']) == 0
    assert NO_MISSION_NOTE in capsys.readouterr().out


def test_flywheel_and_energy_terms_against_a_hand_computation(tmp_path, store, params):
    """
    The flywheel recharge and the energy terms agree with a hand computation.

    The motor slows from 730 to 726 rad/s over the window [2, 8] s (0.5 rad/s^2): the recharge
    at 12 V is (V / K_t) J_eq (729 - 726) = 12 / 0.0164 * 0.01 * 3 = 21.95 J.
    """
    run = _one_mission(10.0, wm0=730.0, wm1=-0.5, theta=0.1)
    write_synthetic_bag(tmp_path / 'fw', run, store=store)
    acc, _r, _b = report(tmp_path / 'fw', params)
    m = acc['missions'][0]
    fw = m['flywheel']
    assert fw['omega_start'] == pytest.approx(729.0, abs=1e-9)
    assert fw['omega_end'] == pytest.approx(726.0, abs=1e-9)
    assert fw['joule_per_rad_s'] == pytest.approx(12.0 / 0.0164 * 0.01, rel=1e-12)
    assert fw['recharge'] == pytest.approx(12.0 / 0.0164 * 0.01 * 3.0, rel=1e-12)
    assert fw['recharge'] == pytest.approx(21.95, abs=0.01)
    assert m['energy_at_start_speed'] == pytest.approx(m['energy'] + 21.951, abs=1e-3)
    terms = m['terms']
    assert terms['flywheel'] == pytest.approx(0.5 * 0.01 * (726.0 ** 2 - 729.0 ** 2),
                                              rel=1e-12)
    # copper: R_a ∫ i^2 dt, i = i0 + i1 cos(2 w t)
    i0, i1, w = run.i0, run.i1, run.w

    def i2(t):
        return (i0 ** 2 * t + i0 * i1 * np.sin(2 * w * t) / w
                + i1 ** 2 * (t / 2 + np.sin(4 * w * t) / (8 * w)))
    assert terms['copper'] == pytest.approx(0.1174 * (i2(8.0) - i2(2.0)), rel=1e-6)
    # load: 2.5215 Nm x the wheels' rotation (10 rad/s for 6 s each)
    assert m['load_source'] == 'joint_states positions'
    assert terms['load'] == pytest.approx(2.5215 * 10.0 * 6.0, rel=1e-9)
    # spin: the model's power at theta = 0.1 rad and the recorded input speed
    sp = quad(lambda t: spin_loss.spin_power(0.1, 730.0 - 0.5 * t, params.scvt), 2.0, 8.0,
              epsrel=1e-10)[0]
    assert terms['spin'] == pytest.approx(sp, rel=1e-6)
    assert 'spin' in m['estimates'] and terms['friction'] == 0.0
    assert m['left_for_losses'] == pytest.approx(
        m['energy'] - terms['load'] - terms['copper'] - terms['flywheel'], rel=1e-12)
    assert m['residual'] == pytest.approx(m['left_for_losses'] - terms['spin'], rel=1e-12)


def test_friction_term_follows_the_motor_parameter(tmp_path, store, params):
    write_synthetic_bag(tmp_path / 'fr', _one_mission(10.0), store=store)
    p = params.replace(motor={'friction_torque': 0.01})
    m = report(tmp_path / 'fr', p, baseline=False)[0]['missions'][0]
    # 0.01 Nm tanh(700) x 700 rad/s for 6 s
    assert m['terms']['friction'] == pytest.approx(0.01 * 700.0 * 6.0, rel=1e-9)


def test_nan_samples_are_dropped_and_counted(tmp_path, store):
    """
    A NaN variator angle and a NaN motor current inside the window are handled.

    The current's sample is dropped and counted, the spin estimate stays finite.
    """
    from mosts_analysis.bag.writer import BagRecorder
    src = tmp_path / 'src'
    run = write_synthetic_bag(src, _one_mission(10.0), store=store)
    bag = open_bag(src)
    rec = BagRecorder(tmp_path / 'nan', typestore=store)
    handles = {}
    M, S = 'scvt_msgs/msg/MotorState', 'scvt_msgs/msg/ScvtState'
    for name, rt in sorted(bag.topics.items()):
        handles[name] = rec.add_topic(name, rt.msgtype)
    for name, rt in sorted(bag.topics.items()):
        for k, (t, raw) in enumerate(rt.iter_messages()):
            if k == 5000 and rt.msgtype in (M, S):
                msg = store.deserialize_cdr(raw, rt.msgtype)
                if rt.msgtype == M:
                    msg.armature_current = math.nan
                else:
                    msg.variator_angle = math.nan
                raw = store.serialize_cdr(msg, rt.msgtype)
            rec.write(handles[name], t, raw)
    rec.close()
    acc, _r, _b = report(tmp_path / 'nan', baseline=False)
    m = acc['missions'][0]
    assert acc['non_finite'] == 1
    assert m['energy'] == pytest.approx(run.energy_exact(2.0, 8.0), rel=1e-5)
    assert math.isfinite(m['terms']['spin']) and m['terms']['spin'] > 0


def test_truncated_bag_gives_an_open_mission_and_a_reason(tmp_path, store, capsys):
    write_synthetic_bag(tmp_path / 'full', _one_mission(10.0), store=store)
    data = (tmp_path / 'full' / 'full.mcap').read_bytes()
    (tmp_path / 'cut').mkdir()
    (tmp_path / 'cut' / 'cut.mcap').write_bytes(data[:int(len(data) * 0.6)])
    rc = energy_main([str(tmp_path / 'cut'), '--json'])
    cap = capsys.readouterr()
    assert rc == 0 and 'Traceback' not in cap.err
    doc = json.loads(cap.out)
    assert doc['bag']['truncated']
    assert any('without MCAP footer' in i for i in doc['bag']['issues'])
    m = doc['missions'][0]
    assert m['end'] == 'open' and m['t_end'] < 8.0
    assert any('ends before this mission ended' in n for n in m['notes'])


def _chunks(data):
    """(start, length) of every MCAP chunk record."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, ln = data[pos], int.from_bytes(data[pos + 1:pos + 9], 'little')
        if op == 0x06:
            out.append((pos, ln))
        if op == 0x02:
            break
        pos += 9 + ln
    return out


def test_corrupt_chunk_is_named_and_the_rest_accounted(tmp_path, store, capsys):
    write_synthetic_bag(tmp_path / 'ok', _one_mission(10.0), store=store)
    data = bytearray((tmp_path / 'ok' / 'ok.mcap').read_bytes())
    chunks = [c for c in _chunks(data) if c[1] > 10000]    # the ones holding messages
    assert len(chunks) >= 3
    start, length = chunks[len(chunks) // 2]
    mid = start + 9 + length // 2                 # inside its compressed records
    data[mid:mid + 64] = bytes(b ^ 0xFF for b in data[mid:mid + 64])
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'bad.mcap').write_bytes(bytes(data))
    rc = energy_main([str(tmp_path / 'bad'), '--no-baseline'])
    cap = capsys.readouterr()
    assert rc == 0 and 'Traceback' not in cap.err + cap.out
    assert f'record 0x06 at byte {start} unreadable' in cap.out
    good = open_bag(tmp_path / 'ok').topics['/motor/state'].count
    assert 0 < open_bag(tmp_path / 'bad').topics['/motor/state'].count < good


def test_joint_states_with_changing_joint_lists(tmp_path, store, params):
    """
    The wheel positions of joint_states whose joint list changes are found by name.

    The joint list changes order and length mid-bag (no fixed layout); each message's wheel
    positions are found by name; the load term is T_L times the wheels' rotation (10 rad each
    over 2 s).
    """
    from mosts_analysis.bag.synth import STAMP0_NS, _stamp, bulk_serialize
    from mosts_analysis.bag.writer import BagRecorder
    rec = BagRecorder(tmp_path / 'j', typestore=store)
    hm = rec.add_topic('/motor/state', 'scvt_msgs/msg/MotorState')
    hj = rec.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    M = store.types['scvt_msgs/msg/MotorState']
    J = store.types['sensor_msgs/msg/JointState']
    t = np.arange(2001) * 1e-3
    ns = STAMP0_NS + np.round(t * 1e9).astype(np.int64)
    motor = bulk_serialize(store, 'scvt_msgs/msg/MotorState', M(_stamp(store, 0), 0., 0., 0.),
                           t.size, {'header.stamp.sec': ns // 10**9,
                                    'header.stamp.nanosec': ns % 10**9,
                                    'armature_voltage': np.full(t.size, 12.0),
                                    'armature_current': np.full(t.size, 1.0),
                                    'speed': np.full(t.size, 700.0)})
    for k in range(t.size):
        rec.write(hm, int(ns[k]), motor[k])
        if k % 20 == 0:
            a = 5.0 * t[k]
            if k < 1000:
                names, pos = ['left_wheel_joint', 'right_wheel_joint'], [a, a]
            else:
                names = ['variator_joint', 'right_wheel_joint', 'input_shaft_joint',
                         'left_wheel_joint']
                pos = [0.0, a, 0.0, a]
            msg = J(_stamp(store, int(ns[k])), names, np.asarray(pos), np.zeros(len(pos)),
                    np.zeros(0))
            rec.write(hj, int(ns[k]), store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    rec.close()
    acc, _r, _b = report(tmp_path / 'j', params, baseline=False)
    m = acc['missions'][0]
    assert m['load_source'] == 'joint_states positions'
    assert m['wheel_rotation']['left'] == pytest.approx(10.0, rel=1e-9)
    assert m['wheel_rotation']['right'] == pytest.approx(10.0, rel=1e-9)
    assert m['terms']['load'] == pytest.approx(2.5215 * 10.0, rel=1e-9)
    assert acc['bag']['used']['joints']['count'] == 101
    assert acc['bag']['used']['joints']['decode'] == 'generic'
