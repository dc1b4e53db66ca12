# GigaBIT, rigid-body estimator, with the fine roll correction fed back to the gondola's roll stage
# (core/roll.py): the whole boresight turns, so the guide stars see the correction too.
scenario:
  extends: gigabit_rigid.yaml
  name: gigabit_roll_feedback
  description: GigaBIT rigid estimator + fine roll feedback to the gondola's roll stage

roll_actuator:
  ros__parameters:
    architecture: roll_stage
    # The study names no roll stage; these are representative of a gondola's coarse roll loop taking a fine
    # correction (our choice, swept by fgs sweep --preset roll-actuator-bandwidth): lower bandwidth, larger range.
    bandwidth_hz: 2.0             # [Hz] closed-loop bandwidth of the coarse roll stage (choice)
    range_rad: 0.05               # [rad] +/- image roll: 0.05 / 58.39 = 8.6e-4 rad (0.05 deg) of gondola roll
    rate_limit_rad_per_s: 0.0     # [rad/s] none
    resolution_rad: 0.0           # [rad] none
    noise_rad: 0.0                # [rad] none
    kp_rad_per_rad: 0.0           # [rad/rad] integral only
    ki_rad_per_rad_s: 5.0         # [1/s] the loop closes through the guide cameras' frames (8 and 20 Hz, held):
    #                               20 /s goes unstable, 5 /s is the largest of 2, 5, 20 that holds (60 s runs)
