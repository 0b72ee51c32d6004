# The paper's reference mission (config/missions/paper.yaml) with the wheel-speed profile
# of least electrical energy for every run and turn (scvt_core.planning.optimal): the
# same segments, times and switch periods, so it arrives where and when paper.yaml does;
# only the shape of each move's wheel speed changes, within the same limits (speed,
# acceleration and traction, the variator range and rate, the shift controller's
# bandwidth) and the motor speed band (the limits' default, 6500-7000 rpm: the paper's).
# Keep the segments equal to paper.yaml's (scvt_core's test_optimal checks it).
#
# What it saves and where from: python -m scvt_core.planning.optimal
# config/missions/paper_least_energy.yaml; in the batch: ros2 run mosts_sim batch_mission
# --mission config/missions/paper_least_energy.yaml --losses.
name: paper_least_energy
description: "the paper mission (Fig. 13) with least-energy wheel-speed profiles, same timing"
duration: 22.0
profile: least_energy        # every run and turn (the sine ramp_time below shapes the
                             # sine move each is compared with)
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
