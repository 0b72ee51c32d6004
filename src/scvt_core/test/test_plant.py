"""Plant core: energy balance, HOLD and watchdog, saddle, traction limit, pivot, sensors."""
import math

import pytest

from scvt_core.control import ShiftControlLaw
from scvt_core.params import load_parameters
from scvt_core.plant import (DIRECTION_OFF, DIRECTION_TO_DRIVE, DIRECTION_TO_PIVOT, MODE_FORCE,
                             MODE_HOLD, PIVOT_DRIVE, PIVOT_MOVING, PIVOT_PIVOT, Plant,
                             PlantOptions, wrap_int32)


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def regulate(plant, law, theta_d, seconds, pivot=DIRECTION_OFF):
    for _ in range(int(round(seconds / plant.options.step))):
        s = plant.state
        out = law.compute(s.variator_angle, s.variator_velocity, s.input_force,
                          s.output_force, theta_d, 0.0, 0.0)
        plant.set_shift_command(MODE_FORCE, out.shifting_force)
        plant.set_pivot_command(pivot)
        plant.step()
    return plant.state


def test_lossless_energy_balance_with_shifting_and_pivot(params):
    """Electrical input = kinetic + magnetic + potential + losses + load work (< 0.5 %)."""
    climb = params.replace(vehicle={'road_grade': math.radians(10)})
    plant = Plant(climb, PlantOptions(losses=False))
    law = ShiftControlLaw(climb.scvt)
    regulate(plant, law, math.radians(6), 1.5)       # accelerate uphill
    regulate(plant, law, math.radians(2), 1.0)       # slow down (regenerates into the motor)
    regulate(plant, law, 0.0, 0.5)
    regulate(plant, law, 0.0, 2.1, DIRECTION_TO_PIVOT)
    assert plant.state.pivot_mode == PIVOT_PIVOT
    regulate(plant, law, math.radians(1), 0.5)       # turn in place
    bal = plant.energy_balance()
    print({k: round(v, 4) for k, v in bal.items()})
    assert bal['potential'] > 5.0 and bal['load'] > 5.0
    gross = abs(bal['electrical']) + abs(bal['stored'])
    assert abs(bal['residual']) < 0.005 * gross
    assert plant.state.yaw > 0.0                     # theta > 0 in pivot: counter-clockwise


def test_hold_locks_variator_and_watchdog(params):
    plant = Plant(params, PlantOptions())
    assert plant.state.shift_mode == MODE_HOLD       # no command yet
    plant.reset(variator_angle=0.1)
    for _ in range(300):
        plant.set_shift_command(MODE_HOLD)
        plant.step()
    assert plant.state.variator_angle == 0.1 and plant.state.variator_velocity == 0.0
    # force commands then silence: HOLD after command_timeout
    plant.set_shift_command(MODE_FORCE, 0.5)
    t0 = plant.state.t
    timeout = plant.options.command_timeout
    while plant.state.t - t0 < timeout - 0.002:
        plant.step()
    assert plant.state.shift_mode == MODE_FORCE and plant.state.variator_velocity != 0.0
    while plant.state.t - t0 < timeout + 0.002:
        plant.step()
    assert plant.state.shift_mode == MODE_HOLD and plant.state.watchdog
    th = plant.state.variator_angle
    plant.advance(0.1)
    assert plant.state.variator_angle == th


def test_zero_force_is_not_safe_saddle(params):
    """Open loop (F_s = 0) under load runs away from phi; HOLD does not (paper's force model)."""
    plant = Plant(params, PlantOptions(force_model='paper'))
    plant.reset(variator_angle=math.radians(8))
    law = ShiftControlLaw(params.scvt)
    regulate(plant, law, math.radians(8), 0.3)
    th0 = plant.state.variator_angle
    plant.state.variator_angle += 1e-3               # small disturbance
    for _ in range(300):
        plant.set_shift_command(MODE_FORCE, 0.0)
        plant.step()
    drift = abs(plant.state.variator_angle - th0)
    print(f'open-loop drift after 0.3 s: {math.degrees(drift):.2f} deg')
    assert drift > 0.05


def test_bad_commands_hold_and_raise(params):
    plant = Plant(params)
    plant.set_shift_command(MODE_FORCE, 0.2)
    with pytest.raises(ValueError):
        plant.set_shift_command(MODE_FORCE, float('nan'))
    plant.step()
    assert plant.state.shift_mode == MODE_HOLD
    with pytest.raises(ValueError):
        plant.set_shift_command(7, 0.0)
    with pytest.raises(ValueError):
        plant.set_pivot_command(2)
    plant.set_shift_command(MODE_FORCE, 1e6)       # saturated to shifting_force_max
    plant.step()
    assert plant.state.shifting_force == params.scvt.shifting_force_max
    with pytest.raises(ValueError):
        plant.set_state(float('inf'), 0, 700, 0, 0, 0)
    with pytest.raises(ValueError):
        plant.set_state(2.0, 0, 700, 0, 0, 0)
    with pytest.raises(ValueError):
        plant.step(0.5)
    with pytest.raises(ValueError):
        PlantOptions(step=0.0)


