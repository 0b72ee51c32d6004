"""Force estimator: F_i, F_o from motor current/speed and output-shaft speeds."""
import math

import pytest

from scvt_core import model, vehicle
from scvt_core.control import FilteredDerivative, ForceEstimator
from scvt_core.params import load_parameters
from scvt_core.sequencer import (SWITCH_MODE_DRIVE, SWITCH_MODE_MOVING, SWITCH_MODE_PIVOT,
                                 SWITCH_MODE_UNKNOWN)

PARAMS = load_parameters()
SP, MP, VP = PARAMS.scvt, PARAMS.motor, PARAMS.vehicle


def _steady(theta, motor_speed=700.0):
    """Steady drive at theta: output shafts at ratio, ideal transmission, paper load."""
    w_out = model.speed_ratio(theta, SP) * motor_speed
    t_load_wheels = -vehicle.load_torque(w_out / VP.wheel_gear_ratio, VP)   # > 0 forward
    t_out = t_load_wheels / VP.wheel_gear_ratio
    t_in = t_out / model.torque_ratio(theta, SP)
    current = t_in / MP.torque_constant
    return w_out, current


def test_steady_state_gives_phi_equal_theta():
    est = ForceEstimator(PARAMS, motor_friction=False)
    for theta in (0.05, 0.2, 0.6):
        w_out, current = _steady(theta)
        fi, fo = est.forces(current, 700.0, 0.0, w_out, w_out, 0.0, 0.0)
        assert fi > 0 and fo > 0
        assert model.equilibrium_angle(fi, fo) == pytest.approx(theta, rel=1e-6)
        # the paper's load reflected: T_out = 2.5215 / G (tanh saturated)
        assert fo * SP.output_contact_radius == pytest.approx(
            VP.load_torque / VP.wheel_gear_ratio, rel=1e-3)


def test_reverse_gives_negative_output_force():
    est = ForceEstimator(PARAMS, motor_friction=False)
    w_out, current = _steady(-0.2)
    fi, fo = est.forces(current, 700.0, 0.0, w_out, w_out, 0.0, 0.0)
    assert fi > 0 and fo < 0
    assert model.equilibrium_angle(fi, fo) == pytest.approx(-0.2, rel=1e-6)


def test_inertial_terms():
    est = ForceEstimator(PARAMS, include_grade=False, motor_friction=False)
    # accelerating motor with no current: the input discs are driven backwards
    fi, _ = est.forces(0.0, 100.0, 50.0, 0.0, 0.0, 0.0, 0.0)
    assert fi == pytest.approx(-MP.equivalent_inertia * 50.0 / SP.input_contact_radius)
    # at rest (no load, tanh(0) = 0), accelerating outputs need J_w/2 * a_w / G each
    _, fo = est.forces(0.0, 0.0, 0.0, 0.0, 0.0, 8.0, 8.0)
    j_w = vehicle.wheel_inertia(VP)
    g = VP.wheel_gear_ratio
    assert fo == pytest.approx(2 * 0.5 * j_w * (8.0 / g) / g / SP.output_contact_radius)


def test_motor_friction_subtracted():
    with_f = ForceEstimator(PARAMS)
    without = ForceEstimator(PARAMS, motor_friction=False)
    a = with_f.forces(5.0, 700.0, 0.0, 10.0, 10.0, 0.0, 0.0)[0]
    b = without.forces(5.0, 700.0, 0.0, 10.0, 10.0, 0.0, 0.0)[0]
    assert b - a == pytest.approx(MP.friction_torque / SP.input_contact_radius, rel=1e-6)


def test_pivot_mode_counts_left_shaft_reversed():
    est = ForceEstimator(PARAMS)
    w = 20.0
    _, fo_pivot = est.forces(1.0, 700.0, 0.0, -w, w, 0.0, 0.0, pivot=True)
    _, fo_drive = est.forces(1.0, 700.0, 0.0, w, w, 0.0, 0.0, pivot=False)
    assert fo_pivot == pytest.approx(fo_drive, rel=1e-6) and fo_pivot > 0
    # inferred from the speeds
    est.update_motor(0.0, 1.0, 700.0)
    est.update_outputs(0.0, -w, w)
    assert est.estimate().pivot
    est.update_outputs(0.001, w, w)
    assert not est.estimate().pivot
    est.update_outputs(0.002, 0.0, 0.0)   # too slow to tell: keep the last mode
    assert not est.estimate().pivot


