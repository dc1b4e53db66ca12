# Applied (actual) roll actuator angle after its first-order dynamics, rate and travel limits,
# quantisation and noise (fgs_nodes.core.roll): the image roll the plant takes off the science field
# (derotator) or the whole boresight (roll stage), as Estimate.roll_rad's unit (image roll on the focal
# plane, positive from +x towards +y).
#
# header.stamp    time at which this angle applies: t_step = step * dt_s (lockstep); realtime:
#                 the wall clock t0 + step * dt_s
# header.frame_id "roll_actuator"
std_msgs/Header header
uint64 step                     # [-] step index k from which this angle applies
float64 roll_rad                # [rad] applied image roll r_k (quantised, noise included)
float64 position_rad            # [rad] the actuator's continuous state (before quantisation and noise)
float64 rate_rad_per_s          # [rad/s] (r_k - r_(k-1)) / dt_s, the applied angle's rate over the step before
