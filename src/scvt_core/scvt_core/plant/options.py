"""
Configuration of the simulated plant (:class:`PlantOptions`) and its mode constants.

The command and state constants have the numbers of scvt_msgs (ShiftCommand,
PivotSwitchState, PivotSwitchCommand); the contact modes (``SLIP_*``) are the plant's own.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

from scvt_core import spin_loss, vehicle
from scvt_core.interfaces import PIVOT_COMMAND_TIMEOUT, SHIFT_COMMAND_TIMEOUT

__all__ = ['PlantOptions', 'MODE_FORCE', 'MODE_HOLD', 'PIVOT_DRIVE', 'PIVOT_PIVOT',
           'PIVOT_MOVING', 'DIRECTION_OFF', 'DIRECTION_TO_PIVOT', 'DIRECTION_TO_DRIVE',
           'FORCE_MODELS', 'SLIP_NONE', 'SLIP_OUTPUT', 'SLIP_INPUT']

# Same numbers as scvt_msgs (ShiftCommand, PivotSwitchState, PivotSwitchCommand)
MODE_FORCE, MODE_HOLD = 0, 1
PIVOT_DRIVE, PIVOT_PIVOT, PIVOT_MOVING = 0, 1, 2
DIRECTION_OFF, DIRECTION_TO_PIVOT, DIRECTION_TO_DRIVE = 0, 1, -1
FORCE_MODELS = ('paper', 'contact')
# contact mode of the drivetrain: both contacts stick, the output or the input slips
SLIP_NONE, SLIP_OUTPUT, SLIP_INPUT = 0, 1, 2


@dataclass(frozen=True)
class PlantOptions:
    step: float = 1e-3                  # RK4 step [s]
    losses: bool = False                # master switch; False = the paper's ideal case
    spin_loss: bool = True              # spin loss at the six contacts (if losses)
    bearing_friction: bool = True       # motor.friction_torque (if losses)
    spin_form: str = 'polar'            # scvt_core.spin_loss form
    traction_limit: bool = True         # slip above T_max = r mu_s N
    load_model: str = 'paper'           # vehicle.load_torque model
    force_model: str = 'paper'          # F_i, F_o fed to eq. 3 (see scvt_core.plant)
    voltage: float | None = None        # armature voltage [V]; None = motor.rated_voltage
    command_timeout: float = SHIFT_COMMAND_TIMEOUT        # shift-command watchdog [s]
    pivot_command_timeout: float = PIVOT_COMMAND_TIMEOUT  # pivot-command watchdog [s]
    # initial state
    initial_variator_angle: float = 0.0
    initial_motor_speed: float | None = None  # None = no-load steady state at `voltage`
    initial_pivot_mode: int = PIVOT_DRIVE
    # pivot switch: current time constant (motor electrical + mechanical) [s]. chosen
    pivot_current_tau: float = 0.03
    # how long pivot_switch/state reports end_stop after the current crossed the limit
    # (10 samples of the 100 Hz stream) [s]. chosen
    end_stop_hold: float = 0.1
    # sensors. Encoders: 512-line quadrature = 2048 counts/rev on the input and output
    # shafts; variator angle: 14-bit absolute encoder. chosen
    input_encoder_cpr: int = 2048
    output_encoder_cpr: int = 2048
    variator_angle_bits: int = 14
    current_noise: float = 0.0          # std dev [A]
    voltage_noise: float = 0.0          # std dev [V]
    angle_noise: float = 0.0            # std dev [rad]
    pivot_current_noise: float = 0.0    # std dev [A]
    seed: int = 0

    def __post_init__(self):
        def pos(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'PlantOptions.{name} must be finite and > 0, got {v!r}')

        for n in ('step', 'command_timeout', 'pivot_command_timeout', 'pivot_current_tau',
                  'end_stop_hold'):
            pos(n)
        if self.step > 0.01:
            raise ValueError('PlantOptions.step must be <= 10 ms (RK4 vs L/R = 0.85 ms), '
                             f'got {self.step}')
        for n in ('current_noise', 'voltage_noise', 'angle_noise', 'pivot_current_noise'):
            v = getattr(self, n)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'PlantOptions.{n} must be finite and >= 0, got {v!r}')
        if self.spin_form not in spin_loss.FORMS:
            raise ValueError(f'PlantOptions.spin_form must be one of {spin_loss.FORMS}')
        if self.load_model not in vehicle.LOAD_MODELS:
            raise ValueError(f'PlantOptions.load_model must be one of {vehicle.LOAD_MODELS}')
        if self.force_model not in FORCE_MODELS:
            raise ValueError(f'PlantOptions.force_model must be one of {FORCE_MODELS}')
        if self.voltage is not None and not (math.isfinite(self.voltage)
                                             and abs(self.voltage) <= 48):
            raise ValueError(f'PlantOptions.voltage must be finite, |V| <= 48, got {self.voltage}')
        if self.initial_pivot_mode not in (PIVOT_DRIVE, PIVOT_PIVOT):
            raise ValueError('PlantOptions.initial_pivot_mode must be PIVOT_DRIVE or PIVOT_PIVOT')
        for n in ('input_encoder_cpr', 'output_encoder_cpr', 'variator_angle_bits'):
            if not (isinstance(getattr(self, n), int) and getattr(self, n) > 0):
                raise ValueError(f'PlantOptions.{n} must be a positive integer')
        if self.initial_motor_speed is not None and not math.isfinite(self.initial_motor_speed):
            raise ValueError('PlantOptions.initial_motor_speed must be finite')
        if not math.isfinite(self.initial_variator_angle):
            raise ValueError('PlantOptions.initial_variator_angle must be finite')

    @property
    def ideal(self) -> bool:
        return not self.losses
