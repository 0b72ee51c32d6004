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
    # a mission starts only once the shift controller reports RUNNING (10 s at most):
    # its reference subscription may be matched later than the planner's feeds
    require_controller: true
    missions_dir: ""              # relative mission_file names (default: scvt_core's missions)
    energy_max_gap: 0.05          # [s]
    # cmd_vel (scvt_core.planning.velocity.VelocityFollower): while no mission runs the
    # planner drives the robot from geometry_msgs/Twist on cmd_vel, TwistStamped with
    # cmd_vel_stamped (Nav2 Jazzy's default, enable_stamped_cmd_vel). MOSTS cannot follow
    # an arc: linear.x drives straight in DRIVE, angular.z turns on the spot in PIVOT, and
    # a mode change stops the wheels and swings the pivot switch (pivot.switch_time) first.
    cmd_vel_stamped: false
    cmd_vel:
      # Teleoperation speed: 1 m/s (13.7 rad/s at the 73 mm wheel, about 4 deg of variator
      # at 7000 rpm) is a walking pace indoors; the robot's 5 m/s top speed is for
      # planned missions. 1 rad/s of yaw is 0.2 m/s at the rim (track 0.4 m), a third of
      # the 0.6 m/s of the pivot action's turns.
      max_speed: 1.0              # [m/s]
      max_yaw_rate: 1.0           # [rad/s]
      # Ramp limit at the rim, speeding up and slowing down: 1 m/s^2 takes 50 kg to 1 m/s
      # in 1 s with (m a + T_L / r_w) v = (50 + 34.5 N) 1 m/s = 85 W of the 150 W motor,
      # under a third of the traction limit (3.6 m/s^2 in drive, 4.3 in pivot with the
      # yaw inertia; scvt_core.planning.traction_acceleration_limit). The ramp takes the
      # smaller of max_acceleration and traction_fraction of that limit (the mission
      # default 0.9), so a change of mosts.yaml cannot make a ramp slip.
      max_acceleration: 1.0       # [m/s^2]
      traction_fraction: 0.9      # [-]
      # Jerk limit: the acceleration builds up over max_acceleration / max_jerk = 0.2 s,
      # twice 1/omega_n of the shift loop (10 rad/s): a reference it follows to the end of
      # a stop (a step of acceleration overshoots it by ~0.2 deg of variator and turns the
      # wheels backwards at the end of a stop). A stop from 1 m/s takes 1.2 s.
      max_jerk: 5.0               # [m/s^3]
      # No cmd_vel for this long (by its arrival, not a TwistStamped's stamp): ramp to a
      # stop at neutral (Nav2 and teleop_twist publish at 10-20 Hz, so 0.5 s is several
      # lost messages, not a slow sender).
      command_timeout: 0.5        # [s]
      # |v| / max_speed and |w| / max_yaw_rate both below deadband: a zero command
      # (2 cm/s, 0.02 rad/s: a joystick's rest noise).
      deadband: 0.02              # [-]
      # The mode change rule: the other component's normalised magnitude must exceed the
      # followed one's by mode_margin for mode_hold without a break (a noisy stick does
      # not toggle the switch; angular.z below 0.1 rad/s alone stays in DRIVE).
      mode_margin: 0.1            # [-]
      mode_hold: 0.3              # [s]
      # Wheel-rotation feedback on the ramped reference: the shift loop tracks a steady
      # variator angle a few hundredths of a degree off (3 % of 0.5 m/s here, more of a
      # slow turn), so the wheels are made to turn what the ramp integrates: sent speed =
      # ramp + position_gain (reference - measured rotation), the correction at most
      # max_correction of the top wheel speed (3.4 rad/s of wheel in drive, 0.7 in pivot),
      # the lag at most max_lag: 22 cm at the rim, what the shift loop's HOLDs on late
      # states lose on a loaded machine (2.5 rad measured from 0.5 m/s), and no more (a
      # blocked wheel does not wind it up).
      # At the end of a motion the residual is closed to position_tolerance (1.5 mm at the
      # rim, 0.4 deg of heading) or for closing_time, then the wheels rest at neutral:
      # the shift loop follows the ramp 40 ms late here (up to 0.2 s on a loaded
      # machine), so the wheels overrun a stop by v x lag (2-10 cm from 0.5 m/s) and
      # turn back over about a second. A stop for a command that timed out makes nothing
      # up: the sender is gone, the wheels only slow down. The gain is the mission
      # runner's.
      position_gain: 3.0          # [1/s]
      max_correction: 0.25        # [-]
      max_lag: 3.0                # [rad] of wheel
      position_tolerance: 0.02    # [rad] of wheel
      closing_time: 2.0           # [s]
      # A switch the sequencer has not confirmed this long after the request fails
      # (its own stop_timeout 3 s + switch_timeout 4 s, and margin); the wheels stay at
      # neutral until cmd_vel is released. The motor feed and switch settings
      # (motor_timeout, feed_grace, motor_speed_filter_time, switch_speed, switch_settle,
      # resend_after) are the mission's above.
      switch_timeout: 10.0        # [s]
