# The apex of one jump, as observed by the camera tracking the ball on the rod.

builtin_interfaces/Time stamp     # when the apex was observed (camera clock)
string plan_id                    # the plan that was executed (empty: unknown)
float64 apex_height               # [m] rise of the rod above its rest height at apex
float64 apex_time                 # [s] since the start of motion
float64 target_apex_height        # [m] what the plan asked for (0: unknown)
float64 fit_rms_residual          # [m] RMS residual of the parabola fitted around the apex
uint32 samples_used               # camera samples used in the fit
