"""
Mission planning (pure Python).

The paper's mission plan, profile continuity, the limits and the refusal of unreachable
missions.
"""
import math
import os

import numpy as np
import pytest

from scvt_core import model, vehicle
from scvt_core.params import load_parameters
from scvt_core.planning.mission import (default_missions_dir, load_mission, MissionError,
                                        PivotSegment)
from scvt_core.planning.plan import plan_mission, SegmentType
from scvt_core.planning.predictor import Mode, mode_wheel_inertia, traction_acceleration_limit

PARAMS = load_parameters()
PAPER = os.path.join(default_missions_dir(), 'paper.yaml')


def test_paper_plan_distance_and_time(plan):
    assert plan.duration == pytest.approx(22.0, abs=1e-3)
    assert plan.total_distance == pytest.approx(20.0, rel=0.01)
    # distance actually covered by integrating the planned wheel speed
    t = np.linspace(0, plan.duration, 44001)
    v, _, _ = plan.wheel_arrays(t)
    drive = np.array([plan.segment_at(x).mode == Mode.DRIVE for x in t[::50]])
    covered = np.trapezoid(np.abs(v), t) * PARAMS.vehicle.wheel_radius
    pivot_rim = sum(abs(s.wheel_angle) for s in plan.segments if s.type == SegmentType.PIVOT) \
        * PARAMS.vehicle.wheel_radius
    assert covered - pivot_rim == pytest.approx(20.0, rel=0.01)
    assert drive.any()
    end = plan.sample(plan.duration, prediction=False)
    assert end.distance == pytest.approx(20.0, rel=0.01)
    assert end.yaw == pytest.approx(0.0, abs=1e-9)    # +90 then -90


def test_paper_plan_structure_and_switch_periods(plan):
    types = [s.type for s in plan.segments]
    S = SegmentType
    assert types == [S.STRAIGHT, S.SWITCH_TO_PIVOT, S.PIVOT, S.SWITCH_TO_DRIVE, S.STRAIGHT,
                     S.SWITCH_TO_PIVOT, S.PIVOT, S.SWITCH_TO_DRIVE, S.STRAIGHT]
    assert all(isinstance(s.type, SegmentType) and isinstance(s.mode, Mode)
               for s in plan.segments)
    assert [s.mode for s in plan.segments if s.type.is_switch] == [Mode.DRIVE, Mode.PIVOT] * 2
    assert [s.type.switch_target for s in plan.segments if s.type.is_switch] == \
        [Mode.PIVOT, Mode.DRIVE] * 2
    switch_times = [seg.switch_time for seg in plan.mission.segments
                    if isinstance(seg, PivotSegment)]
    assert [s.duration for s in plan.segments if s.type.is_switch] == pytest.approx(
        [t for t in switch_times for _ in (0, 1)])
    for s in plan.segments:
        if s.type.is_switch:
            assert plan.wheel(s.t_start + 0.5 * s.duration) == (0.0, 0.0, 0.0)
    # contiguous timeline
    for a, b in zip(plan.segments, plan.segments[1:]):
        assert b.t_start == pytest.approx(a.t_end)


def test_pivots_give_plus_minus_90_degrees(plan):
    pivots = [s for s in plan.segments if s.type == SegmentType.PIVOT]
    turns = [vehicle.pivot_heading_change(s.wheel_angle, PARAMS.vehicle) for s in pivots]
    assert turns[0] == pytest.approx(math.pi / 2, abs=1e-9)
    assert turns[1] == pytest.approx(-math.pi / 2, abs=1e-9)
    # integrated: right wheel displacement over each pivot segment
    for s, want in zip(pivots, (math.pi / 2, -math.pi / 2)):
        t = np.linspace(s.t_start, s.t_end - 1e-9, 20001)
        v, _, _ = plan.wheel_arrays(t)
        angle = np.trapezoid(v, t)
        assert vehicle.pivot_heading_change(angle, PARAMS.vehicle) == pytest.approx(want, rel=1e-3)
        mid = plan.sample(0.5 * (s.t_start + s.t_end))
        assert mid.wheel_speed_left == pytest.approx(-mid.wheel_speed_right)
        assert mid.mode == Mode.PIVOT
        # positive theta turns counter-clockwise
        assert math.copysign(1, mid.theta_d) == math.copysign(1, want)


def test_theta_within_ratio_range_and_paper_figures(plan):
    sp = PARAMS.scvt
    assert plan.theta_d.min() >= sp.variator_angle_min
    assert plan.theta_d.max() <= sp.variator_angle_max
    # Fig. 14: a few degrees; Fig. 15: motor 6500..7000 rpm (we report the figures)
    assert math.degrees(plan.theta_d.max()) < 15.0
    assert math.degrees(plan.theta_d.min()) > -15.0
    rpm = plan.motor_speed * 60 / (2 * math.pi)
    assert rpm.max() <= 7000.0
    assert rpm.min() > 6000.0


def test_profile_continuous_in_speed_and_acceleration(plan):
    dt = 1e-4
    t = np.arange(0.0, plan.duration, dt)
    v, a, j = plan.wheel_arrays(t)
    # bounded jumps: |dv| <= max|a| dt, |da| <= max|j| dt (plus float slack)
    assert np.max(np.abs(np.diff(v))) <= np.max(np.abs(a)) * dt * 1.01 + 1e-9
    assert np.max(np.abs(np.diff(a))) <= np.max(np.abs(j)) * dt * 1.01 + 1e-9
    # at every segment boundary speed and acceleration are zero (rest-to-rest)
    for s in plan.segments:
        for tb in (s.t_start, s.t_end - 1e-12):
            vs, as_, _ = plan.wheel(tb)
            assert abs(vs) < 1e-6 and abs(as_) < 1e-6
    # the acceleration is the derivative of the speed
    assert np.allclose(np.gradient(v, dt)[5:-5], a[5:-5], atol=0.05 * np.max(np.abs(a)))


