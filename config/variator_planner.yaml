# variator_planner node parameters (physical parameters come from config/mosts.yaml:
#   variator_planner --ros-args --params-file config/mosts.yaml \
#                    --params-file config/variator_planner.yaml)
# The planner follows the node clock: with use_sim_time it runs on the plant's /clock.
variator_planner:
  ros__parameters:
    # scvt/shift_reference rate while a mission runs (the shift controller's loop rate)
    # 250 Hz: the shift controller advances a TRACK reference by its age with its
    # derivatives, so a faster stream only costs CPU (the graph shares 2 cores).
    rate: 250.0                   # [Hz]
    # MODE_REGULATE theta = 0 re-send rate when idle (REGULATE never goes stale)
    idle_rate: 20.0               # [Hz]
    state_rate: 10.0              # mission/state re-publish rate [Hz]
    feedback_rate: 10.0           # follow_mission feedback rate [Hz]
    # theta_d is re-planned from the MEASURED motor speed each tick; without a motor
    # speed for motor_timeout the mission stops (ramp to neutral) and fails.
    motor_timeout: 0.2            # [s]
    # First-order filter of the measured motor speed (encoder noise would otherwise go
    # straight into theta_d); 20 ms is well below the motor's 4.4 s mechanical time
    # constant J R_a / (K_t K_b).
    motor_speed_filter_time: 0.02 # [s]
    # Cancel / fault ramp to a stop: sine-shaped deceleration peaking at 1.5 m/s^2 at the
    # rim (about half the traction-limited 2.9 m/s^2 of the plan, so a stop never slips).
    stop_accel: 1.5               # [m/s^2]
    # Fail the mission when the pivot switch has not confirmed this long after the
    # planned switch period (the sequencer's own switch_timeout is 4 s).
    switch_wait_timeout: 3.0      # [s]
    # switch_mode is requested once the wheels have been settled (output shafts slower
    # than switch_speed, the run or turn within its tolerance) this long without a break,
    # and not before this long into the switch period: one low reading of a quantised
    # speed while the wheels still turn is not a stop. Kept short: the plant's swing
    # alone takes pivot.switch_time (2 s), so every overhead here (and the sequencer's
    # stop_settle_time) makes the plan clock wait.
    switch_settle: 0.05           # [s]
    server_timeout: 5.0           # wait for switch_mode (pivot_sequencer) [s]
    # The plan is a feed-forward; the rotation the wheels really made in the current run
    # or turn (output shafts, scvt/state) is fed back: reference wheel speed = plan +
    # position_gain * (planned - measured rotation), at most max_correction of the run's
    # peak speed. 2 1/s (time constant 0.5 s) is well below the shift loop's
    # omega_n = 10 rad/s. Without it, the graph's delays leave each run ~4 % short and
    # each pivot ~25 % under-turned.
    position_gain: 2.0            # [1/s]
    max_correction: 0.25          # [-]
    # A pivot switch is requested only below this output-shaft speed; the sequencer
    # refuses above its own (higher) threshold, 5 rad/s.
    switch_speed: 0.5             # [rad/s]
    # ...and only once the straight run before it is within this wheel rotation of the
    # plan (the residual is still corrected in the switch period): 0.05 rad of wheel =
    # 4 mm at the rim.
    position_tolerance: 0.05      # [rad]
    # ...or the turn before it within this heading: a turn's residual turns the whole
    # next run (0.05 rad of wheel would be 1.15 deg, 14 cm sideways over the paper's
    # 6.8 m run). 0.008 rad = 0.46 deg = 0.02 rad of wheel, 5 cm over 6.8 m. Runs and
    # turns are counted from the mission start, so one turn's residual is taken back by
    # the next instead of adding up.
    heading_tolerance: 0.008      # [rad]
    # While a run or turn is closed in the switch period, the correction is PI, the
    # integral running only while the output shafts turn slower than switch_speed: on
    # the robot one count of the variator-angle sensor (0.38 mrad) is ~0.3 rad/s of
    # output shaft, a dead band in which position_gain alone stalls ~0.06 rad short.
    # 1 1/s^2 = position_gain^2 / 4: critically damped on the wheel angle.
    closing_integral_gain: 1.0    # [1/s^2]
    # Wheels this far past the plan of a run or turn are a runaway (seen on a loaded
    # machine in HIL: the variator at its stops, the wheels 50-100 rad past the run's end
    # with the correction at its limit): the mission stops as on a cancel. 10 rad of
    # wheel = 0.8 m at the rim; the normal overshoot stays below 1 rad. Behind the plan
    # (a starved plant on the wall clock) is not a runaway: the mission is only late.
    max_position_error: 10.0      # [rad]
    speed_source: motor           # motor (motor/state speed) | scvt (scvt/state input_speed)
    load_model: paper             # paper (2.5215 Nm) | rolling
    # The paper's simulation has no motor friction; the hardware has ~0.066 Nm
    # (motor.friction_torque). The prediction is re-started from the measured speed
    # every tick, so this only shapes theta_dot_d / theta_ddot_d.
    predictor_friction: false
    # Refuse to start unless pivot_sequencer/state is DRIVE (a robot left in pivot mode,
    # e.g. after a cancel during a switch period, would turn instead of driving).
    require_drive_mode: true
    missions_dir: ""              # relative mission_file names (default config/missions)
    # Energy E = integral |e_a i_a| dt over motor/state stamps (scvt_control.energy):
    # gaps longer than this (50 telemetry periods at 1 kHz) are not bridged, and counted.
    energy_max_gap: 0.05          # [s]
    diagnostics_period: 1.0       # [s]
