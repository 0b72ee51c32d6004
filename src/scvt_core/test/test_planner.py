"""Planning core: the paper's mission plan, profile continuity, the variator reference,
the motor-speed predictor and the refusal of unreachable missions (pure Python)."""
import math
import os

import numpy as np
import pytest

from scvt_core import model, vehicle
from scvt_core.mission import MissionError, default_missions_dir, load_mission
from scvt_core.params import load_parameters
from scvt_core.planner import (MotorSpeedPredictor, SineProfile, StopRamp, mode_wheel_inertia,
                                  plan_mission,
                                  traction_acceleration_limit, variator_reference)

PARAMS = load_parameters()
PAPER = os.path.join(default_missions_dir(), 'paper.yaml')


@pytest.fixture(scope='module')
def plan():
    return plan_mission(load_mission(PAPER), PARAMS)


def test_paper_plan_distance_and_time(plan):
    assert plan.duration == pytest.approx(22.0, abs=1e-3)
    assert plan.total_distance == pytest.approx(20.0, rel=0.01)
    # distance actually covered by integrating the planned wheel speed
    t = np.linspace(0, plan.duration, 44001)
    v, _, _ = plan.wheel_arrays(t)
    drive = np.array([plan.segment_at(x).mode == 'drive' for x in t[::50]])
    covered = np.trapezoid(np.abs(v), t) * PARAMS.vehicle.wheel_radius
    pivot_rim = sum(abs(s.wheel_angle) for s in plan.segments if s.type == 'pivot') \
        * PARAMS.vehicle.wheel_radius
    assert covered - pivot_rim == pytest.approx(20.0, rel=0.01)
    assert drive.any()
    end = plan.sample(plan.duration, prediction=False)
    assert end.distance == pytest.approx(20.0, rel=0.01)
    assert end.yaw == pytest.approx(0.0, abs=1e-9)    # +90 then -90


def test_paper_plan_structure_and_switch_periods(plan):
    types = [s.type for s in plan.segments]
    assert types == ['straight', 'switch_to_pivot', 'pivot', 'switch_to_drive', 'straight',
                     'switch_to_pivot', 'pivot', 'switch_to_drive', 'straight']
    for s in plan.segments:
        if s.type.startswith('switch'):
            assert s.duration == pytest.approx(2.0)
            assert plan.wheel(s.t_start + 0.5 * s.duration) == (0.0, 0.0, 0.0)
    # contiguous timeline
    for a, b in zip(plan.segments, plan.segments[1:]):
        assert b.t_start == pytest.approx(a.t_end)


def test_pivots_give_plus_minus_90_degrees(plan):
    pivots = [s for s in plan.segments if s.type == 'pivot']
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
        assert mid.mode == 'pivot'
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


def test_sine_profile_exact_displacement():
    p = SineProfile(-5.0, 3.0, 0.8)
    s, v, a, j = p.evaluate(3.0)
    assert s == pytest.approx(-5.0) and v == 0.0 and a == pytest.approx(0.0, abs=1e-12)
    s, v, a, _ = p.evaluate(1.5)
    assert v == pytest.approx(-p.peak_speed) and a == 0.0
    t = np.linspace(0, 3, 30001)
    _, vv, aa, _ = p.evaluate(t)
    assert np.trapezoid(vv, t) == pytest.approx(-5.0, rel=1e-6)
    assert np.max(np.abs(aa)) == pytest.approx(p.peak_acceleration, rel=1e-4)


def test_stop_ramp():
    r = StopRamp.for_limit(20.0, 30.0)
    assert r.evaluate(0.0)[0] == pytest.approx(20.0) and r.evaluate(0.0)[1] == pytest.approx(0.0)
    assert r.evaluate(r.duration)[0] == 0.0
    t = np.linspace(0, r.duration, 1001)
    acc = [r.evaluate(x)[1] for x in t]
    assert min(acc) == pytest.approx(-30.0, rel=1e-3)