def test_limits_respected(plan):
    lim = plan.mission.limits
    r_w = PARAMS.vehicle.wheel_radius
    for s in plan.segments:
        if s.profile:
            a_trac = traction_acceleration_limit(PARAMS, lim.traction_fraction, s.mode)
            assert s.profile.peak_speed * r_w <= lim.max_speed + 1e-9
            assert s.profile.peak_acceleration * r_w <= min(lim.max_acceleration, a_trac) + 1e-9
            # output contact torque under the traction limit
            jw = mode_wheel_inertia(s.mode, PARAMS.vehicle)
            torque = (PARAMS.vehicle.load_torque + jw * s.profile.peak_acceleration) / (
                2 * PARAMS.vehicle.wheel_gear_ratio)
            slips, margin = model.slip_check(torque, PARAMS.scvt,
                                             PARAMS.scvt.output_contact_radius)
            assert not slips and margin >= 1 - lim.traction_fraction - 1e-9


def test_min_time_runs_respect_limits():
    m = load_mission("""
name: fast
limits: {max_speed: 1.5, max_acceleration: 1.0}
segments:
  - {type: straight, distance: 5.0, max_speed: 1.2}
  - {type: straight, distance: 0.1, max_speed: 1.2}
  - {type: pivot, angle_deg: 30, direction: ccw, max_speed: 0.4}
""")
    plan = plan_mission(m, PARAMS)
    r_w = PARAMS.vehicle.wheel_radius
    s0, s1 = plan.segments[0], plan.segments[1]
    assert s0.profile.peak_speed * r_w == pytest.approx(1.2)
    assert s0.profile.peak_acceleration * r_w == pytest.approx(1.0)
    assert s1.profile.peak_speed * r_w < 1.2                    # too short to reach it
    assert s1.profile.peak_acceleration * r_w == pytest.approx(1.0)
    assert abs(s1.wheel_angle) * r_w == pytest.approx(0.1)
    assert [s.type for s in plan.segments][2:] == [SegmentType.SWITCH_TO_PIVOT, SegmentType.PIVOT,
                                                   SegmentType.SWITCH_TO_DRIVE]
    assert plan.segments[2].duration == PARAMS.pivot.switch_time


@pytest.mark.parametrize('text, entry, words', [
    # impossible timing: 20 m in 2 s
    ('name: t\nsegments:\n  - {type: straight, distance: 20, time: 2}\n',
     'segments[0]', 'speed limit'),
    # too much acceleration for the traction limit
    ('name: t\nlimits: {max_speed: 30}\nsegments:\n  - {type: straight, distance: 4, time: 2}\n',
     'segments[0]', 'acceleration'),
    # an unreachable speed for the motor and the ratio range
    ('name: t\nlimits: {max_speed: 30, max_acceleration: 1000, traction_fraction: 1}\n'
     'segments:\n  - {type: straight, distance: 300, max_speed: 28}\n',
     'segments[0]', 'the motor cannot deliver the power'),
    # duration constraint not met
    ('name: t\nduration: 10\nsegments:\n  - {type: straight, distance: 2, time: 4}\n',
     'mission', 'mission duration'),
    # explicit ramp that breaks the acceleration limit
    ('name: t\nsegments:\n  - {type: straight, distance: 5, time: 4, ramp_time: 0.1}\n',
     'segments[0]', 'ramp_time'),
    ('name: t\nlimits: {max_speed: 1}\nsegments:\n'
     '  - {type: straight, distance: 5, max_speed: 2}\n',
     'segments[0]', 'exceeds the mission limit'),
])
def test_unreachable_missions_refused(text, entry, words):
    with pytest.raises(MissionError) as exc:
        plan_mission(load_mission(text), PARAMS)
    msg = str(exc.value)
    assert msg.startswith(entry), msg
    assert words in msg, msg


def test_unreachable_speed_for_the_ratio_range():
    # a light, nearly unloaded robot: the motor has the power, but 25 m/s at the rim is
    # 312 rad/s at the wheel, 1250 rad/s at the output: tan(theta) = 1.7 > tan(0.9 * 65 deg)
    light = PARAMS.replace(vehicle={'mass': 1.0, 'load_torque': 0.05})
    text = ('name: t\nlimits: {max_speed: 30, max_acceleration: 20, traction_fraction: 1}\n'
            'segments:\n  - {type: straight, distance: 300, max_speed: 25}\n')
    with pytest.raises(MissionError) as exc:
        plan_mission(load_mission(text), light)
    msg = str(exc.value)
    assert msg.startswith('segments[0]') and 'variator angle' in msg and 'usable range' in msg
    # the same robot at 10 m/s is fine
    plan_mission(load_mission(text.replace('max_speed: 25', 'max_speed: 10')), light)


def test_plan_from_text_and_without_prediction():
    plan = plan_mission(open(PAPER).read(), PARAMS, predict=False)
    assert plan.motor_speed is None
    s = plan.sample(1.0)
    assert math.isnan(s.theta_d) and s.wheel_speed > 0


def test_plot_plan_writes_pngs(tmp_path):
    from mosts_analysis.plots.plan import main
    assert main([PAPER, '--out', str(tmp_path), '--dt', '0.005']) == 0
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ['paper_motor_speed.png', 'paper_path.png', 'paper_variator_angle.png',
                     'paper_wheel_speed.png']
    for p in tmp_path.iterdir():
        assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and p.stat().st_size > 5000
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: x\nsegments: []\n')
    assert main([str(bad), '--out', str(tmp_path)]) == 1
