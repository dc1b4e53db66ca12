# superbit_single_rsc.yaml (SuperBIT single-star, FSC2 active, FSC1 passive, with the roll star camera) in
# the flight-consistent calibration: optics_plant.empirical_gain is derived from the flight's mean |k_fit|
# and the flight's geometry (core/calibration.py: g = |k_fit| * f_RSC / l, f_RSC = RSC pixel / RSC scale),
# instead of the study's literal 58.39. Everything else is superbit_single_rsc.yaml.
# `fgs batch --scenario scenarios/flight/superbit_single_rsc_flight.yaml scenarios/flight/superbit_single_fsc1_rsc_flight.yaml`
# runs the flight analysis (spec §9) on both.
scenario:
  extends: ../superbit_single_rsc.yaml
  name: superbit_single_rsc_flight
  description: SuperBIT single-star (FSC2 active) plus the RSC, empirical gain from the flight's |k_fit| (spec §3)

calibration:
  flight_k_fit: 3.60              # [-] spec §3: flight mean |k_fit| = 3.60 (passive FSC against RSC x)
  flight_fsc_separation_mm: 40.6  # [mm] spec §2: SuperBIT l, the instrument that flew
  flight_rsc_pixel_um: 3.45       # [um] spec §2: RSC IMX264, 3.45 um
  flight_rsc_arcsec_per_px: 2.37  # [arcsec/px] spec §2: RSC 2.37"/px (focal length ~300 mm)
  flight_loop: single             # spec §5: SuperBIT flew single-star (the FSM locked on the active FSC's
                                  # star); spec §3: k_geo ~ 0.135 = l / f_RSC, the rigid geometry of that loop
