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
      mu_static: 0.10                 # mu_s [-], paper example
      spin_mu_static: 0.10            # static friction of the spin law (eq. 4 at rest) [-]
      # Kinetic friction at the spinning contact patches. Chosen to reproduce the paper's
      # Fig. 8 (total spin moment ~0.076 Nm max / 0.072 Nm mean over the six contacts at
      # 3000 rpm): mu_k = 0.035 gives a mean of 0.074 Nm, and ~4.3 A of spin-loss current
      # at 7000 rpm, matching the ~4 A the paper measured at start (Fig. 16b). With
      # mu_k = 0.08 (plain dry steel) the total is ~0.16 Nm, twice the paper's. calibrated
      mu_kinetic: 0.035               # mu_k [-]
      # Critical Stribeck velocity of dry steel contacts: of the order of mm/s to cm/s. chosen
      stribeck_velocity: 0.01         # V_str [m/s]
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
      # with losses on (PlantOptions.bearing_friction). The paper's measured run draws
      # ~4 A at start (K_t * 4 A = 0.066 Nm); the spin loss of the six contacts at the
      # level of Fig. 8 (mean 0.072 Nm at 3000 rpm, i.e. scvt.mu_kinetic ~ 0.035) alone
      # is 0.070 Nm = 4.3 A at the input at 7000 rpm and theta = 0, so no separate
      # friction is left to explain. Kept as a term; 0 by default. chosen
      friction_torque: 0.0            # [Nm]
      # Rotor inertia of each 150 W motor of the differential-drive baseline (the paper
      # gives none; a 150 W, 40 mm brushed motor, e.g. maxon RE 40: 142 g cm^2). The
      # MOSTS motor uses equivalent_inertia (motor + S-CVT input side). chosen
      rotor_inertia: 1.42e-5          # [kg m^2]
    vehicle:
      mass: 50.0                      # [kg], paper target (vehicle + payload)
      # Wheel radius: not given; the body radius is 260 mm. 80 mm wheels put the
      # paper's wheel-speed peak (Fig. 13b) near 2 m/s. chosen
      wheel_radius: 0.080             # [m]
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
      # preset current limit; auxiliary period about 2 s (paper §5.1, §5.3).
      switch_time: 2.0                # swing time end stop to end stop [s], paper
      running_current: 0.6            # switch-motor current while swinging [A], chosen
      stall_current: 3.0              # current against the end stop [A], chosen
      current_limit: 1.5              # preset current limit (end-stop detection) [A], chosen
