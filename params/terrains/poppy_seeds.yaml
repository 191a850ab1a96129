# Loosely packed 1 mm poppy seeds, the paper's granular medium (sections II-B, IV-A).
# Added-mass model, eqs 7-11. RFT-style parameters scale across granular
# materials (paper section VI): a new substrate is a copy of this file with
# its own values.
terrain:
  name: poppy_seeds
  model: added_mass
  description: Loose-packed poppy seeds (volume fraction 0.57), added-mass granular model.
  # Planner phases (one-way terrain): the grains hold the sunk foot still while the
  # load stays between 0 and the static granular force (a pull is possible), then
  # the thrust ploughs the foot down, the grains hold it again while the spring
  # unloads, and the robot takes off. See README "Phase schedules".
  phase_schedule: [hold, penetration, hold, flight]
  added_mass:
    recruitment_rate: 2.0                # mu [-]
    shear_band_angle_deg: 60.0           # theta [deg]
    volume_fraction: 0.57                # phi [-] (very loose packing)
    grain_density_kg_per_m3: 1000.0      # rho [kg/m^3] of poppy seeds
    surrounding_mass_factor: 2.7         # c_g [-]
    penetration_stiffness_n_per_m: 1600.0  # k_sh [N/m]
    drag_factor: 17.2                    # b [-]: the one parameter the paper tuned empirically
    resistive_stress_n_per_m3: 1.2e+5   # sigma_rft [N/m^3] (0.12e6)
