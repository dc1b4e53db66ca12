# Applied (actual) fast steering mirror angles after the first-order actuator.
#
# header.stamp    time at which these angles apply: t_step = step * dt_s (lockstep); realtime:
#                 the wall clock t0 + step * dt_s
# header.frame_id "fsm"
std_msgs/Header header
uint64 step                     # [-] step index k from which these angles apply
float64 tip_rad                 # [rad] applied tip theta
float64 tilt_rad                # [rad] applied tilt phi
