# Reference for the shift controller, on `scvt/shift_reference` (reliable, depth 10),
# from the variator planner (or any user).
#
# MODE_TRACK: follow theta_d(t) with its first two derivatives (eq. 26).
# MODE_REGULATE: hold variator_angle; velocity/acceleration are ignored (set to 0).

uint8 MODE_REGULATE = 0
uint8 MODE_TRACK = 1

std_msgs/Header header

uint8 mode
float64 variator_angle            # theta_d [rad]
float64 variator_velocity         # theta_dot_d [rad/s]
float64 variator_acceleration     # theta_ddot_d [rad/s^2]
