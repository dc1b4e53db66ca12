# Fast steering mirror command from the PI controller at one control step.
#
# header.stamp    time t_k = step * dt_s (lockstep); realtime: the wall clock t0 + k dt_s
# header.frame_id "fsm": tip about the in-plane axis, tilt about the out-of-plane axis
std_msgs/Header header
uint64 step                     # [-] control step index k
float64 tip_rad                 # [rad] commanded tip theta (moves the image along focal-plane y)
float64 tilt_rad                # [rad] commanded tilt phi (moves the image along focal-plane x)
float64 integral_x_mm_s         # [mm s] PI integrator state, focal-plane x
float64 integral_y_mm_s         # [mm s] PI integrator state, focal-plane y
