"""
The plant's true state (:class:`PlantState`) and what its sensors measure.

The sensors: :class:`Sensors` and the sensor model :func:`measure`.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import random

from .options import MODE_HOLD, PIVOT_DRIVE, PlantOptions

__all__ = ['PlantState', 'Sensors', 'measure', 'wrap_int32']


def wrap_int32(n: int) -> int:
    """Two's-complement wrap of an integer count to int32 (as an MCU counter wraps)."""
    return ((int(n) + 2 ** 31) % 2 ** 32) - 2 ** 31


@dataclass
class PlantState:
    """True state of the plant (SI). Energies are integrated by the same RK4."""

    t: float = 0.0
    variator_angle: float = 0.0
    variator_velocity: float = 0.0
    motor_speed: float = 0.0            # = S-CVT input speed [rad/s]
    armature_current: float = 0.0
    armature_voltage: float = 12.0
    input_angle: float = 0.0            # unwrapped [rad]
    output_speed_left: float = 0.0      # output shafts [rad/s] (= G * wheel speed)
    output_speed_right: float = 0.0
    wheel_speed_left: float = 0.0
    wheel_speed_right: float = 0.0
    wheel_angle_left: float = 0.0       # unwrapped [rad]
    wheel_angle_right: float = 0.0
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    v: float = 0.0
    yaw_rate: float = 0.0
    shift_mode: int = MODE_HOLD         # effective (after the watchdog)
    shifting_force: float = 0.0         # applied [N]
    watchdog: bool = True               # HOLD forced by missing commands
    at_angle_limit: bool = False
    input_force: float = 0.0            # F_i fed to eq. 3 [N]
    output_force: float = 0.0           # F_o fed to eq. 3 [N]
    input_torque: float = 0.0           # torque the input contact carries [Nm]
    output_torque: float = 0.0          # torque delivered to the output shafts (total) [Nm]
    motor_torque: float = 0.0           # K_t i [Nm]
    slip: bool = False
    traction_margin: float = 1.0
    pivot_mode: int = PIVOT_DRIVE
    pivot_position: float = 0.0         # 0 = drive end stop, 1 = pivot end stop
    pivot_motor_direction: int = 0
    pivot_current: float = 0.0
    end_stop: bool = False
    # energy accounts [J]
    electrical_energy: float = 0.0      # integral of e*i (signed)
    absolute_energy: float = 0.0        # integral of |e*i| (the paper's E)
    copper_loss: float = 0.0
    friction_loss: float = 0.0
    spin_loss: float = 0.0
    slip_loss: float = 0.0
    load_work: float = 0.0              # work against the wheel load (rolling, paper T_L)
    potential_energy: float = 0.0       # work against gravity on the grade
    impact_loss: float = 0.0            # re-stick merges / mode changes
    kinetic_energy: float = 0.0         # motor side + vehicle, now
    magnetic_energy: float = 0.0        # 1/2 L i^2, now


@dataclass
class Sensors:
    """What the hardware measures (and the MCU reports)."""

    t: float
    input_encoder: int                  # int32 counts, wrapping
    left_encoder: int                   # output shafts
    right_encoder: int
    variator_angle: float               # [rad], quantised (+ noise)
    armature_voltage: float
    armature_current: float
    pivot_current: float
    end_stop: bool
    pivot_mode: int
    pivot_motor_direction: int
    input_encoder_cpr: int = 2048
    output_encoder_cpr: int = 2048


def measure(s: PlantState, o: PlantOptions, rng: random.Random, gear_ratio: float,
            angle_quantum: float) -> Sensors:
    """
    Return the sensors' reading of state ``s``.

    Encoder counts of the input shaft and of the output shafts (``gear_ratio`` times the
    wheel angles), the variator angle quantised to ``angle_quantum``, with the options'
    Gaussian noise drawn from ``rng`` (angle, voltage, current, pivot current, in this
    order; none drawn for a noise of 0).
    """
    g = rng.gauss
    G = gear_ratio

    def counts(angle, cpr):
        return wrap_int32(math.floor(angle / (2.0 * math.pi) * cpr))

    ang = s.variator_angle + (g(0.0, o.angle_noise) if o.angle_noise else 0.0)
    ang = round(ang / angle_quantum) * angle_quantum
    return Sensors(
        t=s.t,
        input_encoder=counts(s.input_angle, o.input_encoder_cpr),
        left_encoder=counts(G * s.wheel_angle_left, o.output_encoder_cpr),
        right_encoder=counts(G * s.wheel_angle_right, o.output_encoder_cpr),
        variator_angle=ang,
        armature_voltage=s.armature_voltage + (g(0.0, o.voltage_noise) if o.voltage_noise
                                               else 0.0),
        armature_current=s.armature_current + (g(0.0, o.current_noise) if o.current_noise
                                               else 0.0),
        pivot_current=s.pivot_current + (g(0.0, o.pivot_current_noise) if o.pivot_current_noise
                                         else 0.0),
        end_stop=s.end_stop, pivot_mode=s.pivot_mode,
        pivot_motor_direction=s.pivot_motor_direction,
        input_encoder_cpr=o.input_encoder_cpr, output_encoder_cpr=o.output_encoder_cpr)
