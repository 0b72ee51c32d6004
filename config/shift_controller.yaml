# shift_controller node parameters. The physical parameters come from mosts.yaml:
#   shift_controller --ros-args --params-file mosts.yaml --params-file shift_controller.yaml
/**/shift_controller:
  ros__parameters:
    # The loop steps once per scvt/state, so its rate is the hardware interface's state
    # rate (scvt_core.interfaces.CONTROL_RATE, 250 Hz, chosen from the loop's dynamics:
    # docs/architecture.md). `rate` is what the controller expects: the watchdog steps
    # after two periods without a state, and the delay compensation uses it.
    rate: 250.0                   # [Hz]
    # Gains of e'' + k2 e' + k1 e = 0 (eq. 27-28). Table 1 case A (the paper's choice):
    # k1 = 100, k2 = 20 (omega_n = 10 rad/s, zeta = 1). Case B: k1 = 50, k2 = 14.142.
    # Changeable at run time; unstable (k1 <= 0 or k2 <= 0) or too fast for the loop
    # (closed-loop pole |s| * period > 0.2) sets are refused with a reason.
    k1: 100.0                     # [1/s^2]
    k2: 20.0                      # [1/s]
    # Integral term of the demand, nu = theta_dd_d - k1 e - k2 e' - ki int(e): eq. 23's
    # feed-forward is exact only with exact forces, and the open loop's gain on a force
    # error is large (1 mN of F_i leaves ~0.2 mrad with the PD alone; a recharging
    # flywheel's falling F_i left 0.5-2 mrad, so the wheels crept at 0.4-1.5 rad/s where
    # the plan stops them). ki = 100 adds a pole at -1.3 1/s (s^3 + 20 s^2 + 100 s + 100:
    # -12.8, -5.9, -1.3). Batch, paper mission: 24.58 -> 23.45 s, tracking peak 0.30 ->
    # 0.21 deg, pose 6.3 -> 4.7 cm. 0: the paper's law. chosen
    integral_gain: 100.0          # [1/s^3]
    # HOLD (the safe action) when the newest scvt/state sample is older than this [s]:
    # by its stamp (a feed that arrives late is as stale as one that stops)
    state_timeout: 0.05
    # HOLD when a MODE_TRACK reference is older than this [s] (REGULATE never stales)
    reference_timeout: 0.1
    # HOLD when the force inputs (motor/state for the estimate) are older than this [s]
    force_timeout: 0.05
    # 'estimate': F_i, F_o from the force estimate (the same on sim and hardware);
    # 'state': ScvtState.input_force/output_force when finite, else the estimate.
    # 'state' is the default: the simulated plant publishes its contact forces, a
    # hardware interface publishes NaN and the controller falls back to the estimate.
    force_source: state
    # The command acts from when the hardware takes it until the next one: predict
    # state and reference over the state's age, the command's way to the hardware and
    # half a period (the paper force model's saddle makes an uncompensated delay cost
    # stability: docs/architecture.md).
    delay_compensation: true
    command_latency: 0.001        # [s] decision -> hardware, measured 0.5-1 ms here
    # Lock the actuator (MODE_HOLD: theta_dot = 0) once the variator is within this of a
    # REGULATE reference at neutral, where the wheels stop; locked while the reference
    # stays there and the angle within twice this. At neutral the wheel speed is the
    # input speed times the angle (~700 rad/s per rad at 7000 rpm), and the loop cancels
    # the saddle (3150 rad/s^2 per rad) with a quantized angle: on the hardware path it
    # holds neutral only to +-4 counts of the 14-bit sensor (+-1.5 mrad), and the wheels
    # creep at 1-5 rad/s while the pivot switch waits for < 1 rad/s (the wheels then
    # "speed up while stopping"). 0.5 mrad is just over one count (0.38 mrad): locked at
    # most 0.7 mrad off, the wheels turn < 0.5 rad/s. 0: never lock. chosen
    neutral_lock: 0.0005          # [rad]
    angle_margin: 0.0             # keep the reference inside the variator range [rad]
    estimator:
      # The estimate must read F_i, F_o as the plant's eq. 3 does:
      # 'given': the paper's forces, the motor's net drive (K_t i - losses)/r_i and the
      # load's reaction, inertia excluded: the plant's force_model 'paper' (the default
      # of the simulated plant and the MCU emulator). On that plant the 'kinematic'
      # estimate (below) loses the paper mission in its first run: it sees the
      # vehicle's inertia as force, and the saddle of eq. 14 runs away (batch model,
      # 250 Hz: 'given' 0.21 deg peak tracking error, 2 cm final pose).
      # 'kinematic': |F| from the measurements with inertia, direction from the
      # measured variator angle (while the contacts stick phi = theta): the plant's
      # force_model 'contact'.
      # 'measured': F_i and F_o from independent signals; their small angle error,
      # delayed across processes, is amplified by the linearizing term.
      method: given
      accel_filter_tau: 0.005     # speed-derivative low-pass [s]
      motor_friction: true        # subtract motor.friction_torque (false: ideal plant)
      # subtract the model's spin loss (eq. 10) in F_i: on for a plant with its losses
      # on (the robot), where the spin loss is most of the motor's torque at rest
      spin_loss: false
      load_model: paper           # 'paper' (2.5215 Nm) or 'rolling'
    status_rate: 50.0             # ~/status [Hz] (and at each change of state)
    diagnostics_period: 1.0       # [s]
    log_throttle: 1.0             # [s] between repeated warnings