def test_traction_limit_slips_instead_of_impossible_torque(params):
    plant = Plant(params, PlantOptions())
    plant.reset(variator_angle=0.0)
    law = ShiftControlLaw(params.scvt)
    slipped = False
    worst = 0.0
    for k in range(300):                             # fast shift: huge wheel acceleration
        s = plant.state
        out = law.compute(s.variator_angle, s.variator_velocity, s.input_force, s.output_force,
                          math.radians(20), 0.0, 0.0)
        plant.set_shift_command(MODE_FORCE, out.shifting_force)
        plant.step()
        slipped |= plant.state.slip
        if plant.state.slip:
            worst = max(worst, abs(plant.state.output_torque))
    assert slipped
    sp = params.scvt
    t_k = 2 * sp.output_contact_radius * sp.mu_static * sp.normal_force
    assert worst <= t_k * (1 + 1e-9)                 # never more than friction carries
    assert plant.state.slip_loss > 0.0
    bal = plant.energy_balance()
    assert abs(bal['residual']) < 1e-3 * abs(bal['electrical'] - bal['stored'])


def test_pivot_switch_timing_and_end_stop(params):
    plant = Plant(params)
    t_moving = t_pivot = None
    seen = []
    for k in range(2500):
        plant.set_shift_command(MODE_HOLD)
        plant.set_pivot_command(DIRECTION_TO_PIVOT)
        plant.step()
        s = plant.state
        if t_moving is None and s.pivot_mode == PIVOT_MOVING:
            t_moving = s.t
            assert s.pivot_current < params.pivot.current_limit
        if t_pivot is None and s.pivot_mode == PIVOT_PIVOT:
            t_pivot = s.t
        if s.end_stop:
            seen.append(s.t)
    assert t_pivot - t_moving == pytest.approx(params.pivot.switch_time, abs=0.01)
    assert s.pivot_motor_direction == 0                 # cut off at the current limit
    assert not s.end_stop                               # flag held 0.1 s only, long ago
    assert seen and seen[0] > t_pivot and seen[-1] - seen[0] == pytest.approx(0.1, abs=0.002)
    assert s.pivot_mode == PIVOT_PIVOT
    # back to drive
    for _ in range(2100):
        plant.set_pivot_command(DIRECTION_TO_DRIVE)
        plant.step()
    assert plant.state.pivot_mode == PIVOT_DRIVE
    # pivot watchdog: the motor stops without commands
    plant.set_pivot_command(DIRECTION_TO_PIVOT)
    plant.advance(0.5)
    # it swung for the watchdog's time only (the position runs 0..1 in switch_time)
    swung = (plant.options.pivot_command_timeout + 0.01) / params.pivot.switch_time
    assert plant.state.pivot_motor_direction == 0 and plant.state.pivot_position < swung


def test_sensors_encoders_and_noise(params):
    assert wrap_int32(2 ** 31) == -2 ** 31 and wrap_int32(-2 ** 31 - 1) == 2 ** 31 - 1
    plant = Plant(params)
    plant.reset(variator_angle=0.05)
    plant.advance(0.5)
    s, m = plant.state, plant.sensors()
    assert m.input_encoder == math.floor(s.input_angle / (2 * math.pi) * 2048) % 2 ** 32 - (
        2 ** 32 if math.floor(s.input_angle / (2 * math.pi) * 2048) % 2 ** 32 >= 2 ** 31 else 0)
    assert abs(m.variator_angle - 0.05) < 2 * math.pi / 2 ** 14
    assert m.armature_current == s.armature_current          # noise off by default
    noisy = [Plant(params, PlantOptions(current_noise=0.1, seed=3)) for _ in range(2)]
    a = [p.sensors().armature_current for p in noisy]
    assert a[0] == a[1] != noisy[0].state.armature_current   # seeded: reproducible


def test_climbs_ten_degrees(params):
    """Paper target: a 10 deg climb with 50 kg. Regulated to ~1 m/s uphill: steady, no slip."""
    climb = params.replace(vehicle={'road_grade': math.radians(10)})
    plant = Plant(climb, PlantOptions())
    law = ShiftControlLaw(climb.scvt)
    theta = math.atan(4.0 * (1.0 / climb.vehicle.wheel_radius) / 700.0)   # ~1 m/s at 700 rad/s
    s = regulate(plant, law, theta, 6.0)
    print(f'10 deg climb: v {s.v:.3f} m/s, motor {s.motor_speed * 60 / (2 * math.pi):.0f} rpm, '
          f'{s.armature_current:.1f} A, traction margin {s.traction_margin:.2f}')
    assert 0.8 < s.v < 1.2 and not s.slip and s.traction_margin > 0.2
    x0 = s.x
    s = regulate(plant, law, theta, 1.0)
    assert s.x - x0 == pytest.approx(s.v, rel=0.05)            # steady uphill
    assert s.potential_energy == pytest.approx(
        climb.vehicle.mass * 9.81 * math.sin(math.radians(10)) * s.x, rel=1e-3)
