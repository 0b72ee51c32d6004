"""Plant.hardware_sample: sensor values where the hardware has sensors, true state elsewhere."""
import dataclasses
import math

import pytest

from scvt_core.hardware import HardwareSample, TelemetrySchedule
from scvt_core.params import load_parameters
from scvt_core.plant import (DIRECTION_TO_DRIVE, DIRECTION_TO_PIVOT, MODE_FORCE, MODE_HOLD,
                             PIVOT_MOVING, PIVOT_PIVOT, Plant, PlantOptions)

# HardwareSample field <- PlantState field, for the values taken from the true state
TRUE_STATE = {
    'variator_angle': 'variator_angle', 'variator_velocity': 'variator_velocity',
    'input_speed': 'motor_speed', 'left_output_speed': 'output_speed_left',
    'right_output_speed': 'output_speed_right', 'input_angle': 'input_angle',
    'left_wheel_angle': 'wheel_angle_left', 'right_wheel_angle': 'wheel_angle_right',
    'left_wheel_speed': 'wheel_speed_left', 'right_wheel_speed': 'wheel_speed_right',
    'x': 'x', 'y': 'y', 'yaw': 'yaw', 'linear_velocity': 'v', 'yaw_rate': 'yaw_rate',
    'pivot_mode': 'pivot_mode', 'end_stop': 'end_stop', 'slip': 'slip',
    'input_force': 'input_force', 'output_force': 'output_force',
    'traction_margin': 'traction_margin',
}
SENSED = ('armature_voltage', 'armature_current', 'pivot_current')


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def shift(plant, theta_d, steps, pivot=None):
    for _ in range(steps):
        s = plant.state
        plant.set_shift_command(MODE_FORCE, 40.0 * (theta_d - s.variator_angle)
                                - 3.0 * s.variator_velocity)
        if pivot is not None:
            plant.set_pivot_command(pivot)
        plant.step()


def check_true_state(sample, s):
    for k, f in TRUE_STATE.items():
        assert getattr(sample, k) == getattr(s, f), k
    d = s.pivot_motor_direction
    assert sample.pivot_direction == d and sample.pivot_motor_on == (d != 0)


def test_noise_free_sample_is_the_state(params):
    plant = Plant(params)
    plant.reset(variator_angle=0.02)
    shift(plant, 0.08, 1500)
    s = plant.state
    h = plant.hardware_sample(12.5)
    assert isinstance(h, HardwareSample) and h.stamp == 12.5
    check_true_state(h, s)
    assert h.armature_voltage == s.armature_voltage
    assert h.armature_current == s.armature_current
    assert h.pivot_current == s.pivot_current
    # a moving robot: unwrapped shaft angles, forces and margin known (not NaN)
    assert h.input_angle > 4 * math.pi and h.right_wheel_angle > 0.0 and h.x > 0.0
    assert h.input_force != 0.0 and math.isfinite(h.output_force)
    assert 0.0 < h.traction_margin < 1.0 and not h.slip
    # the variator angle is the true one, not the quantised encoder's
    assert h.variator_angle != plant.sensors().variator_angle


def test_noisy_sample_takes_one_sensor_reading(params):
    opts = PlantOptions(current_noise=0.2, voltage_noise=0.1, pivot_current_noise=0.05,
                        angle_noise=1e-3, seed=11)
    a, b = Plant(params, opts), Plant(params, opts)
    for p in (a, b):
        shift(p, 0.05, 300, pivot=DIRECTION_TO_PIVOT)
    h, m, s = a.hardware_sample(a.state.t), b.sensors(), a.state
    assert dataclasses.asdict(a.state) == dataclasses.asdict(b.state)
    for k in SENSED:                          # the twin's reading: same seed, same draws
        assert getattr(h, k) == getattr(m, k), k
        assert getattr(h, k) != getattr(s, k), k
    check_true_state(h, s)                    # no noise on the rest
    h2 = a.hardware_sample(a.state.t)         # each sample a new reading
    assert h2.armature_current != h.armature_current
    assert h2.variator_angle == h.variator_angle


def test_pivot_swing_and_slip_in_samples(params):
    plant = Plant(params)
    seen = {'moving_on': False, 'end_stop_off': False, 'slip': False}
    sched = TelemetrySchedule(0.02)
    pivot_published = 0
    for k in range(2400):
        plant.set_shift_command(MODE_HOLD)
        plant.set_pivot_command(DIRECTION_TO_PIVOT)
        plant.step()
        h = plant.hardware_sample(plant.state.t)
        check_true_state(h, plant.state)
        if h.pivot_mode == PIVOT_MOVING:
            assert h.pivot_motor_on and h.pivot_direction == DIRECTION_TO_PIVOT
            seen['moving_on'] = True
        if h.end_stop:
            assert h.pivot_mode == PIVOT_PIVOT and not h.pivot_motor_on and h.pivot_direction == 0
            if not seen['end_stop_off']:          # the sample of the crossing
                assert h.pivot_current >= params.pivot.current_limit
            seen['end_stop_off'] = True
        pivot_published += sched.observe(h)[1]
    assert pivot_published > 2400 * 0.001 / 0.02 * 0.9     # the schedule takes the samples
    # back to drive with the variator off neutral: the re-engaging output slips
    plant.reset(variator_angle=0.2, pivot_mode=PIVOT_PIVOT)
    for _ in range(2300):
        shift(plant, 0.2, 1, pivot=DIRECTION_TO_DRIVE)
        h = plant.hardware_sample(plant.state.t)
        check_true_state(h, plant.state)
        if h.slip:
            assert h.traction_margin < 0.0
            seen['slip'] = True
    assert all(seen.values()), seen
