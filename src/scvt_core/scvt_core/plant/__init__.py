"""
Simulated MOSTS plant: pure-Python core (no rclpy), fixed-step RK4 (paper's integrator).

What it models (SI units, radians):

* Drive motor at a held armature voltage (12 V default), Table 2 constants
  (:class:`scvt_core.motor.MotorModel`): L di/dt = e - R i - K_b w, K_t i at the shaft;
  the equivalent inertia J_eq (0.01 kg m^2, paper) is the input side (motor + S-CVT).
* S-CVT kinematics eq. 1 (:func:`scvt_core.model.speed_ratio`) and torque eq. 2: the
  ideal transmission carries power without loss, T_c w_in = T_out w_out. The wheel side
  (vehicle mass reflected to the wheels, m r_w^2; in a pivot the yaw inertia
  I_z (2 r_w / b)^2) is coupled to the input while the contacts stick:

      n = tan(theta) (r_i/r_o) / G,  w_wheel = n w_in      (constraint)
      T_c = [n^2 I_w T_net + n J I_w n' theta_dot w_in - n J T_L] / (J + n^2 I_w)

  (T_net = K_t i - friction - spin loss; T_L the wheel load). The ratio change does no
  work (nonholonomic constraint), so the drivetrain conserves energy exactly.
* Traction limit: when a contact would carry more than T_max = r mu_s N
  (:func:`scvt_core.model.traction_check`), it slips: it then transmits the kinetic
  friction of eq. 4 (Stribeck), the input and wheel sides move separately, and the
  slip power F dV is a loss. They re-stick when the slip velocity crosses zero and
  the stick torque is within the limit (a plastic merge; its energy is counted as a loss).
* Shifting dynamics eq. 3 (:func:`scvt_core.model.shift_dynamics`) driven by the shift
  command. The contact forces F_i, F_o fed to eq. 3 (``force_model``):
    'contact' (default) the forces the contacts actually carry, T_c/r_i and T_out/r_o,
              inertial parts included: what scvt_core.estimator estimates from the
              motor current and the shaft speeds, so the controller's model and the plant
              agree. With an ideal transmission F_i cos(theta) = F_o sin(theta) while the
              contacts stick (phi = theta), and eq. 3 reduces to theta_ddot = a22 F_s / D.
    'paper'   the paper's reading of F_i, F_o as given external forces: F_i the motor's
              net driving force (K_t i - losses)/r_i, F_o the load's reaction
              -T_L/(G r_o), inertia excluded; equal to the contact forces in steady drive,
              and the open loop is the saddle of eq. 14 about phi. A controller fed with
              the contact-force estimate sees the vehicle's inertia as a disturbance.
  MODE_HOLD locks theta (theta_dot = 0). The mechanical range and the actuator's rate
  limit (scvt.variator_angle_min/max, scvt.variator_rate_max) are hard stops.
* Losses (each can be switched off; all off = the paper's ideal case): spin loss at the
  six contacts (:func:`scvt_core.spin_loss.input_loss_torque`) and bearing friction
  (motor.friction_torque), both as resisting torques at the input shaft.
* Vehicle: planar pose from the two wheel speeds (:mod:`scvt_core.vehicle`), load
  torque (paper constant or rolling resistance) plus road grade.
* Pivot device: the switch motor swings the output shaft between the end stops in
  pivot.switch_time; at an end stop its current rises towards the stall current and the
  device switches itself off when it crosses pivot.current_limit (end_stop flag, held
  for ``end_stop_hold`` = 0.1 s, then cleared; the mode stays). While
  the shaft is between the stops (MOVING) the wheels are disengaged from the S-CVT.
* Sensors as the hardware has them (:meth:`Plant.sensors`): int32 encoder counts of the
  input and the two output shafts, the variator angle (quantised), armature voltage and
  current, pivot-switch current, with optional seeded Gaussian noise (off by default).
  :meth:`Plant.hardware_sample` is what the simulated hardware interface publishes: the
  sensor values where the hardware has sensors, the true state elsewhere.
* Watchdog: HOLD when no shift command arrived for ``command_timeout`` (25 ms) of
  simulated time; the pivot motor stops when no pivot command came for
  ``pivot_command_timeout`` (200 ms): the contract's (scvt_core.interfaces).

Modules: :mod:`.options` (PlantOptions, the mode constants), :mod:`.state` (PlantState,
Sensors and the sensor model), :mod:`.dynamics` (the RK4 right-hand side, slip and
re-stick), :mod:`.pivot` (the pivot switch device), :mod:`.plant` (Plant, the RK4 step
composing them).
"""
from .options import (DIRECTION_OFF, DIRECTION_TO_DRIVE, DIRECTION_TO_PIVOT, FORCE_MODELS,
                      MODE_FORCE, MODE_HOLD, PIVOT_DRIVE, PIVOT_MOVING, PIVOT_PIVOT,
                      PlantOptions)
from .plant import Plant
from .state import PlantState, Sensors, wrap_int32

__all__ = ['PlantOptions', 'PlantState', 'Sensors', 'Plant', 'MODE_FORCE', 'MODE_HOLD',
           'PIVOT_DRIVE', 'PIVOT_PIVOT', 'PIVOT_MOVING', 'DIRECTION_OFF',
           'DIRECTION_TO_PIVOT', 'DIRECTION_TO_DRIVE', 'FORCE_MODELS', 'wrap_int32']
