# Ground truth of the optics plant at one step: where each guide star and each
# science star actually is on the focal plane, relative to its nominal
# (undisturbed, FSM at zero) position. Includes the empirical FSC gain.
#
# header.stamp    time t_k = step * dt_s (lockstep); realtime: the wall clock t0 + k dt_s
# header.frame_id "focal_plane": origin at the boresight, +y along the FSC
#                 baseline (FSC1 at +y), +x completing the right-handed frame
#                 looking from the FSM towards the detectors
std_msgs/Header header
uint64 step                     # [-] plant step index k
float64 fsm_tip_rad             # [rad] applied FSM tip used for this trace
float64 fsm_tilt_rad            # [rad] applied FSM tilt used for this trace
string[] camera_names           # [-] e.g. ["fsc1", "fsc2"]; order of the camera_* arrays
float64[] camera_x_mm           # [mm] guide-star displacement at each camera, focal-plane +x
float64[] camera_y_mm           # [mm] guide-star displacement at each camera, focal-plane +y
float64[] science_x_mm          # [mm] displacement of each science star, focal-plane +x
float64[] science_y_mm          # [mm] displacement of each science star, focal-plane +y
float64 roll_sensor_x_px        # [px] true roll star camera centroid (roll seen as translation); 0 without an RSC
bool roll_sensor_valid          # false: the scenario has no roll star camera (roll_sensor_x_px is then 0, not a reading)