def test_variator_reference_derivatives_match_finite_differences(plan):
    """theta_dot_d and theta_ddot_d are the time derivatives of theta_d along the plan."""
    seg = plan.segments[0]
    t = np.linspace(seg.t_start + 0.2, seg.t_start + 1.2, 2001)
    th, thd, thdd = [], [], []
    for x in t:
        s = plan.sample(x)
        th.append(s.theta_d)
        thd.append(s.theta_dot_d)
        thdd.append(s.theta_ddot_d)
    th, thd, thdd = map(np.array, (th, thd, thdd))
    h = t[1] - t[0]
    num_d = np.gradient(th, h)
    num_dd = np.gradient(thd, h)
    assert np.max(np.abs(num_d[3:-3] - thd[3:-3])) < 1e-3 * max(1.0, np.max(np.abs(thd)))
    assert np.max(np.abs(num_dd[3:-3] - thdd[3:-3])) < 2e-2 * max(1.0, np.max(np.abs(thdd)))


def test_variator_reference_basic():
    G = PARAMS.vehicle.wheel_gear_ratio
    th, thd, thdd = variator_reference(25.0, 0.0, 700.0, 0.0, PARAMS)
    assert math.tan(th) * PARAMS.scvt.input_contact_radius / PARAMS.scvt.output_contact_radius \
        == pytest.approx(G * 25.0 / 700.0)
    assert thd == 0.0 and thdd == 0.0
    assert variator_reference(0.0, 0.0, 700.0, -10.0, PARAMS) == (0.0, 0.0, 0.0)
    assert variator_reference(-5.0, 0.0, 700.0, 0.0, PARAMS)[0] < 0   # reverse
    # the motor slowing down needs a larger angle for the same wheel speed
    assert variator_reference(25.0, 0.0, 700.0, -50.0, PARAMS)[1] > 0
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError):
            variator_reference(bad, 0.0, 700.0, 0.0, PARAMS)
    with pytest.raises(ValueError):
        variator_reference(1.0, 0.0, 0.0, 0.0, PARAMS)


