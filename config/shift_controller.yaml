# shift_controller node parameters (physical parameters come from config/mosts.yaml:
#   shift_controller --ros-args --params-file config/mosts.yaml \
#                    --params-file config/shift_controller.yaml)
shift_controller:
  ros__parameters:
    rate: 1000.0                  # control loop rate [Hz] (steady-clock timer)
    # 'timer': a step every 1/rate on its own timer (the state used is 0-1 period old:
    # the phase between the plant's loop and this one). 'state': a step as each
    # scvt/state arrives (one executor callback per state, ~0.1 ms of CPU; a timer at
    # rate/10 steps when states stop, so a stale feed still gets HOLD). 'state' suits a
    # plant or driver that publishes each sample when due (the realtime bench profile);
    # with the plant's default 5-step bursts it would step five times per burst.
    trigger: timer
    # Gains of e'' + k2 e' + k1 e = 0 (eq. 27-28). Table 1 case A (the paper's choice):
    # k1 = 100, k2 = 20 (omega_n = 10 rad/s, zeta = 1). Case B: k1 = 50, k2 = 14.142.
    # Changeable at run time; unstable (k1 <= 0 or k2 <= 0) or too fast for the loop
    # (closed-loop pole |s| * period > 0.2) sets are refused with a reason.
    k1: 100.0                     # [1/s^2]
    k2: 20.0                      # [1/s]
    # HOLD (the safe action) when the newest scvt/state sample is older than this [s]:
    # by its stamp (a feed that arrives late is as stale as one that stops)
    state_timeout: 0.05
    # HOLD when a MODE_TRACK reference is older than this [s] (REGULATE never stales)
    reference_timeout: 0.1
    # HOLD when the force inputs (motor/state for the estimate) are older than this [s]
    force_timeout: 0.05
    # 'estimate': F_i, F_o from the ForceEstimator (same on sim and hardware);
    # 'state': ScvtState.input_force/output_force when finite, else the estimate.
    # 'state' is the default: the simulated plant publishes its true contact forces, a
    # hardware interface publishes NaN and the controller falls back to the estimate.
    force_source: state
    # F_s is held for one period: predict state and reference T/2 ahead. At 1 kHz this
    # cuts the paper-test tracking residual from ~1e-3 rad to ~2e-5 rad.
    delay_compensation: true
    angle_margin: 0.0             # keep the reference inside the variator range [rad]
    estimator:
      # 'kinematic' (default): |F| from the measurements, direction from the measured
      # variator angle -- while the contacts stick the forces obey eq. 2, F_o/F_i = cot(theta),
      # so phi = theta. 'measured': F_i and F_o from independent signals; their small
      # angle error, delayed across processes, is amplified ~12 N/rad by the linearizing
      # term and made the hardware-in-the-loop run diverge.
      method: kinematic
      accel_filter_tau: 0.005     # speed-derivative low-pass [s]
      motor_friction: true        # subtract motor.friction_torque (false: ideal plant)
      load_model: paper           # 'paper' (2.5215 Nm) or 'rolling'
    diagnostics_period: 1.0       # [s]
    log_throttle: 1.0             # [s] between repeated warnings
