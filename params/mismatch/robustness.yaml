# Model mismatch of the robustness study (issue "experiments", item 3): how far the
# world a plan is executed in may differ from the model it was planned with.
# Keys: group.field of terrain_jump/params.py (or the paper's symbols, e.g. terrain.b);
# values: a fixed factor or {uniform: [lo, hi]}, {normal: [mean, std]},
# {lognormal: [mu, sigma]}, {choice: [...]}. See terrain_jump/simulation/mismatch.py.
terrain.b: {uniform: [0.8, 1.2]}                        # drag factor +/- 20 %
drive.position_gain_per_s: {uniform: [0.9, 1.1]}        # drive gains +/- 10 %
drive.velocity_gain_a_s_per_m: {uniform: [0.9, 1.1]}
drive.velocity_integral_gain_a_per_m: {uniform: [0.9, 1.1]}
camera_noise_m: 0.5 mm                                  # std of the apex measurement
seed: 0
