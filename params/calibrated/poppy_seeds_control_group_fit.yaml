# The paper's control group, fitted (README "Calibration against the paper's
# table"; bench/calibrate_paper.py): poppy_seeds with the grains' static stiffness
# k_sh (eq 9), the cone term's sigma (eq 10) and the drag factor b (eq 11) scaled to
# the best least-squares fit of the paper's rigid plans executed on seeds
# (60 -> 40 mm, 90 -> 23 mm), within the study's bounds. It does NOT reproduce them:
# the rigid 60 and 90 mm plans reach 20.8 and 37.1 mm on this profile (residuals
# -19 and +14 mm; the drive gain multiplier of the fit, 1.2, changes that by
# under 0.1 mm and is not a terrain parameter), and the paper's inversion does not
# appear. Shipped so the result can be used and checked, not as a better model: the
# paper's values (terrains/poppy_seeds.yaml) stay the default. To plan on it, copy
# it into params/terrains/ (the planner's terrains are the files there).
terrain:
  name: poppy_seeds_control_group_fit
  model: added_mass
  description: Poppy seeds with k_sh, sigma and b fitted to the paper's control group (a poor fit; see the header).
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
    penetration_stiffness_n_per_m: 5120.0  # k_sh [N/m]: 3.2 x the paper's 1600
    drag_factor: 4.3                     # b [-]: 0.25 x the paper's 17.2 (the bound)
    resistive_stress_n_per_m3: 3.0e+4   # sigma_rft [N/m^3]: 0.25 x the paper's 1.2e5 (the bound)