def test_motor_predictor_no_load_and_load():
    pred = MotorSpeedPredictor(PARAMS)
    w0 = pred.motor.no_load_speed(12.0)
    assert w0 == pytest.approx(12.0 / PARAMS.motor.back_emf_constant)
    assert pred.motor_accel(w0, 0.0, 0.0) == pytest.approx(0.0, abs=1e-9)
    # with the motor's friction on, the no-load speed is not held
    assert MotorSpeedPredictor(PARAMS, friction=True).motor_accel(w0, 0.0, 0.0) < 0 \
        or PARAMS.motor.friction_torque == 0
    # steady state at constant wheel speed: motor torque = load power / motor speed
    n = 20001                          # mechanical time constant J R_a/(K_t K_b) = 4.4 s
    t = np.linspace(0, 40.0, n)
    ws = np.full(2 * n - 1, 25.0)
    wa = np.zeros(2 * n - 1)
    w = pred.simulate(t, ws, wa, w0)
    p_load = PARAMS.vehicle.load_torque * 25.0
    torque = PARAMS.motor.torque_constant * pred.motor_current(w[-1])
    assert torque * w[-1] == pytest.approx(p_load, rel=1e-3)
    assert w[-1] < w0
    # re-planning on a measured speed: prediction starts from it
    wm, dw, ddw = pred.predict(650.0, (25.0, 0.0, 0.0))
    assert wm == 650.0 and dw > 0            # below its loaded steady state: speeds up
    assert math.isfinite(ddw)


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
    assert [s.type for s in plan.segments][2:] == ['switch_to_pivot', 'pivot', 'switch_to_drive']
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
    ('name: t\nlimits: {max_speed: 1}\nsegments:\n  - {type: straight, distance: 5, max_speed: 2}\n',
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


# ---- MissionRunner (on-line execution core) --------------------------------------------

from scvt_core.planner import MissionRunner  # noqa: E402


class RunnerRig:
    def __init__(self, plan, omega=731.0, **kw):
        self.r = MissionRunner(plan, **kw)
        self.now = 0.0
        self.omega = omega
        self.feed = True
        self.r.observe_motor_speed(self.now, omega)
        self.r.start(self.now)
        self.outs = []

    def tick(self, n=1, dt=1e-3, on_switch=None):
        o = None
        for _ in range(n):
            self.now += dt
            if self.feed:
                self.r.observe_motor_speed(self.now, self.omega)
            o = self.r.step(self.now)
            if o.switch_request and on_switch:
                on_switch(self, o)
            self.outs.append(o)
            if o.finished:
                break
        return o


def _ok(rig, o):
    rig.r.switch_result(o.segment_index, True, 'ok')


def test_runner_follows_the_plan_and_ends_at_neutral(plan):
    rig = RunnerRig(plan)
    o = rig.tick(30000, on_switch=_ok)
    assert o.finished and o.success and o.phase == 'done'
    assert not o.track and o.theta_d == 0.0
    assert o.elapsed == pytest.approx(22.0, abs=2e-3)
    assert o.distance == pytest.approx(20.0, rel=0.01)
    reqs = [x.switch_request for x in rig.outs if x.switch_request]
    assert reqs == ['pivot', 'drive', 'pivot', 'drive']
    # the reference tracks what the plan's offline prediction gives at the same speed
    mid = next(x for x in rig.outs if abs(x.plan_time - 2.0) < 5e-4)
    s = plan.sample(mid.plan_time, prediction=False)
    th, _, _ = variator_reference(s.wheel_speed, 0.0, 731.0, 0.0, PARAMS)
    assert mid.theta_d == pytest.approx(th, rel=1e-6)


def test_runner_replans_on_measured_motor_speed(plan):
    a, b = RunnerRig(plan, omega=731.0), RunnerRig(plan, omega=650.0)
    oa, ob = a.tick(2000), b.tick(2000)
    assert oa.wheel_speed == pytest.approx(ob.wheel_speed)
    # a slower motor needs a larger variator angle for the same wheel speed
    assert ob.theta_d > oa.theta_d > 0
    G = PARAMS.vehicle.wheel_gear_ratio
    assert math.tan(ob.theta_d) == pytest.approx(G * ob.wheel_speed / 650.0, rel=1e-3)


def test_runner_holds_plan_clock_until_switch_confirmed(plan):
    rig = RunnerRig(plan, switch_wait_timeout=3.0)
    pending = []
    o = rig.tick(8000, on_switch=lambda r, o: pending.append(o.segment_index))
    assert pending == [1]                       # asked once, not confirmed
    asked = next(x for x in rig.outs if x.switch_request)
    assert asked.plan_time == pytest.approx(4.1 + 0.05, abs=2e-3)  # after the settle time
    assert o.phase == 'switching' and o.plan_time == pytest.approx(6.1, abs=1e-3)
    assert o.wheel_speed == 0.0 and o.theta_d == 0.0
    rig.r.switch_result(1, True)
    o = rig.tick(100)
    assert o.phase == 'running' and o.segment_type == 'pivot'
    assert o.elapsed - o.plan_time == pytest.approx(8.0 - 6.1, abs=2e-3)


def test_runner_fails_on_switch_failure_and_timeout(plan):
    rig = RunnerRig(plan)
    o = rig.tick(30000, on_switch=lambda r, o: r.r.switch_result(o.segment_index, False,
                                                                 'FAULT: timed out'))
    assert o.finished and not o.success and o.phase == 'failed'
    assert 'timed out' in o.message and o.theta_d == 0.0 and not o.track
    rig2 = RunnerRig(plan, switch_wait_timeout=0.5)
    o = rig2.tick(30000)
    assert o.finished and not o.success and 'no switch confirmation' in o.message
    assert o.elapsed == pytest.approx(6.1 + 0.5, abs=5e-3)


def test_runner_cancel_ramps_smoothly_to_neutral(plan):
    rig = RunnerRig(plan, stop_accel=2.0)
    o = rig.tick(2000)                          # mid run 1, fast
    v0 = o.wheel_speed
    assert v0 > 10
    rig.r.cancel(rig.now)
    stop = []
    while not o.finished:
        o = rig.tick()
        stop.append(o)
    assert o.phase == 'aborted' and not o.success and not o.track and o.theta_d == 0.0
    ramp = [x for x in stop if x.phase == 'stopping']
    speeds = np.array([x.wheel_speed for x in ramp])
    assert np.all(np.diff(speeds) <= 1e-12)     # monotonic down, no jump
    assert abs(speeds[0] - v0) < 0.05 and speeds[-1] < 0.05
    thetas = np.array([x.theta_d for x in ramp])
    assert np.max(np.abs(np.diff(thetas))) < 1e-3
    duration = ramp[-1].elapsed - ramp[0].elapsed
    assert duration == pytest.approx(math.pi * v0 * PARAMS.vehicle.wheel_radius / (2 * 2.0),
                                     abs=5e-3)
    assert all(x.segment_type == 'stopping' for x in ramp)


def test_runner_stale_motor_speed_stops(plan):
    rig = RunnerRig(plan, motor_timeout=0.1)
    rig.tick(1500)
    rig.feed = False
    o = rig.tick(20000)
    assert o.finished and o.phase == 'failed' and 'stale' in o.message
    assert not o.track and o.theta_d == 0.0
    assert all(math.isfinite(x.theta_d) for x in rig.outs)


def test_runner_rejects_bad_motor_speed(plan):
    r = MissionRunner(plan)
    assert r.observe_motor_speed(0.0, math.nan) is not None
    assert r.observe_motor_speed(0.0, -5.0) is not None
    with pytest.raises(RuntimeError):
        r.start(0.0)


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


def test_sine_profile_scalar_and_array_paths_agree():
    for p in (SineProfile(3.0, 2.0, 0.5), SineProfile(-1.0, 1.0, 0.5), SineProfile(2.0, 4.0, 2.0)):
        t = np.linspace(-0.1, p.duration + 0.1, 997)
        arr = np.array(p.evaluate(t))
        sca = np.array([p.evaluate(float(x)) for x in t]).T
        assert np.allclose(arr, sca, rtol=1e-12, atol=1e-12)


def _lagging_drive(rig, slip=0.9, tau=0.08, n=6000, dt=1e-3):
    """A drive that realises only `slip` of the commanded wheel speed, with a first-order
    lag `tau` (a stand-in for the graph's delays); feeds back wheel positions and speeds.
    Returns the plant wheel angle at the first switch request and the requests seen."""
    G = PARAMS.vehicle.wheel_gear_ratio
    w = angle = 0.0
    at_request = None
    for _ in range(n):
        o = rig.tick(1, dt)
        w += dt / tau * (slip * o.wheel_speed - w)
        angle += w * dt
        rig.r.observe_wheel_positions(angle, angle)        # drive mode: both wheels
        rig.r.observe_wheels(rig.now, w * G, w * G)
        if o.switch_request:
            at_request = (angle, abs(w))
            break
    return at_request


def test_rotation_feedback_completes_the_run_before_the_switch(plan):
    run1 = plan.segments[0]
    planned = run1.wheel_angle
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, position_tolerance=0.05)
    got = _lagging_drive(rig)
    assert got is not None, 'switch never requested'
    angle, speed = got
    assert abs(angle - planned) < 0.05 + 1e-3          # run 1 completed within tolerance
    assert speed * PARAMS.vehicle.wheel_gear_ratio < 0.5   # and the wheels stand still
    # the plan clock waited for it: the request came after the planned switch settle time
    assert rig.r.plan_time(rig.now) >= run1.t_end


