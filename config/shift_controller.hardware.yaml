# shift_controller gains for the hardware path (hardware:=true), taken after
# shift_controller.yaml. The simulated plant keeps the paper's case A (k1 = 100, k2 = 20).
#
# On hardware the feed-forward of eq. 23 cancels the open-loop saddle of eq. 14 with
# measured signals: a 14-bit variator angle (0.38 mrad a count), filtered speeds, a
# state some 3-8 ms old and forces from the motor current. The saddle's stiffness is
# a12 F_o / D = 3150 rad/s^2 per rad at the paper's load (F_o = 31.5 N), so the PD
# term of case A (k1 = 100) keeps the loop stable only while the cancellation is
# right within k1 / 3150 = 3 %, about 0.3 mrad of angle error in the feed-forward. Two
# poles at -20 rad/s (k1 = 400, k2 = 40, zeta = 1; with the integral term
# s^3 + 40 s^2 + 400 s + 100: -22.1, -17.6, -0.26) tolerate 13 %. Measured through the
# driver and the MCU emulator (docs/architecture.md, "Gains on the hardware path").
# chosen
/**/shift_controller:
  ros__parameters:
    k1: 400.0                     # [1/s^2]
    k2: 40.0                      # [1/s]
    # HOLD (the actuator's lock, stable) on a state older than 15 ms instead of 50: the
    # delay compensation covers two periods (8 ms) and the saddle's time constant is
    # 18 ms, so an older state cannot be acted on safely. Beside a busy loop the host
    # delays states by 15-50 ms. chosen
    state_timeout: 0.015          # [s]
