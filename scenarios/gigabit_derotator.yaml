# GigaBIT, rigid-body estimator, with a science-camera derotator closing a roll loop on the rigid fit's
# roll (core/roll.py): the derotator turns the science field only; the guide stars do not see it.
scenario:
  extends: gigabit_rigid.yaml
  name: gigabit_derotator
  description: GigaBIT rigid estimator + science-camera derotator on the estimated roll

roll_actuator:
  ros__parameters:
    architecture: derotator
    # The study names no roll actuator; these are representative of a motorised rotation stage carrying the
    # science camera (our choice, swept by fgs sweep --preset roll-actuator-bandwidth).
    bandwidth_hz: 10.0            # [Hz] first-order bandwidth of a small direct-drive rotation stage (choice)
    range_rad: 0.005              # [rad] +/- image roll: 3.5x the study disturbance's peak, 58.39 x 5" = 1.4e-3 rad
    rate_limit_rad_per_s: 0.0     # [rad/s] none: the disturbance needs 58.39 x 2 pi 0.5 Hz x 1" = 8.9e-4 rad/s
    resolution_rad: 0.0           # [rad] none (an encoder's step, 1e-6 rad class, is below the estimate's noise)
    noise_rad: 0.0                # [rad] none
    kp_rad_per_rad: 0.0           # [rad/rad] integral only: the loop closes on the derotator's own angle
    ki_rad_per_rad_s: 20.0        # [1/s] tracking bandwidth ki / 2 pi = 3.2 Hz, above the 0.5 Hz roll mode
