# plant node parameters (mosts_sim). The physical parameters come from mosts.yaml:
#   plant --ros-args --params-file mosts.yaml --params-file plant.yaml
# The section is /**/plant, so the file also applies with the graph in a namespace.
/**/plant:
  ros__parameters:
    step: 0.001                  # RK4 step [s] (the paper's integrator; L/R = 0.85 ms)
    real_time_factor: 1.0        # sim seconds per wall second; > 1 faster, < 1 slower
    # wall period of the integration timer [s]: scvt/state and motor/state go out once
    # per tick, at the shift loop's 250 Hz (scvt_core.interfaces.CONTROL_RATE)
    tick_period: 0.004
    # cap per tick: a starved process slows the simulation down (falls behind real time,
    # see /diagnostics) instead of integrating a long batch on one stale shift command
    max_steps_per_tick: 20
    # A controller that falls behind makes the simulation wait: the plant integrates no
    # further than the state its newest shift command answers plus max_command_lag.
    # 8 ms = 2 ticks: the batch model keeps the paper mission with a command delay up to
    # 6 ms at 250 Hz and loses it at 8 ms (docs/architecture.md), so a late controller
    # slows the simulated world rather than running its open loop on an old force. A
    # controller silent for command_wait_limit (wall) is gone: the plant runs on and its
    # watchdog holds. chosen
    max_command_lag: 0.008       # [s, sim]
    command_wait_limit: 0.1      # [s, wall]
    publish_clock: false         # true: /clock = sim time, stamps in sim time (use_sim_time)
    diagnostics_period: 1.0      # [s]
    losses: false                # false = the paper's ideal simulation
    spin_loss: true              # with losses: spin loss at the six contacts
    bearing_friction: true       # with losses: motor.friction_torque
    traction_limit: true         # contacts slip above T_max = r mu_s N
    spin_form: polar             # 'polar' (exact) or 'axis' (paper's per-axis form)
    load_model: paper            # 'paper' (2.5215 Nm at the wheels) or 'rolling'
    # 'paper': F_i, F_o as the paper's given forces, so the open loop is the saddle of
    # eq. 14 the shift controller exists for; 'contact': the forces the contacts carry
    # (docs/fidelity.md compares them)
    force_model: paper
    voltage: -1.0                # armature voltage [V]; < 0: motor.rated_voltage (12 V)
    # the hardware watchdogs of the contract (scvt_core.interfaces: 6 control periods for
    # the shift, whose open loop runs off in tens of ms; 4 command periods for the switch)
    command_timeout: 0.025       # shift-command watchdog -> HOLD [s]
    pivot_command_timeout: 0.2   # pivot motor off without commands [s]
    initial_variator_angle: 0.0  # [rad]
    initial_motor_speed: -1.0    # [rad/s]; < 0: running at its no-load speed (paper)
    current_noise: 0.0           # sensor noise std devs (seeded), off by default
    voltage_noise: 0.0
    angle_noise: 0.0
    pivot_current_noise: 0.0
    seed: 0
    base_frame_id: base_link
    odom_frame_id: odom
    publish_tf: true             # odom -> base_link on /tf
