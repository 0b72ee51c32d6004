# The paper's reference mission (Kim, Park & Park 2002, §5.3, Fig. 13a): three straight
# runs and two pivots, 90 deg counter-clockwise then 90 deg clockwise, 20 m in 22 s,
# each pivot with its pivot-switch periods.
#
# The paper gives only the totals (20 m, 22 s, two 90 deg pivots, "an auxiliary 2 s period
# for actuating the pivot switch" during the pivot motion). Chosen here, and why
# (docs/fidelity.md):
# - switch periods: one 2 s auxiliary period per pivot, a 1 s swing to pivot and a 1 s
#   swing back (pivot.switch_time): 4 s in all;
# - turns: 0.85 s each (the 4.3 rad wheel rotation of a 90 deg pivot with the 0.40 m
#   track and 0.073 m wheels);
# - runs: 6.6 m + 6.8 m + 6.6 m = 20 m in 5.433 s each = 16.3 s, with 2.4 s sine ramps:
#   they peak at 293 rpm at the wheel (2.24 m/s), Fig. 13b's ~300 rpm.
# 4 + 1.7 + 16.3 = 22 s.
# Format: see scvt_core/planning/mission.py (docstring) and config/missions/example.yaml.
name: paper
description: "Kim, Park & Park (IJRR 2002) Fig. 13: 3 runs, 90 deg CCW and 90 deg CW pivots, 20 m, 22 s"
duration: 22.0
segments:
  - type: straight
    label: run 1
    distance: 6.6
    time: 5.4333333333333333
    ramp_time: 2.4
  - type: pivot
    label: pivot ccw
    angle_deg: 90.0
    direction: ccw
    time: 0.85
    switch_time: 1.0
  - type: straight
    label: run 2
    distance: 6.8
    time: 5.4333333333333334
    ramp_time: 2.4
  - type: pivot
    label: pivot cw
    angle_deg: 90.0
    direction: cw
    time: 0.85
    switch_time: 1.0
  - type: straight
    label: run 3
    distance: 6.6
    time: 5.4333333333333333
    ramp_time: 2.4
