# Drive-motor electrical state, published on `motor/state` by the hardware interface
# at the telemetry rate (1 kHz), QoS sensor data. Energy accounting integrates
# |armature_voltage * armature_current| over header.stamp.

std_msgs/Header header

float64 armature_voltage          # e_a [V]
float64 armature_current          # i_a [A]
float64 speed                     # motor (= S-CVT input) shaft speed [rad/s]
