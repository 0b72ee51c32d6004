"""
Least-energy profiles (pure Python).

The spline move, the limits the optimised moves keep, never more energy than the sine moves
in the model they are optimised in, the mission's `profile` field, the report and the refusal
of bad missions.
"""
import json
import math
import os

import numpy as np
import pytest

from scvt_core.energy import flywheel_recharge
from scvt_core.params import load_parameters
from scvt_core.planning import (default_missions_dir, EnergyModel, load_mission, mission_to_yaml,
                                MissionError, OptimalConfig, plan_mission, ProfileKind,
                                SineProfile, SplineProfile)
from scvt_core.planning.optimal_report import compare, format_report, main as report_main
from scvt_core.planning.plan import acceleration_limits, speed_limit
import yaml

PARAMS = load_parameters()
MISSIONS = default_missions_dir()
PAPER = os.path.join(MISSIONS, 'paper.yaml')
PAPER_LE = os.path.join(MISSIONS, 'paper_least_energy.yaml')
EXAMPLE = os.path.join(MISSIONS, 'example.yaml')
FINE = 0.005                 # [s] the model's step of the independent checks
RPM = 60.0 / (2.0 * math.pi)


def _doc(path: str) -> dict:
    with open(path, encoding='utf-8') as fh:
        return yaml.safe_load(fh)


def _text(doc: dict) -> str:
    return yaml.safe_dump(doc, sort_keys=False)


def _moves(plan):
    return [s for s in plan.segments if s.type.is_motion]


@pytest.fixture(scope='module')
def sine():
    return plan_mission(PAPER, PARAMS, predict=False)


@pytest.fixture(scope='module')
def lossy():
    """
    Return the plan of paper_least_energy.yaml optimised as by default.

    Losses on, E counted back to the starting motor speed.
    """
    return plan_mission(PAPER_LE, PARAMS, predict=False)


@pytest.fixture(scope='module')
def ideal():
    """... in the paper's ideal model, E over the mission alone (not counted back)."""
    return plan_mission(PAPER_LE, PARAMS, predict=False,
                        optimal=OptimalConfig(losses=False, count_back=False))


