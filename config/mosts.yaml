# MOSTS physical parameters: the ONE place for every physical constant of the robot.
#
# ROS 2 parameter-file form with the wildcard node name, so every node of the graph
# can take it with `--ros-args --params-file config/mosts.yaml`; the pure-Python cores
# read the same file with scvt_control.params.load_parameters().
#
# Source of each value: "paper" = Kim, Park & Park, IJRR 21(5-6) 2002 (Table 2, §2-5);
# "chosen" = the paper omits it; the reasoning is given beside it. SI units, radians.
/**:
  ros__parameters:
    scvt:
      sphere_radius: 0.030            # R [m], paper (prototype R = 30 mm)
      # Solid steel sphere (rho = 7850 kg/m^3): m = rho 4/3 pi R^3 = 0.888 kg,
      # I_s = 2/5 m R^2 = 3.20e-4 kg m^2. chosen (material of a friction drive)
      sphere_inertia: 3.20e-4         # I_s [kg m^2]
      # Variator: a steel roller of radius 20 mm, 6 mm wide (m = 7850 pi 0.02^2 0.006
      # = 0.059 kg, I = 1/2 m r^2 = 1.18e-5) with its shaft, bearings and yoke: m = 0.12 kg,
      # I_v = 1.2e-5 kg m^2. chosen. Check against the paper: with these values
      # a12/a22 = 0.40, so the shifting effort of the paper's tracking test (F_i = F_o = 1 N,
      # theta_d = pi/3 sin(pi t/2 + phi)) swings between about -0.15 and +0.56 N, the
      # range of Fig. 10(b) (-0.2 .. 0.6 N). (The earlier 0.05 kg / 2.5e-6 gave a12/a22 =
      # 0.12 and a peak of 0.17 N, a third of the figure.) Open-loop saddle at F_i = F_o
      # = 1 N: eigenvalues +-11.9 1/s.
      variator_mass: 0.12             # m [kg]
      variator_inertia: 1.2e-5        # I_v [kg m^2]
      # Shifting-actuator shaft and connecting rod, a 6 mm steel shaft with a small
      # crank: I_a ~ 1e-6 kg m^2. chosen
      actuator_inertia: 1.0e-6        # I_a [kg m^2]
      # Eccentric distance between actuator shaft and variator centres (the crank
      # the shifting force acts on; also used as the variator's rolling radius in
      # R omega = eps omega_v, eqs. 6-7). chosen
      eccentric_distance: 0.010       # eps [m]
      # Disc contact radii r_i, r_o: the paper's traction example uses r = 0.02 m with
      # mu_s = 0.1 and N = 981 N (T_max = 1.962 Nm). chosen equal -> ratio = tan(theta)
      input_contact_radius: 0.020     # r_i [m]
      output_contact_radius: 0.020    # r_o [m]
      normal_force: 981.0             # N (= P of the Hertz contact) [N], paper example
      # Traction: a contact slips when it carries more than T_max = r mu_s N (the paper's
      # example, 1.962 Nm); a slipping contact transmits the kinetic friction of a dry
      # steel contact with a Stribeck transition of the order of cm/s. chosen
      mu_static: 0.10                 # mu_s [-], paper example
      slip_mu_kinetic: 0.035          # [-], chosen
      slip_stribeck_velocity: 0.01    # [m/s], chosen
      # The spin-moment law (eq. 4 integrated over the Hertz patch, polar form), fitted to
      # the paper's two figures for it: Fig. 8 (six contacts at 3000 rpm: 0.076 Nm at
      # theta = 0, 0.072 Nm mean, falling with theta, the input discs flat) and the measured
      # run (1294.92 - 727.86 = 567 J above the simulation over the 22 s mission: 2.15 A
      # at 12 V on average, the spin loss at ~7000 rpm). Gives 0.077 / 0.071 Nm and
      # 25.8 W at 7000 rpm (docs/fidelity.md). A mu_s of 0.1 at a contact at rest cannot
      # give Fig. 8, and with a kinetic mu of about 0.034 (Fig. 8 alone) the loss at the
      # mission's speed is twice the measured excess: "higher input speed means lower
      # spin loss" (paper) needs the Stribeck fall between 3000 and 7000 rpm. calibrated
      spin_mu_static: 0.0466          # [-]
      mu_kinetic: 0.010               # [-]
      stribeck_velocity: 0.29         # V_str [m/s]
      youngs_modulus: 2.06e+11        # E [Pa], steel (paper: c = 0.59 mm at 30 mm)
      # Mechanical range of the variator. The paper's tracking test swings +-60 deg;
      # tan(theta) grows without bound towards 90 deg. chosen +-65 deg.
      variator_angle_min: -1.1345     # [rad]
      variator_angle_max: 1.1345      # [rad]
      # Shifting-actuator force limit: the paper's Fig. 10(b) peaks near 0.6 N; 5 N is
      # a small linear actuator's continuous force. chosen
      shifting_force_max: 5.0         # |F_s| [N]
      # Variator rate limit (actuator speed). chosen
      variator_rate_max: 6.0          # |theta_dot| [rad/s]
    motor:
      # Drive motor, Table 2 (paper): 12 V, 150 W
      torque_constant: 0.0164         # K_t [Nm/A], paper
      back_emf_constant: 0.0164       # K_b [V s/rad], paper
      armature_resistance: 0.1174     # R_a [ohm], paper
      # Armature inductance: not given; a 150 W brushed 12 V motor has ~0.05-0.2 mH.
      # 0.1 mH gives L/R = 0.85 ms, resolved by the 1 ms RK4 step. chosen
      armature_inductance: 1.0e-4     # L_a [H]
      rated_voltage: 12.0             # [V], paper
      # Equivalent inertia at the motor shaft, paper §5.3 (0.01 kg m^2)
      equivalent_inertia: 0.01        # J_eq [kg m^2], paper
      # Bearing/brush friction at the motor / S-CVT input shaft, applied by the plant only
      # with losses on (PlantOptions.bearing_friction). The measured run's excess over the
      # simulation (567 J, 2.15 A on average) is given to the spin loss (scvt.mu_kinetic
      # and its neighbours are fitted to it and to Fig. 8): no separate friction is left
      # to explain. Kept as a term; 0 by default. chosen
      friction_torque: 0.0            # [Nm]
      # Rotor inertia of each 150 W motor of the differential-drive baseline (the paper
      # gives none; a 150 W, 40 mm brushed motor, e.g. maxon RE 40: 142 g cm^2). The
      # MOSTS motor uses equivalent_inertia (motor + S-CVT input side). chosen
      rotor_inertia: 1.42e-5          # [kg m^2]
    vehicle:
      mass: 50.0                      # [kg], paper target (vehicle + payload)
      # Wheel radius: not given (the body radius is 260 mm). With it the load work of the
      # mission is 2.5215 Nm x the wheel rotation (20 m / r_w and the pivots) and the
      # differential drive moves for the time the switch reading leaves it: the two
      # unknowns are pinned by Table 3's two figures. 0.073 m (146 mm wheels inside the
      # 520 mm body) with one 2 s switch period per pivot (pivot.switch_time) gives
      # 731 J for MOSTS (counted back to its starting motor speed) and 1391 J for the
      # differential drive, against 727.86 J and 1389.61 J, and the runs of
      # config/missions/paper.yaml then peak at 293 rpm at the wheel, as Fig. 13b's
      # ~300 rpm (docs/fidelity.md). calibrated
      wheel_radius: 0.073             # [m]
      # Track width: the wheels sit inside the 260 mm-radius body. chosen
      track_width: 0.40               # [m]
      # Reduction between each S-CVT output shaft and its wheel: not given. 4:1 puts
      # the mission's variator angle at a few degrees (Fig. 14: about -2..8 deg). chosen
      wheel_gear_ratio: 4.0           # output-shaft speed / wheel speed [-]
      # Load torque at the wheels, paper §5.3 (2.5215 Nm, total of both wheels,
      # opposing motion)
      load_torque: 2.5215             # [Nm]
      # Rolling resistance coefficient (used when load_torque_model = rolling). chosen
      rolling_resistance: 0.015       # [-]
      road_grade: 0.0                 # [rad]; the paper's climb target is 10 deg = 0.1745
      gravity: 9.81                   # [m/s^2]
      # Yaw inertia about the centre: 50 kg as a uniform disc of the body radius 0.26 m,
      # 1/2 m R^2 = 1.69 kg m^2 (sets the wheel-side inertia in a pivot). chosen
      yaw_inertia: 1.69               # [kg m^2]
    pivot:
      # Pivot switch: an uncontrolled motor swinging the internal gear, turned off at a
      # preset current limit (paper §5.1). "During the pivot motion, there is an
      # auxiliary 2 s period for actuating the pivot switch" (§5.3): read as one 2 s
      # period per pivot, i.e. a 1 s swing to pivot and a 1 s swing back (two 2 s
      # swings per pivot give the differential drive 4 s less to move and 1180 J against
      # the paper's 1389.61 J; docs/fidelity.md).
      switch_time: 1.0                # swing end stop to end stop [s], paper (read)
      running_current: 0.6            # switch-motor current while swinging [A], chosen
      stall_current: 3.0              # current against the end stop [A], chosen
      current_limit: 1.5              # preset current limit (end-stop detection) [A], chosen
