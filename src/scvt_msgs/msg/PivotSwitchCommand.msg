# Command to the pivot-switch motor, on `pivot_switch/command` (reliable, depth 10),
# from the pivot sequencer to the hardware interface, re-sent at 20 Hz while it
# applies. The motor stops at its end stop (current limit) on its own; the hardware
# interface stops it when no command arrived for 200 ms.

int8 DIRECTION_OFF = 0
int8 DIRECTION_TO_PIVOT = 1
int8 DIRECTION_TO_DRIVE = -1

std_msgs/Header header

int8 direction