def test_without_feedback_the_lagging_drive_falls_short(plan):
    run1 = plan.segments[0]
    rig = RunnerRig(plan, position_gain=0.0)
    got = _lagging_drive(rig)
    assert got is not None
    assert got[0] < 0.95 * run1.wheel_angle           # 10 % slip: ~10 % short


def _fly_mission(rig, tau=0.08, dt=1e-3, n=40000, speeds_only=False, nudge=None,
                 dead_band=0.0):
    """The whole plan through a drive with a first-order lag `tau`: both wheels turn
    with the reference wheel in drive mode, opposite in pivot mode. `nudge(o)` at a
    switch request may return a pivot-coordinate offset added to the wheels then (the
    wheels creeping after the request). Reference speeds below `dead_band` [rad/s] do not
    move the wheels. Returns the final (drive, pivot) coordinates,
    the runner's closed_run records and the last output."""
    G = PARAMS.vehicle.wheel_gear_ratio
    st = {'w': 0.0, 'l': 0.0, 'r': 0.0}
    closed = []

    def on_switch(rig_, o):
        closed.append(rig_.r.closed_run)
        d = nudge(o) if nudge else 0.0
        st['l'] -= d
        st['r'] += d
        _ok(rig_, o)

    o = None
    for _ in range(n):
        o = rig.tick(1, dt, on_switch=on_switch)
        if o.finished:
            break
        cmd = o.wheel_speed if abs(o.wheel_speed) > dead_band else 0.0
        st['w'] += dt / tau * (cmd - st['w'])
        sl = -1.0 if o.mode == 'pivot' else 1.0
        st['l'] += sl * st['w'] * dt
        st['r'] += st['w'] * dt
        if not speeds_only:
            rig.r.observe_wheel_positions(st['l'], st['r'])
        rig.r.observe_wheels(rig.now, sl * st['w'] * G, st['w'] * G)
    return (0.5 * (st['l'] + st['r']), 0.5 * (st['r'] - st['l'])), closed, o


