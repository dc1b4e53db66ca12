# Roll controller command at one control step (the roll_actuator node's PI roll controller,
# fgs_nodes.core.roll). Angles are image roll on the focal plane about the boresight, positive from
# +x towards +y (the unit of Estimate.roll_rad, empirical gain included: not the gondola roll).
#
# header.stamp    time t_k = step * dt_s (lockstep); realtime: the wall clock t0 + k dt_s
# header.frame_id "roll_actuator"
std_msgs/Header header
uint64 step                     # [-] control step index k
float64 roll_command_rad        # [rad] commanded image roll r_c,k, clipped to +/- range_rad
float64 roll_error_rad          # [rad] the roll error e_k the controller used: the estimate (roll stage) or
                                #     the estimate minus the applied angle (derotator); 0 when held
float64 integral_rad_s          # [rad s] PI integrator state, sum of e_j dt_s
bool held                       # true: the estimate at step k had no valid, finite roll (roll_valid false):
                                #     the integrator and the command held
