# Pivot sequencer state, on `pivot_sequencer/state`: latched (TRANSIENT_LOCAL,
# depth 1, reliable), published on every transition and at 10 Hz.

uint8 STATE_DRIVE = 0
uint8 STATE_STOPPING = 1
uint8 STATE_SWITCHING_TO_PIVOT = 2
uint8 STATE_PIVOT = 3
uint8 STATE_SWITCHING_TO_DRIVE = 4
uint8 STATE_FAULT = 5

std_msgs/Header header

uint8 state
string state_name
string detail                     # reason of the last transition / fault