# the spline move --------------------------------------------------------------------
@pytest.mark.parametrize('n,disp,T', [(6, 3.0, 1.0), (10, -40.0, 5.0), (14, 7.5, 0.8)])
def test_spline_profile_is_rest_to_rest_and_self_consistent(n, disp, T):
    rng = np.random.default_rng(n)
    p = SplineProfile.from_weights(disp, T, np.r_[0, 0, rng.random(n - 4) + 0.1, 0, 0])
    for tau in (0.0, T):
        s, v, a, _ = p.evaluate(tau)
        assert v == pytest.approx(0.0, abs=1e-12) and a == pytest.approx(0.0, abs=1e-9)
    assert p.evaluate(0.0)[0] == 0.0 and p.evaluate(T)[0] == pytest.approx(disp, rel=1e-12)
    t = np.linspace(0.0, T, 20001)
    s, v, a, j = p.evaluate(t)
    assert np.trapezoid(v, t) == pytest.approx(disp, rel=1e-6)
    inner = slice(1, -1)                       # (np.gradient is one-sided at the ends)
    assert np.allclose(np.gradient(s, t)[inner], v[inner], atol=1e-4 * p.peak_speed)
    assert np.allclose(np.gradient(v, t)[inner], a[inner], atol=1e-4 * p.peak_acceleration)
    assert np.allclose(np.gradient(a, t)[inner], j[inner], atol=1e-4 * np.max(np.abs(j)))
    assert np.all(np.sign(disp) * v >= -1e-12)            # never turns back
    assert np.max(np.abs(v)) == pytest.approx(p.peak_speed, rel=1e-4)
    tt = np.linspace(-0.1, T + 0.1, 333)
    assert np.allclose(np.array(p.evaluate(tt)), np.array([p.evaluate(x) for x in tt]).T,
                       rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize('coefficients,match', [
    ((0.0, 0.0, 1.0, 1.0, 0.0), 'at least 6'),
    ((0.0, 0.0, 3.0, -1.0, 0.0, 0.0), '>= 0'),
    ((0.0, 1.0, 3.0, 3.0, 0.0, 0.0), 'must be 0'),
    ((0.0, 0.0, 1.0, 1.0, 0.0, 0.0), 'integrates to'),
    ((0.0, 0.0, math.nan, 1.0, 0.0, 0.0), 'non-finite'),
    ([0.0, 0.0, 3.0, 3.0, 0.0, 0.0], 'tuple'),
])
def test_spline_profile_refuses_what_is_not_a_rest_to_rest_move(coefficients, match):
    with pytest.raises(ValueError, match=match):
        SplineProfile(1.0, 2.0, coefficients)
    with pytest.raises(ValueError, match='duration'):
        SplineProfile.from_weights(1.0, 0.0, [0, 0, 1, 1, 0, 0])
    with pytest.raises(ValueError, match='no motion'):
        SplineProfile.from_weights(1.0, 2.0, [0, 0, 0, 0, 0, 0])


# the plan ---------------------------------------------------------------------------
def test_sine_stays_the_default(sine):
    assert all(isinstance(s.profile, SineProfile) for s in _moves(sine))
    assert sine.optimisation is None
    doc = _doc(PAPER)
    doc['profile'] = 'sine'
    again = plan_mission(_text(doc), PARAMS, predict=False)
    assert again.segments == sine.segments and again.optimisation is None


def test_least_energy_keeps_the_timing_and_the_moves(sine, lossy):
    assert [(s.type, s.t_start, s.duration, s.mode) for s in lossy.segments] == \
        [(s.type, s.t_start, s.duration, s.mode) for s in sine.segments]
    assert lossy.duration == pytest.approx(22.0, abs=1e-3)
    spline = [s for s in _moves(lossy) if isinstance(s.profile, SplineProfile)]
    assert len(spline) >= 3                                 # the three runs at least
    for s, b in zip(_moves(lossy), _moves(sine)):
        assert s.wheel_angle == pytest.approx(b.wheel_angle, rel=1e-12)
        for tau in (0.0, s.duration):
            _, v, a, _ = s.profile.evaluate(tau)
            assert v == pytest.approx(0.0, abs=1e-9) and a == pytest.approx(0.0, abs=1e-6)
        assert s.profile.evaluate(s.duration)[0] == pytest.approx(b.wheel_angle, rel=1e-9)
    end, end_sine = lossy.sample(lossy.duration, False), sine.sample(sine.duration, False)
    assert (end.x, end.y, end.yaw) == pytest.approx((end_sine.x, end_sine.y, end_sine.yaw),
                                                    abs=1e-6)


@pytest.mark.parametrize('fixture,losses', [('lossy', True), ('ideal', False)])
def test_least_energy_moves_respect_the_limits(fixture, losses, request):
    """Checked here on a fine grid, apart from the optimiser's own margins."""
    plan = request.getfixturevalue(fixture)
    cfg = plan.optimisation.config
    lim = plan.mission.limits
    r_w = PARAMS.vehicle.wheel_radius
    sp = PARAMS.scvt
    model = EnergyModel(PARAMS, losses)
    run = model.plan(plan, FINE, plan.optimisation.omega0)
    for seg, se in zip(plan.segments, run.segments):
        if not isinstance(seg.profile, SplineProfile):
            continue
        entry = plan.mission.segments[seg.mission_index]
        tau = np.linspace(0.0, seg.duration, 4001)
        _, v, a, _ = seg.profile.evaluate(tau)
        assert np.max(np.abs(v)) * r_w <= speed_limit(entry, lim) * (1 + 1e-6)
        assert np.max(np.abs(a)) * r_w <= acceleration_limits(PARAMS, lim)[seg.mode] * (1 + 1e-3)
        rpm = se.omega * RPM
        assert lim.motor_speed_min_rpm - 0.5 <= rpm.min() and rpm.max() <= \
            lim.motor_speed_max_rpm + 0.5
        _, vv, aa, jj = seg.profile.evaluate(se.t - seg.t_start)
        th, th_d, th_dd = model.references(seg.mode, se.omega, vv, aa, jj)
        assert np.all(th <= sp.variator_angle_max * lim.max_variator_fraction)
        assert np.all(th >= sp.variator_angle_min * lim.max_variator_fraction)
        assert np.max(np.abs(th_d)) <= cfg.rate_fraction * sp.variator_rate_max * (1 + 1e-3)
        # omega_n = 10 rad/s (case A) and a 2 deg lag without feed-forward: 3.49 rad/s^2
        assert cfg.max_variator_accel == pytest.approx(100.0 * math.radians(2.0))
        assert np.max(np.abs(th_dd)) <= cfg.max_variator_accel * (1 + 1e-2)


def _energy(model, plan, w0, count_back: bool) -> float:
    pe = model.plan(plan, FINE, w0)
    back = flywheel_recharge(PARAMS.motor, w0, pe.omega_end) if count_back else 0.0
    return pe.total() + back


@pytest.mark.parametrize('fixture,losses,count_back', [('lossy', True, True),
                                                       ('ideal', False, False)])
def test_least_energy_never_costs_more_than_the_sine(fixture, losses, count_back, sine,
                                                     request):
    plan = request.getfixturevalue(fixture)
    assert plan.optimisation.config.count_back == count_back
    model = EnergyModel(PARAMS, losses)
    w0 = plan.optimisation.omega0
    e_sine = _energy(model, sine, w0, count_back)
    e_least = _energy(model, plan, w0, count_back)
    print(f'losses {losses}, counted back {count_back}: sine {e_sine:.2f} J, least-energy '
          f'{e_least:.2f} J, saving {e_sine - e_least:.2f} J '
          f'({100 * (1 - e_least / e_sine):.2f} %)')
    assert e_least <= e_sine
    assert plan.optimisation.energy_sine == pytest.approx(e_sine, rel=1e-4)
    assert plan.optimisation.energy == pytest.approx(e_least, rel=1e-4)


def test_a_mixed_mission_never_costs_more_either():
    """Reverse run, a wait, entries with max_speed only, a cw turn."""
    doc = _doc(EXAMPLE)
    doc['limits']['max_acceleration'] = 3.0           # (the example's 3 m in 3 s needs it)
    doc['profile'] = 'least_energy'
    plan = plan_mission(_text(doc), PARAMS, predict=False)
    base = plan_mission(_text(doc | {'profile': 'sine'} | {'segments': [
        {k: v for k, v in s.items() if k != 'profile'} for s in doc['segments']]}),
        PARAMS, predict=False)
    model = EnergyModel(PARAMS)
    w0 = plan.optimisation.omega0
    assert _energy(model, plan, w0, True) <= _energy(model, base, w0, True)
    back = [s for s in plan.segments if s.label == 'back up'][0]
    t = np.linspace(0.0, back.duration, 501)
    assert back.profile.evaluate(back.duration)[0] == pytest.approx(back.wheel_angle)
    assert np.all(back.profile.evaluate(t)[1] <= 1e-12)   # reverse: never forward


def test_an_entry_of_its_own_changes_only_itself(sine):
    doc = _doc(PAPER)
    doc['segments'][4]['profile'] = 'least_energy'       # run 3
    plan = plan_mission(_text(doc), PARAMS, predict=False)
    kinds = [type(s.profile) for s in _moves(plan)]
    assert kinds[:-1] == [SineProfile] * 4 and kinds[-1] is SplineProfile
    assert plan.segments[:-1] == sine.segments[:-1]
    assert [m.label for m in plan.optimisation.moves] == ['run 3']


def test_the_motor_speed_band_is_a_checked_limit(sine):
    model = EnergyModel(PARAMS)
    idle = model.idle_speed() * RPM
    doc = _doc(PAPER_LE)
    doc['limits'] = {'motor_speed_min_rpm': idle - 1.0}      # no run can keep that
    with pytest.raises(MissionError, match=r'segments\[0\].*run 1.*motor speed band \(low\)'):
        plan_mission(_text(doc), PARAMS, predict=False)
    doc['limits'] = {'motor_speed_max_rpm': idle - 1.0, 'motor_speed_min_rpm': 5000.0}
    with pytest.raises(MissionError, match=r'motor speed band \(high\)'):
        plan_mission(_text(doc), PARAMS, predict=False)


def test_a_band_the_sine_breaks_is_met_by_the_least_energy_moves(sine, lossy):
    model = EnergyModel(PARAMS)
    w0 = lossy.optimisation.omega0
    low_sine = model.plan(sine, FINE, w0).omega_min * RPM
    low_least = model.plan(lossy, FINE, w0).omega_min * RPM
    if low_least < low_sine + 2.0:
        pytest.skip(f'the least-energy plan does not keep the motor faster here '
                    f'({low_least:.0f} vs {low_sine:.0f} rpm)')
    band = 0.5 * (low_sine + low_least)                    # the sine breaks it
    doc = _doc(PAPER_LE)
    doc['limits'] = {'motor_speed_min_rpm': band}
    plan = plan_mission(_text(doc), PARAMS, predict=False)
    assert model.plan(plan, FINE, w0).omega_min * RPM >= band - 0.5
    assert all(m.profile == ProfileKind.LEAST_ENERGY for m in plan.optimisation.moves
               if m.label.startswith('run'))


# the mission format -----------------------------------------------------------------
def test_paper_least_energy_is_the_paper_mission():
    a, b = load_mission(PAPER), load_mission(PAPER_LE)
    assert b.profile == ProfileKind.LEAST_ENERGY and a.profile == ProfileKind.SINE
    assert b.segments == a.segments and b.duration == a.duration and b.limits == a.limits


def test_profile_round_trip():
    doc = _doc(PAPER)
    doc['profile'] = 'least_energy'
    doc['segments'][1]['profile'] = 'sine'
    m = load_mission(_text(doc))
    assert m.profile == ProfileKind.LEAST_ENERGY and m.segments[1].profile == ProfileKind.SINE
    assert m.segments[0].profile is None
    assert [m.profile_of(i) for i in range(5)] == [ProfileKind.LEAST_ENERGY, ProfileKind.SINE,
                                                   *[ProfileKind.LEAST_ENERGY] * 3]
    m2 = load_mission(mission_to_yaml(m))
    assert m2.segments == m.segments and m2.profile == m.profile


@pytest.mark.parametrize('change,match', [
    (lambda d: d.update(profile='fastest'), r"mission: 'profile' must be one of sine, "
                                            r"least_energy, got 'fastest'"),
    (lambda d: d['segments'][2].update(profile=3),
     r"segments\[2\] \(straight 'run 2'\): 'profile' must be one of"),
    (lambda d: d['segments'].append({'type': 'wait', 'time': 1.0, 'profile': 'sine'}),
     r'unknown key\(s\) profile'),
    (lambda d: d.update(limits={'motor_speed_min_rpm': 7000, 'motor_speed_max_rpm': 6500}),
     'motor_speed_min_rpm 7000.0 must be below motor_speed_max_rpm'),
    (lambda d: d.update(limits={'motor_speed_max_rpm': -1.0}), 'finite number > 0'),
    (lambda d: d['segments'][0].update(time=1.5, ramp_time=None),
     r"segments\[0\] \(straight 'run 1'\): 6.600 m in 1.500 s needs"),
])
def test_bad_missions_are_refused_with_a_reason(change, match):
    doc = _doc(PAPER_LE)
    change(doc)
    doc.pop('duration')
    with pytest.raises(MissionError, match=match):
        plan_mission(_text(doc), PARAMS, predict=False)


@pytest.mark.parametrize('kw,match', [
    ({'step': 0.0}, 'step'), ({'check_step': 0.5}, 'check_step'), ({'coefficients': 5},
                                                                   'coefficients'),
    ({'losses': 'yes'}, 'losses'), ({'rate_fraction': 1.5}, 'rate_fraction'),
    ({'spin_form': 'square'}, 'spin_form'), ({'count_back': 1}, 'count_back'),
    ({'max_tracking_error': math.nan}, 'max_tracking_error'),
])
def test_bad_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        OptimalConfig(**kw)
    with pytest.raises(TypeError, match='OptimalConfig'):
        plan_mission(PAPER_LE, PARAMS, predict=False, optimal={'losses': False})


# the report -------------------------------------------------------------------------
def test_the_report_accounts_for_the_saving(lossy):
    d = compare(lossy)
    assert d['saving'] == pytest.approx(d['energy_sine'] - d['energy_least'])
    assert d['count_back']                  # the default: E counted back
    assert d['sine']['energy_counted_back'] == pytest.approx(lossy.optimisation.energy_sine,
                                                             rel=1e-9)
    assert d['least_energy']['energy_counted_back'] == pytest.approx(
        lossy.optimisation.energy, rel=1e-9)
    bd = d['breakdown']
    assert abs(bd['rest']) < 0.01 * max(1.0, abs(d['saving']))
    assert bd['load'] == pytest.approx(0.0, abs=0.05)      # the same rotation, at rest
    # the flywheel term is the motor's kinetic energy left spent at the end
    J = PARAMS.motor.equivalent_inertia
    ws, wl = d['sine']['omega_end'], d['least_energy']['omega_end']
    assert bd['flywheel'] == pytest.approx(0.5 * J * (ws ** 2 - wl ** 2), rel=1e-6)
    assert d['saving_counted_back'] == pytest.approx(
        d['saving'] - flywheel_recharge(PARAMS.motor, ws, wl), abs=1e-6)
    text = format_report(d)
    for word in ('flywheel', 'copper', 'spin above neutral', 'counted back', 'run 3'):
        assert word in text


def test_the_report_main(tmp_path, capsys):
    f = tmp_path / 'one.yaml'
    f.write_text(_text({'name': 'one', 'segments': [
        {'type': 'straight', 'distance': 2.0, 'time': 2.5}]}))
    assert report_main([str(f), '--json', '--ideal']) == 0
    d = json.loads(capsys.readouterr().out)
    assert d['losses'] is False and d['energy_least'] <= d['energy_sine']
    assert report_main([str(tmp_path / 'none.yaml')]) == 2
    assert 'not found' in capsys.readouterr().err
    assert report_main([str(f), '--as-given']) == 2          # nothing least_energy in it
