# Shift controller's loop status, on `shift_controller/status` (sensor data QoS),
# published every control step so a bag shows tracking error and effort.

uint8 STATE_IDLE = 0              # no reference yet: commanding HOLD
uint8 STATE_RUNNING = 1           # closed loop
uint8 STATE_STALE = 2             # state or reference timed out: commanding HOLD
uint8 STATE_FAULT = 3             # rejected input: commanding HOLD

std_msgs/Header header

uint8 state
uint8 reference_mode              # ShiftReference.MODE_*
float64 reference_angle           # theta_d [rad]
float64 variator_angle            # theta used in this step [rad]
float64 tracking_error            # e = theta - theta_d [rad]
float64 tracking_error_rate       # e_dot [rad/s]
float64 shifting_force            # F_s sent [N] (after saturation)
float64 shifting_force_demand     # F_s before saturation [N]
bool saturated                    # force, angle or rate limit active in this step
float64 phi                       # equilibrium angle atan(F_i / F_o) [rad]
float64 input_force               # F_i used [N]
float64 output_force              # F_o used [N]
float64 loop_period               # measured period of this step [s]