def _planned_totals(plan):
    drive = sum(s.wheel_angle for s in plan.segments if s.type == 'straight')
    pivot = sum(s.wheel_angle for s in plan.segments if s.type == 'pivot')
    return drive, pivot


def test_rotation_feedback_counts_from_the_mission_start(plan):
    """What the first turn leaves over (here: the wheels creep 0.1 rad after its switch
    request) the second turn takes back, so the heading errors do not add up."""
    tol = 0.05
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, position_tolerance=tol)
    turns = [s.index for s in plan.segments if s.type == 'pivot']
    runs = [s.index for s in plan.segments if s.type in ('straight', 'pivot')]
    (drive, pivot), closed, o = _fly_mission(
        rig, nudge=lambda o: 0.1 if o.segment_index == turns[0] + 1 else 0.0)
    assert o.finished and o.success and o.message == 'mission complete', o.message
    want_drive, want_pivot = _planned_totals(plan)
    assert abs(pivot - want_pivot) < tol + 1e-3          # not 0.1 + the residuals
    # the last run is not held for its residual (the mission keeps the plan's time)
    assert abs(drive - want_drive) < 0.02 * plan.segments[runs[-1]].wheel_angle
    # each request reports its run or turn: (index, planned, made, residual), and the end
    # the last one
    assert [c[0] for c in closed] == runs[:-1]
    # (made = planned + what the run before it in the same coordinate left - residual,
    # give or take what the wheels coasted after that request)
    last = rig.r.closed_run
    before = next(c for c in reversed(closed) if plan.segments[c[0]].type == 'straight')
    assert last[0] == runs[-1]
    assert last[2] == pytest.approx(last[1] + before[3] - last[3], abs=tol)   # + coasting
    second = next(c for c in closed if c[0] == turns[1])
    assert second[2] - second[1] < -0.1 + tol           # the second turn took the 0.1 back
    assert all(abs(c[3]) < tol for c in closed)


