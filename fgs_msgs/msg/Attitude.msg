# Attitude disturbance that reaches the FGS after the coarse stage, as the
# rotation vector dtheta of the exponential map C_d = exp([dtheta]x).
#
# header.stamp    time t_k = step * dt_s (lockstep); realtime: the wall clock t0 + k dt_s
# header.frame_id "gondola": body frame, z along the incoming boresight
std_msgs/Header header
uint64 step                     # [-] plant step index k
float64 pitch_rad               # [rad] dtheta_x, about body +x
float64 cross_pitch_rad         # [rad] dtheta_y, about body +y
float64 roll_rad                # [rad] dtheta_z, about the boresight (body +z)
