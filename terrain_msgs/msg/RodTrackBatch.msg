# A batch of camera samples of the ball on top of the rod (high-speed camera).

builtin_interfaces/Time stamp     # camera time of the first sample
string plan_id                    # plan being executed (empty: none)
float64[] time                    # [s] since the start of motion
float64[] rod_height              # [m] height of the ball above its rest height
