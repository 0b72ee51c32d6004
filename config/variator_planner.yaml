# variator_planner node parameters. The physical parameters come from mosts.yaml:
#   variator_planner --ros-args --params-file mosts.yaml --params-file variator_planner.yaml
# The planner follows the node clock: with use_sim_time it runs on the plant's /clock.
# The mission runner's parameters are those of scvt_core.planning.RunnerConfig (its
# docstring says what each does); the values below are its defaults, chosen as said.
/**/variator_planner:
  ros__parameters:
    # scvt/shift_reference rate while a mission runs: the shift controller moves a TRACK
    # reference along its derivatives between two, so faster only costs CPU.
    rate: 100.0                   # [Hz]
    # theta_d is re-planned from the MEASURED motor speed each tick; a motor speed older
    # than motor_timeout is predicted forward, and the mission stops (FEED_STALE) when
    # none came for motor_timeout + feed_grace.
    motor_timeout: 0.2            # [s]
    feed_grace: 0.5               # [s]
    # First-order filter of the measured motor speed (encoder noise would otherwise go
    # straight into theta_d); 20 ms is well below the motor's 4.4 s mechanical time
    # constant J R_a / (K_t K_b).
    motor_speed_filter_time: 0.02 # [s]
    # Cancel / fault ramp to a stop: sine-shaped deceleration peaking at 1.5 m/s^2 at the
    # rim (about half the traction-limited 2.9 m/s^2 of the plan, so a stop never slips).
    stop_accel: 1.5               # [m/s^2]
    # switch_mode is requested once the wheels have been settled (output shafts slower
    # than switch_speed, the run or turn within its tolerance) this long without a break:
    # one low reading of a quantised speed while the wheels still turn is not enough.
    switch_settle: 0.05           # [s]
    switch_speed: 1.0             # [rad/s] (the sequencer's stopped_speed)
    # A request the sequencer has not taken up after resend_after (the goal or its answer
    # lost) is sent again; switching to the mode engaged succeeds at once.
    resend_after: 1.0             # [s]
    # Wheel-rotation feedback on the plan: reference wheel speed = plan + position_gain *
    # (planned - measured rotation), the correction limited to max_correction of the
    # segment's peak wheel speed.
    position_gain: 3.0            # [1/s]
    max_correction: 0.25          # [-]
    # A switch waits until the run before it is within position_tolerance of wheel
    # rotation (22 mm at the rim; what is left is carried to the next run of the mode)
    # and a turn within heading_tolerance (0.46 deg). Within it the wheels come to rest.
    position_tolerance: 0.3       # [rad]
    heading_tolerance: 0.008      # [rad]
    # PI closing of the residual in the switch period (a dead band of the drive cannot
    # leave it short); the residual e has closing_factor |e| / (max_correction peak) +
    # closing_settle seconds to close once the plan clock waits (then: STALLED).
    closing_integral_gain: 1.0    # [1/s^2]
    closing_factor: 3.0           # [-]
    closing_settle: 1.5           # [s]
    # Runaway guard (RUNAWAY), not a tolerance: wheels this far AHEAD of the plan.
    max_position_error: 10.0      # [rad]
    load_model: paper             # paper (2.5215 Nm) | rolling
    predictor_friction: false
    require_drive_mode: true
    missions_dir: ""              # relative mission_file names (default: scvt_core's missions)
    energy_max_gap: 0.05          # [s]
