# Measured (or, in simulation, true) state of the spherical CVT.
# Published by the hardware interface (mosts_driver or mosts_sim) on `scvt/state`
# at the telemetry rate (1 kHz), QoS sensor data. SI units, radians (REP-103).

std_msgs/Header header            # stamp: sample time; frame_id: "base_link"

float64 variator_angle            # theta [rad]; 0 = neutral, < 0 = reverse
float64 variator_velocity         # theta_dot [rad/s]
float64 input_speed               # omega_in, input (motor) shaft [rad/s]
float64 left_output_speed         # left output shaft / wheel [rad/s], + drives forward
float64 right_output_speed        # right output shaft / wheel [rad/s], + drives forward

# Contact forces of eq. (3) [N]. The simulated plant fills the model's true values;
# a hardware interface without force sensors publishes NaN. The shift controller
# estimates them itself by default (parameter force_source).
float64 input_force               # F_i, driving force from the input discs [N]
float64 output_force              # F_o, reaction force of the output discs [N]

bool slip                         # true while a contact carries more than T_max = r mu_s N
float64 traction_margin           # 1 - |T_contact| / T_max of the most loaded contact [-]; < 0 slips; NaN unknown
