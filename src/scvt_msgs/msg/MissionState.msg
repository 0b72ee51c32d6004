# Mission progress, on `mission/state`, from the variator planner: latched
# (TRANSIENT_LOCAL, depth 1, reliable) and re-published at 10 Hz and on every
# change, so a bag can be cut into segments afterwards.

uint8 SEGMENT_IDLE = 0
uint8 SEGMENT_STRAIGHT = 1
uint8 SEGMENT_SWITCH_TO_PIVOT = 2
uint8 SEGMENT_PIVOT = 3
uint8 SEGMENT_SWITCH_TO_DRIVE = 4
uint8 SEGMENT_STOPPING = 5        # cancel or fault: going to neutral
uint8 SEGMENT_DONE = 6
uint8 SEGMENT_ABORTED = 7

std_msgs/Header header

string mission_name
uint32 segment_index              # 0-based index into the mission's expanded segments
uint32 segment_count
uint8 segment_type
string segment_label
float64 segment_progress          # 0..1
float64 elapsed                   # since mission start [s]
float64 distance                  # path length driven so far (planned) [m]
