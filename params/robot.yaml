# The testbed hopper of the paper (section IV-A) and its Copley Accelnet drive.
# SI units, named in every key; a value may also be a quantity string of the
# same dimension ("27.5 mm"). Keys marked LAB-IDENTIFIED are not in the paper:
# they are plausible defaults chosen so the paper's target ranges are reachable
# (see README "Model parameters"); identify them on your rig and edit here.

robot:
  motor_mass_kg: 0.948            # m_m: linear actuator + air-bearing carriage
  rod_mass_kg: 0.165              # m_r: the actuator's thrust rod
  foot_mass_kg: 0.044             # m_f: 7.6 cm disc foot
  spring_stiffness_n_per_m: 2730.0  # k_s: coil spring leg
  spring_damping_n_s_per_m: 3.0   # c_s [N*s/m]  LAB-IDENTIFIED default (2.7 % damping ratio of the body-on-spring mode)
  spring_rest_length_m: 0.060     # l0 [m]  LAB-IDENTIFIED default (rest length at zero force)
  foot_radius_m: 0.038            # R: half the 7.6 cm foot diameter
  gravity_m_per_s2: 9.81          # g

drive:
  # Cascaded loop of eqs 5-6 in SI form (convert drive units with the encoder
  # resolution): v_err = G (P_P (z_d - (z_m - z_r)) + V_ff zdot_d) - (zdot_m - zdot_r),
  # F_m = K_m (V_P v_err + V_I int v_err + A_ff zddot_d).
  force_constant_n_per_a: 3.81    # K_m (paper, section II-A)
  peak_current_a: 12.07           # I_peak: 46 N / K_m (drive register r0x21)
  position_gain_per_s: 300.0      # P_P [1/s]  LAB-IDENTIFIED default (Copley Pp, r0x30)
  velocity_feedforward: 0.0       # V_ff [-]   LAB-IDENTIFIED default (Copley Vff, r0x33)
  acceleration_feedforward_a_s2_per_m: 0.0  # A_ff [A*s^2/m]: 0 as in the paper (r0x34)
  gain_multiplier: 1.0            # G [-]: position-loop output multiplier, 1 as in the paper (r0xe3)
  velocity_gain_a_s_per_m: 60.0   # V_P [A*s/m] LAB-IDENTIFIED default (Copley Vp, r0x27)
  velocity_integral_gain_a_per_m: 1500.0  # V_I [A/m] LAB-IDENTIFIED default (Copley Vi, r0x28)
  servo_rate_hz: 3000.0           # position/velocity loop rate of a classic Accelnet

limits:
  # Task limits of the paper's footnote 3.
  max_motor_force_n: 46.0         # |F_m| <= 46 N
  max_actuator_stroke_m: 0.0275   # |z_m - z_r| <= 27.5 mm
  min_rod_foot_distance_m: 0.0325 # z_r - z_f >= 32.5 mm