def test_rotation_feedback_from_output_speeds_alone(plan):
    """Without joint_states the same counting runs on the integrated output speeds."""
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, position_tolerance=0.05)
    (drive, pivot), closed, o = _fly_mission(rig, speeds_only=True)
    assert o.finished and o.success, o.message
    want_drive, want_pivot = _planned_totals(plan)
    assert abs(pivot - want_pivot) < 0.05 + 1e-3
    assert abs(drive - want_drive) < 0.02 * plan.segments[-1].wheel_angle
    assert len(closed) == 4 and all(abs(c[3]) < 0.05 for c in closed)


def test_closing_integral_gets_through_a_dead_band(plan):
    """Reference wheel speeds below 0.15 rad/s do not move the wheels (as one count of the
    variator-angle sensor on the robot): the proportional correction alone stalls 0.075
    rad short, beyond the 0.05 rad tolerance, and the first switch is never requested;
    with the integral it is, and the mission completes."""
    kw = dict(position_gain=2.0, switch_speed=0.5, position_tolerance=0.05,
              switch_wait_timeout=3.0)
    _, closed, o = _fly_mission(RunnerRig(plan, **kw), dead_band=0.15)
    assert o.finished and not o.success and 'switch not requested' in o.message
    assert closed == []
    (drive, pivot), closed, o = _fly_mission(RunnerRig(plan, closing_integral_gain=1.0, **kw),
                                             dead_band=0.15)
    assert o.finished and o.success, o.message
    assert len(closed) == 4 and all(abs(c[3]) < 0.05 for c in closed)
    assert abs(pivot - _planned_totals(plan)[1]) < 0.05 + 1e-3


def test_a_late_confirmation_does_not_shorten_the_next_wait(plan):
    """The first switch is confirmed 0.55 s after its planned period (the plan clock
    waits for it); at the second, the wheels still turn until 1 s after its period, so
    its request waits. That wait is its own: it starts at the end of the second period,
    not at the end of the first (the stale start failed the second switch at once in a
    loaded HIL run, "3.4 s after" with a 3 s timeout)."""
    rig = RunnerRig(plan, switch_wait_timeout=3.0, switch_speed=0.5)
    second = plan.segments[3]
    assert second.type == 'switch_to_drive'
    pending, requests = [], []

    def later(rig_, o):
        requests.append((o.segment_index, rig_.now))
        pending.append((o.segment_index, rig_.now + (2.5 if o.segment_index == 1 else 0.0)))

    o = None
    for _ in range(40000):
        o = rig.tick(1, 1e-3, on_switch=later)
        if o.finished:
            break
        for item in list(pending):
            if rig.now >= item[1]:
                rig.r.switch_result(item[0], True, 'ok')
                pending.remove(item)
        turning = o.segment_index == 3 and rig.now < second.t_end + 0.55 + 1.0
        rig.r.observe_wheels(rig.now, 5.0 if turning else 0.0, 5.0 if turning else 0.0)
    assert o.finished and o.success, o.message
    assert [i for i, _ in requests] == [1, 3, 5, 7]
    # requested once the wheels have stood for switch_settle (0.05 s)
    assert requests[1][1] == pytest.approx(second.t_end + 0.55 + 1.0 + 0.05, abs=0.01)


