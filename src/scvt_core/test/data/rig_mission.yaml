# The MissionRunner tests' mission: the paper's shape (3 runs, 90 deg CCW and CW pivots,
# 20 m) with round timings the tests count on: 4.1 s runs with the default ramps, 0.85 s
# turns, 2 s switch periods (22 s in all). Kept apart from config/missions/paper.yaml,
# whose timings follow the paper's calibration.
name: rig
duration: 22.0
segments:
  - type: straight
    label: run 1
    distance: 6.6
    time: 4.1
  - type: pivot
    label: pivot ccw
    angle_deg: 90.0
    direction: ccw
    time: 0.85
    switch_time: 2.0
  - type: straight
    label: run 2
    distance: 6.8
    time: 4.1
  - type: pivot
    label: pivot cw
    angle_deg: 90.0
    direction: cw
    time: 0.85
    switch_time: 2.0
  - type: straight
    label: run 3
    distance: 6.6
    time: 4.1
