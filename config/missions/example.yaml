# A commented example of the MOSTS mission format (the full reference is the docstring
# of src/scvt_core/scvt_core/planning/mission.py). SI units; pivot angles in degrees with
# `angle_deg` or in radians with `angle`.
name: example                       # required: goes into mission/state
description: "a square-ish tour: forward, turn left, forward, turn right, back up"
# duration: 20.0                    # optional: the whole mission must take exactly this [s]
profile: sine                       # optional: the wheel-speed profile of every run and turn
                                    # that names none: sine (default, the paper's sine
                                    # ramps) or least_energy (the shape of least electrical
                                    # energy in the same time: scvt_core.planning.optimal;
                                    # its report: python -m scvt_core.planning.optimal FILE)
limits:                             # optional; omitted keys keep their defaults
  max_speed: 2.0                    # rim speed limit [m/s] (default 4.0)
  max_acceleration: 2.0             # rim acceleration limit [m/s^2] (default 3.5); the
                                    # S-CVT traction limit applies on top
  ramp_fraction: 0.3                # preferred sine-ramp time / run time (default 0.3)
  traction_fraction: 0.9            # usable share of T_max = r mu_s N (default 0.9)
  max_variator_fraction: 0.9        # usable share of the variator range (default 0.9)
  motor_speed_min_rpm: 6500         # motor speed band [rpm] (default 6500..7000, the
  motor_speed_max_rpm: 7000         # paper's), a limit of the least_energy runs and turns
segments:
  - type: straight                  # exact timing: 3 m in 3 s
    label: out
    distance: 3.0
    time: 3.0
    profile: least_energy           # this run only: least energy in its 3 s (its speed,
                                    # acceleration and the other limits as for a sine run)
  - type: pivot                     # quarter turn to the left; each of the two switch
    label: left                     # periods lasts pivot.switch_time unless given here
    angle_deg: 90
    direction: ccw
    max_speed: 0.5                  # as fast as 0.5 m/s at the rim allows
  - type: straight                  # as fast as the limits allow, with 0.8 s ramps
    label: across
    distance: 2.0
    max_speed: 1.5
    ramp_time: 0.8
  - type: wait                      # stand still at neutral for 1 s
    time: 1.0
  - type: pivot
    label: right
    angle: 1.5707963267948966       # radians
    direction: cw
    time: 1.5
    switch_time: 2.0
  - type: straight
    label: back up
    distance: 1.0
    time: 2.5
    reverse: true
