# State of the pivot-switch device (the internal gear that swings one output shaft to
# the other side of the sphere), published on `pivot_switch/state` by the hardware
# interface at 100 Hz, QoS sensor data.

uint8 MODE_DRIVE = 0              # both wheels turn the same way
uint8 MODE_PIVOT = 1              # wheels counter-rotate with equal magnitude
uint8 MODE_MOVING = 2             # between the end stops
uint8 MODE_UNKNOWN = 3            # not yet known (e.g. after power-up)

std_msgs/Header header

uint8 mode
bool motor_on                     # the switch motor is energised
int8 motor_direction              # +1 towards pivot, -1 towards drive, 0 off
float64 motor_current             # switch-motor current [A]
bool end_stop                     # current has crossed the preset limit (at an end stop)
