# One centroid read out from a focal-plane star camera (FSC1, FSC2) or the
# roll star camera (RSC). Published once per camera frame, at the camera's own
# asynchronous rate.
#
# header.stamp    readout time (end of exposure), in the run's clock (sim time
#                 on /clock in lockstep, wall clock in realtime); the message is
#                 published the camera's latency later (ROI readout + processing)
# header.frame_id camera frame, e.g. "fsc1": origin at the camera centre,
#                 axes parallel to the focal-plane frame (+x, +y)
std_msgs/Header header

uint8 ROLE_ACTIVE = 0           # drives the loop (single-star estimator input)
uint8 ROLE_PASSIVE = 1          # observes only; recorded, not used by the loop
uint8 ROLE_ESTIMATOR_INPUT = 2  # one of the multi-star estimator's inputs
uint8 ROLE_ROLL_SENSOR = 3      # coarse roll star camera (RSC)

uint8 MODE_TRACK = 0            # guiding: tracking (every frame of a camera without guiding modes)
uint8 MODE_ACQUIRE = 1          # guiding: acquiring the star (frames co-added; not valid)
uint8 MODE_LOST = 2             # guiding: the star was lost at this frame (not valid); the next frame acquires

uint8 camera_id                 # [-] 1 = FSC1, 2 = FSC2, 3 = RSC
uint8 role                      # [-] one of ROLE_*
uint32 frame_seq                # [-] frame counter of this camera: 0 for the first readout, +1 per readout
bool valid                      # false: star lost, the centroid fields are not usable
float64 x_px                    # [px] measured centroid displacement, camera pixel frame, +x along focal-plane +x
float64 y_px                    # [px] measured centroid displacement, camera pixel frame, +y along focal-plane +y
float64 x_mm                    # [mm] the same displacement on the focal plane, +x (includes noise)
float64 y_mm                    # [mm] the same displacement on the focal plane, +y (includes noise)
builtin_interfaces/Time exposure_start  # start of the exposure, same clock as header.stamp
float64 exposure_s              # [s] exposure length; 0 = instantaneous sample at header.stamp
uint8 mode                      # [-] one of MODE_*: the guider's mode at this frame
float64 snr                     # [-] the frame's SNR (photometric: measured with guiding modes, else the budget's); 0 = fixed noise model
float64 flux_e                  # [e-] the star's flux in the frame (as snr); 0 = fixed noise model
