import dataclasses
import math

import numpy as np
import pytest

from scvt_core.motor import MotorModel, rad_s_to_rpm
from scvt_core.params import load_parameters


@pytest.fixture(scope='module')
def motor():
    return MotorModel(load_parameters().motor)


def test_no_load_speed_is_about_6990_rpm(motor):
    rpm = rad_s_to_rpm(motor.no_load_speed(12.0))
    print(f'no-load speed {rpm:.1f} rpm (paper: about 7000 rpm)')
    assert 6980 < rpm < 7000
    # with friction the no-load speed is lower, and the current there is friction / K_t
    fm = MotorModel(dataclasses.replace(load_parameters().motor, friction_torque=0.066))
    w_f = fm.no_load_speed(12.0, friction=True)
    assert w_f < fm.no_load_speed(12.0)
    assert math.isclose(fm.steady_state_current(12.0, w_f) * fm.K_t, 0.066, rel_tol=1e-9)
    assert fm.friction_torque(700.0) == pytest.approx(0.066)
    assert fm.friction_torque(700.0, losses=False) == 0.0


def test_electrical_equation(motor):
    # di/dt = 0 at the steady-state current; positive below it
    for w in (0.0, 300.0, 700.0):
        i_ss = motor.steady_state_current(12.0, w)
        assert abs(motor.current_derivative(12.0, i_ss, w)) < 1e-9
        assert motor.current_derivative(12.0, i_ss - 1.0, w) > 0
    assert math.isclose(motor.stall_current(12.0), 12.0 / 0.1174)
    assert math.isclose(motor.stall_torque(12.0), 0.0164 * 12.0 / 0.1174)   # 1.68 Nm, not 2.03
    assert motor.torque(10.0) == pytest.approx(0.164)


def test_steady_state_speed_inverts_torque(motor):
    w = motor.steady_state_speed(12.0, 0.09)
    i = motor.steady_state_current(12.0, w)
    assert motor.torque(i) == pytest.approx(0.09)
    print(f'0.09 Nm (Fig. 15b) at 12 V: {rad_s_to_rpm(w):.0f} rpm, {i:.2f} A')
    assert 5.0 < i < 6.0            # the lead's ~5.5 A


def test_transient_reaches_no_load_speed():
    m = MotorModel(dataclasses.replace(load_parameters().motor, friction_torque=0.0))
    i = w = 0.0
    dt = 2e-4
    for _ in range(int(45.0 / dt)):
        di, dw = m.derivatives(12.0, i, w, 0.0, losses=False)
        i += dt * di
        w += dt * dw
    assert w == pytest.approx(m.no_load_speed(12.0), rel=1e-3)


def test_arrays_work(motor):
    w = np.linspace(0, 700, 5)
    assert motor.steady_state_current(12.0, w).shape == (5,)