def test_filtered_derivative_tracks_a_ramp():
    d = FilteredDerivative(0.005)
    for k in range(200):
        t = k * 1e-3
        d.update(t, 3.0 * t)
    assert d.value == pytest.approx(3.0, rel=1e-6)
    v = d.value
    d.update(0.1, 123.0)        # out-of-order sample ignored
    assert d.value == v
    with pytest.raises(ValueError):
        FilteredDerivative(-1.0)


def test_sampled_estimate_recovers_accelerating_drive():
    est = ForceEstimator(PARAMS)
    a_m, a_out = 20.0, 4.0
    for k in range(300):
        t = k * 1e-3
        wm = 600.0 + a_m * t
        wo = 10.0 + a_out * t
        est.update_motor(t, 30.0, wm)
        est.update_outputs(t, wo, wo)
    e = est.estimate()
    assert e.motor_accel == pytest.approx(a_m, rel=1e-3)
    assert e.left_accel == pytest.approx(a_out, rel=1e-3)
    fi, fo = est.forces(30.0, wm, a_m, wo, wo, a_out, a_out)
    assert e.input_force == pytest.approx(fi, rel=1e-3)
    assert e.output_force == pytest.approx(fo, rel=1e-3)
    assert e.phi == pytest.approx(model.equilibrium_angle(fi, fo), rel=1e-3)


def test_bad_input_rejected_and_nothing_lost():
    est = ForceEstimator(PARAMS)
    with pytest.raises(ValueError, match='not ready|needs'):
        est.estimate()
    est.update_motor(0.0, 5.0, 700.0)
    est.update_outputs(0.0, 10.0, 10.0)
    before = est.estimate()
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match='finite'):
            est.update_motor(0.001, bad, 700.0)
        with pytest.raises(ValueError, match='finite'):
            est.update_outputs(0.001, 10.0, bad)
    assert est.estimate() == before
    with pytest.raises(ValueError):
        ForceEstimator(PARAMS, load_model='magic')
    with pytest.raises(ValueError):
        ForceEstimator(PARAMS, input_inertia=-1.0)


def test_given_forces_are_the_paper_plants_and_the_switch_mode_sets_the_frame():
    """
    The 'given' method reads eq. 3 as the plant's force_model 'paper'.

    It takes the motor's net torque and the load's reaction, whatever the accelerations; the
    reported switch mode sets the load's frame (pivot: the wheels counter-rotate) and no load
    while the switch swings.
    """
    from scvt_core.plant import Plant, PlantOptions
    plant = Plant(PARAMS, PlantOptions(force_model='paper', initial_variator_angle=0.1))
    for _ in range(300):                               # accelerating from rest
        plant.step()
    s = plant.state
    est = ForceEstimator(PARAMS, method='given', motor_friction=False)
    est.update_switch(SWITCH_MODE_DRIVE)
    est.update_angle(s.variator_angle)
    est.update_motor(0.0, s.armature_current, s.motor_speed)
    est.update_outputs(0.0, s.output_speed_left, s.output_speed_right)
    est.update_motor(0.01, s.armature_current, s.motor_speed - 5.0)   # a large decel
    est.update_outputs(0.01, s.output_speed_left + 5.0, s.output_speed_right + 5.0)
    e = est.estimate()
    assert e.input_force == pytest.approx(s.input_force, rel=1e-6)
    assert e.output_force == pytest.approx(s.output_force, rel=1e-3)
    # pivot: the left wheel backwards carries the same load reaction, not its negative
    est.update_switch(SWITCH_MODE_PIVOT)
    est.update_outputs(0.02, -s.output_speed_left, s.output_speed_right)
    assert est.estimate().output_force == pytest.approx(s.output_force, rel=1e-3)
    est.update_switch(SWITCH_MODE_MOVING)
    assert est.estimate().output_force == 0.0
    # an unknown mode leaves the frame to the output speeds (here counter-rotating: pivot)
    for unknown in (SWITCH_MODE_UNKNOWN, 99, None):
        est.update_switch(unknown)
        assert est.switch_mode is None
        assert est.estimate().output_force == pytest.approx(s.output_force, rel=1e-3)
