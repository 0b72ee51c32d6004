# Command to the shifting actuator, on `scvt/shift_command` (reliable, depth 10),
# from the shift controller to the hardware interface (one per scvt/state sample,
# 250 Hz, stamped with that sample's stamp).
#
# Safe action of the whole graph: MODE_HOLD. The actuator's hold locks the variator
# where it is (the open-loop shifting dynamics are unstable, so zero force is NOT
# safe). Hardware and simulation enter HOLD themselves when no command arrived
# for command_timeout (25 ms, scvt_core.interfaces.SHIFT_COMMAND_TIMEOUT).

uint8 MODE_FORCE = 0              # apply shifting_force
uint8 MODE_HOLD = 1               # lock the variator where it is; shifting_force ignored

std_msgs/Header header

uint8 mode
float64 shifting_force            # F_s [N], already saturated by the controller
