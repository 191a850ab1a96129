# An open-loop jump plan: the actuator command z_d(t) with everything execution
# and analysis need, including the model's prediction and the parameter set
# that produced it (so a bag of the jump can reproduce the plan).

string id                         # unique plan id (terrain, parameters, target, nodes; plus a time stamp)
builtin_interfaces/Time stamp     # when the plan was made
string terrain                    # terrain profile name the plan was made for
float64 target_apex_height        # [m] requested rise of the rod at the CoM apex
float64 predicted_apex_height     # [m] rise of the rod at the CoM apex predicted by the model

# Command samples at the collocation nodes (phases concatenated; times strictly increasing).
float64[] time                    # [s] since the start of motion
float64[] z_d                     # [m] commanded actuator extension z_m - z_r
float64[] zdot_d                  # [m/s] its time derivative (for cubic Hermite / PVT segments)

# Phases of the schedule, e.g. ["stance", "flight"] or ["hold", "penetration", "flight"].
string[] phase_names
uint32[] phase_start_index        # index into time[] of each phase's first node
float64 liftoff_time              # [s] predicted takeoff (start of flight)
float64 apex_time                 # [s] predicted CoM apex (last collocation node)

# Predicted states at the nodes (same length as time[]).
float64[] z_m                     # [m] motor block position (0 = its rest position)
float64[] z_r                     # [m] rod position (0 = its rest position)
float64[] z_f                     # [m] foot position (0 = grain surface / rigid ground)
float64[] zdot_m                  # [m/s]
float64[] zdot_r                  # [m/s]
float64[] zdot_f                  # [m/s]
float64[] motor_force             # [N] F_m of eq 6
float64[] ground_force            # [N] force of the terrain on the foot

# Solver statistics.
string solver_status              # IPOPT's return status, e.g. "Solve_Succeeded"
uint32 iterations                 # IPOPT iterations
float64 solve_time                # [s] wall-clock time of the solve
float64 constraint_violation      # [-] largest constraint violation at the solution (SI units)
float64 objective                 # [m^2/s] integral of squared actuator velocity (eq 14)
string warm_start_from            # id of the cached plan it was warm-started from (empty: cold start)

# The whole jump: the command after the apex, through the landing to rest (samples
# strictly after apex_time; empty: the command holds its apex value), and its prediction.
float64[] landing_time            # [s] since the start of motion
float64[] landing_z_d             # [m] commanded actuator extension
float64[] landing_zdot_d          # [m/s] its time derivative
float64 landing_touchdown_time    # [s] first touchdown after the apex (0: none predicted)
uint32 landing_touchdowns         # touchdowns after the apex until rest (1: no bounce)
float64 landing_peak_motor_force  # [N] peak |F_m| from touchdown to rest (no current limit)
float64 landing_peak_ground_force # [N] peak ground force after the impact
float64 rest_time                 # [s] at rest from then on (0: not planned to rest)
float64 settled_stroke            # [m] z_m - z_r at rest
float64 settled_rod_height        # [m] z_r at rest (0 = its rest height at the start)
float64 settled_foot_height       # [m] z_f at rest (below 0: sunk into grains)

string parameters_yaml            # robot, drive and terrain parameters used, as YAML
