# mosts_driver/driver: node-specific parameters (the physical ones come from
# config/mosts.yaml: vehicle.wheel_radius, vehicle.track_width, vehicle.wheel_gear_ratio,
# scvt.input_contact_radius, scvt.output_contact_radius, scvt.shifting_force_max ...).
#   driver --ros-args --params-file config/mosts.yaml --params-file config/driver.yaml
# The graph contract (scvt_core.interfaces) gives the defaults of slow_rate (SLOW_RATE),
# base_frame_id and odom_frame_id; they are not repeated here.
# The MCU emulator (mosts_sim/mcu_emulator) reads the calibration table below too, so
# both ends of the emulated link share one table.
driver:
  ros__parameters:
    port: /tmp/mosts_mcu              # serial device (udev symlink on the robot)
    # 921600 baud carries the 1 kHz telemetry (39 wire bytes/frame = 390 kbit/s) with
    # 2.4x headroom for acks and hellos; ignored by a pty. chosen
    baudrate: 921600
    # configure + activate at start, and again after a failure (missing, busy or
    # unreadable port, protocol version mismatch) with a backoff from the min doubling
    # to the max: a driver started before its robot connects when the robot appears
    autostart: false
    autostart_retry_min: 0.5          # [s]
    autostart_retry_max: 5.0          # [s]
    # opening a port can reset the MCU for a few s: waiting longer than this for its
    # hello is reported as an error (diagnostics ERROR); the link keeps asking [s]
    hello_timeout: 5.0
    stale_periods: 3.0                # telemetry stale after this many periods
    # Floor of the stale timeout [s]. 3 periods of 1 kHz telemetry = 3 ms is below the
    # driver's own 4 ms I/O tick (CONTROL_RATE) and below what a loaded, non-real-time
    # host and USB CDC bursts deliver; each flap would latch the command side to HOLD.
    # 20 ms = 5 ticks. chosen
    # (0 = exactly stale_periods periods)
    min_stale_timeout: 0.02
    # a ROS command older than this -> HOLD / OFF [s]: the contract's watchdogs
    # (scvt_core.interfaces.SHIFT_COMMAND_TIMEOUT, PIVOT_COMMAND_TIMEOUT)
    command_timeout: 0.025
    pivot_command_timeout: 0.2
    ack_timeout: 0.5                  # the safe command's ACKs are due within this [s]
    reconnect_backoff_min: 0.05       # [s]
    reconnect_backoff_max: 1.0        # [s]
    # Speeds of the three encoders and the variator angle: an alpha-beta filter on each
    # position at the 1 kHz telemetry rate. 30 Hz, damping 0.707: 7 ms of lag under
    # acceleration (the shift loop's poles are at 10 rad/s = 1.6 Hz) and a one-count
    # toggle of the variator sensor moves theta_dot by at most 0.035 rad/s, against
    # 0.077 rad/s of a count difference over 5 ms (bench/bench_velocity.py). chosen
    velocity_bandwidth: 30.0          # [Hz]
    velocity_damping: 0.707           # [-]
    # Kinematic slip: |omega_out - (r_i/r_o) tan(theta) omega_in| above
    # slip_speed_tolerance + slip_relative_tolerance * |expected|. chosen: 1 rad/s is
    # about 70 times the filtered encoder-speed noise at speed; 10 % covers contact creep.
    slip_speed_tolerance: 1.0         # [rad/s]
    slip_relative_tolerance: 0.1      # [-]
    publish_tf: true                  # odom -> base_link on /tf
    calibration:
      # 1000-line quadrature encoders (x4) on the input and both output shafts. chosen
      input_counts_per_rev: 4000.0
      output_counts_per_rev: 4000.0
      input_sign: 1.0                 # +1/-1: counting direction -> REP-103 / + forward
      left_sign: 1.0
      right_sign: 1.0
      # 14-bit absolute magnetic angle sensor on the actuator shaft, zero at neutral. chosen
      variator_radians_per_count: 3.8349519697141029e-04   # 2 pi / 16384
      variator_zero_count: 0.0
      # 16-bit ADCs. Armature voltage through a +-20 V divider at mid-scale. chosen
      motor_voltage_gain: 6.103515625e-04        # 20 V / 32768 [V/code]
      motor_voltage_offset: 32768.0
      # Hall current sensor +-120 A (stall current 12 V / 0.1174 ohm = 102 A). chosen
      motor_current_gain: 3.662109375e-03        # 120 A / 32768 [A/code]
      motor_current_offset: 32768.0
      # Pivot-switch motor shunt 0..5 A (stall 3 A, limit 1.5 A). chosen
      pivot_current_gain: 7.629510948348211e-05  # 5 A / 65535 [A/code]
      pivot_current_offset: 0.0
