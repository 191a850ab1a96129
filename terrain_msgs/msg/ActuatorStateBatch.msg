# A batch of actuator samples taken at the amplifier's rate, so state can be
# recorded at kHz rates without one DDS message per sample. All arrays have the
# same length.

builtin_interfaces/Time stamp     # host time of the first sample
string plan_id                    # plan being executed (empty: none)
float64[] time                    # [s] since the start of motion
float64[] z_d                     # [m] commanded actuator extension
float64[] actuator_position       # [m] measured actuator extension z_m - z_r
float64[] actuator_velocity       # [m/s] measured zdot_m - zdot_r
float64[] motor_current           # [A] commanded current (F_m / K_m)
