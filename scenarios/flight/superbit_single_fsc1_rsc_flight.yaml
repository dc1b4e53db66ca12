# superbit_single_fsc1_rsc.yaml (FSC1 active, FSC2 passive, with the RSC) in the flight-consistent
# calibration of superbit_single_rsc_flight.yaml (its calibration block, stated once there). The FSC1-active
# settings below repeat superbit_single_fsc1_rsc.yaml's (a test holds the two files equal but for the
# calibration).
scenario:
  extends: superbit_single_rsc_flight.yaml
  name: superbit_single_fsc1_rsc_flight
  description: SuperBIT single-star, FSC1 active and FSC2 passive, plus the RSC, empirical gain from the flight's |k_fit|

fsc1:
  ros__parameters:
    role: active
    rate_hz: 20.0                 # [Hz] as superbit_single_fsc1_rsc.yaml (our choice: FSC1 at FSC2's rate)
    rate_sigma_hz: 5.0            # [Hz]
fsc2:
  ros__parameters:
    role: passive
estimator:
  ros__parameters:
    active_camera: fsc1
