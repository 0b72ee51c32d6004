# pivot_sequencer node parameters (physical parameters come from config/mosts.yaml:
#   pivot_sequencer --ros-args --params-file mosts.yaml --params-file pivot_sequencer.yaml)
# Output speeds are the S-CVT output shafts' (the joint_states wheel speeds times
# vehicle.wheel_gear_ratio).
/**/pivot_sequencer:
  ros__parameters:
    # The wheels count as stopped below 1 rad/s at the output shaft (0.25 rad/s at the
    # wheel with the 4:1 gear, 18 mm/s at the rim) for stop_settle_time: at 7000 rpm that
    # is a variator angle of 1.4 mrad, 3.6 counts of the 0.38 mrad angle sensor (half of
    # that rests on a count's toggle). chosen
    stopped_speed: 1.0            # [rad/s]
    # A switch request is refused outright while an output turns faster than this: the
    # planner must bring the variator to neutral first.
    refuse_speed: 5.0             # [rad/s]
    # Short: the plan's switch period is the swing itself (pivot.switch_time) plus
    # this; the wheels are already at rest when the planner asks.
    stop_settle_time: 0.05        # [s]
    stop_timeout: 3.0             # give up waiting for the wheels [s]
    # The switch swings end stop to end stop in pivot.switch_time (2 s); twice that
    # without the current crossing pivot.current_limit is a fault.
    switch_timeout: 4.0           # [s]
    confirm_timeout: 0.5          # target mode must be reported this soon after [s]
    # Ignore end-stop samples in the first 0.2 s of a swing (10 % of it): the motor's
    # inrush current at start can cross the limit, and the device still holds the
    # previous end stop's flag for 0.1 s (mosts_sim plant: end_stop_hold).
    end_stop_blanking: 0.2        # [s]
    feedback_timeout: 0.5         # joint_states, pivot_switch/state stale after [s]
    # The `pivot` action turns at up to 0.6 m/s at the rim (7.5 rad/s at the wheel).
    pivot_max_speed: 0.6          # [m/s]
    server_timeout: 5.0           # wait for follow_mission [s]
