"""Load, traction, the motor-speed predictor and the variator reference (pure Python)."""
import math

import numpy as np
import pytest

from scvt_core import vehicle
from scvt_core.params import load_parameters
from scvt_core.planning.predictor import (Mode, mode_wheel_inertia, MotorSpeedPredictor,
                                          traction_acceleration_limit, variator_reference)

PARAMS = load_parameters()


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


def test_modes_and_their_inertia():
    vp = PARAMS.vehicle
    assert mode_wheel_inertia(Mode.DRIVE, vp) == pytest.approx(vehicle.wheel_inertia(vp))
    assert mode_wheel_inertia(Mode.PIVOT, vp) == pytest.approx(
        vp.yaw_inertia * (2 * vp.wheel_radius / vp.track_width) ** 2)
    # the value of the enum names the mode (what the logs show)
    assert mode_wheel_inertia('pivot', vp) == mode_wheel_inertia(Mode.PIVOT, vp)
    for bad in ('turn', None):
        with pytest.raises(ValueError, match='drive.*pivot'):
            mode_wheel_inertia(bad, vp)
        with pytest.raises(ValueError, match='drive.*pivot'):
            MotorSpeedPredictor(PARAMS).motor_accel(700.0, 1.0, 0.0, bad)
    # the lighter pivot load allows more acceleration at the rim than the 50 kg drive load
    assert traction_acceleration_limit(PARAMS, 0.9, Mode.PIVOT) > \
        traction_acceleration_limit(PARAMS, 0.9, Mode.DRIVE) > 0
