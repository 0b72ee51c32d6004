# The paper's reference mission (Kim, Park & Park 2002, §5.3, Fig. 13a): three straight
# runs and two pivots, 90 deg counter-clockwise then 90 deg clockwise, 20 m in 22 s,
# each pivot with its pivot-switch periods.
#
# The paper gives only the totals (20 m, 22 s, two 90 deg pivots, a 2 s auxiliary switch
# period). Chosen here, and why:
# - switch periods: one 2 s swing to pivot and one 2 s swing back per pivot
#   (pivot.switch_time, the end-stop-to-end-stop time of the switch): 8 s in all;
# - turns: 0.85 s each; the 3.93 rad wheel rotation of a 90 deg pivot (track 0.40 m,
#   wheel 0.08 m) peaks near 9-10 rad/s = 90-100 rpm, the negative extreme of the
#   paper's Fig. 13b (0.83 s is the shortest the traction limit allows with 50 kg);
# - runs: 6.6 m + 6.8 m + 6.6 m = 20 m in 4.1 s each = 12.3 s; they peak near
#   2.3-2.5 m/s = 280-295 rpm at the wheel, the positive extreme of Fig. 13b (300).
# 8 + 1.7 + 12.3 = 22 s.
# Format: see scvt_control/mission.py (docstring) and config/missions/example.yaml.
name: paper
description: "Kim, Park & Park (IJRR 2002) Fig. 13: 3 runs, 90 deg CCW and 90 deg CW pivots, 20 m, 22 s"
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