def test_turns_close_on_the_heading_tolerance(plan):
    """heading_tolerance is the heading a turn may be off before the switch after it is
    requested; as wheel rotation (b/2)/r of it: 0.008 rad -> 0.02 rad."""
    r = MissionRunner(plan, position_tolerance=0.05, heading_tolerance=0.008)
    assert r.turn_tolerance == pytest.approx(0.008 * 0.5 * PARAMS.vehicle.track_width
                                             / PARAMS.vehicle.wheel_radius)
    assert MissionRunner(plan, position_tolerance=0.05).turn_tolerance == 0.05
    tight = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, position_tolerance=0.05,
                      heading_tolerance=0.008, closing_integral_gain=1.0)
    (_, pivot), closed, o = _fly_mission(tight, dead_band=0.15)
    assert o.finished and o.success, o.message
    turns = [c for c in closed if plan.segments[c[0]].type == 'pivot']
    assert len(turns) == 2 and all(abs(c[3]) < tight.r.turn_tolerance for c in turns)
    assert abs(pivot) < tight.r.turn_tolerance + 0.01    # + what coasted after the request


def test_one_slow_reading_of_turning_wheels_is_not_settled(plan):
    """A quantised output speed flickers 0.785 / 0.262 rad/s while the wheels still turn
    at ~0.5 rad/s: the switch is requested only after switch_settle of readings below
    switch_speed without a break, not at the first low one."""
    rig = RunnerRig(plan, switch_speed=0.5, switch_settle=0.05)
    first = plan.segments[1]
    stop_at = first.t_start + 0.5
    requests = []
    k = 0
    while not requests and rig.now < first.t_end + 1.0:
        rig.tick(1, 1e-3, on_switch=lambda r, o: requests.append(r.now))
        k += 1
        turning = rig.now < stop_at
        w = (0.785 if k % 2 else 0.262) if turning else 0.0
        rig.r.observe_wheels(rig.now, w, w)
    assert requests, 'never requested'
    assert requests[0] == pytest.approx(stop_at + 0.05, abs=3e-3)


def test_a_runaway_stops_the_mission(plan):
    """Wheels that turn at three times the reference (a stand-in for the variator at its
    stops) leave the plan further and further behind them: past max_position_error the
    mission stops as on a cancel (ramp to neutral, failed), it does not drive on."""
    G = PARAMS.vehicle.wheel_gear_ratio
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, max_position_error=10.0)
    angle = 0.0
    o = None
    for _ in range(20000):
        o = rig.tick(1, 1e-3, on_switch=_ok)
        if o.finished:
            break
        w = 3.0 * o.wheel_speed
        angle += w * 1e-3
        rig.r.observe_wheel_positions(angle, angle)
        rig.r.observe_wheels(rig.now, w * G, w * G)
    assert o.finished and not o.success and o.phase == 'failed'
    assert 'past the plan' in o.message and 'run 1' in o.message
    assert not o.track and o.theta_d == 0.0
    stopping = [x for x in rig.outs if x.phase == 'stopping']
    assert stopping, 'no stop ramp'
    assert angle < plan.segments[0].wheel_angle * 1.5      # stopped well before 3x the run


def test_without_feedback_no_runaway_guard(plan):
    """position_gain 0 (pure feed-forward, no wheel measurement): the guard has nothing to
    measure against and the plan runs to its end."""
    rig = RunnerRig(plan, position_gain=0.0, max_position_error=1.0)
    o = rig.tick(30000, on_switch=_ok)
    assert o.finished and o.success, o.message


def test_wheels_behind_the_plan_are_not_a_runaway(plan):
    """Wheels that make only 30 % of the reference fall far behind the plan (a starved
    plant on the wall clock): the guard does not stop that, the mission goes on."""
    G = PARAMS.vehicle.wheel_gear_ratio
    rig = RunnerRig(plan, position_gain=2.0, switch_speed=0.5, max_position_error=10.0,
                    switch_wait_timeout=60.0)
    angle = 0.0
    worst = 0.0
    for _ in range(8000):
        o = rig.tick(1, 1e-3, on_switch=_ok)
        assert not o.finished, o.message
        w = 0.3 * o.wheel_speed
        angle += w * 1e-3
        rig.r.observe_wheel_positions(angle, angle)
        rig.r.observe_wheels(rig.now, w * G, w * G)
        worst = max(worst, rig.r.position_error)
    assert worst > 10.0                               # far behind, still running
