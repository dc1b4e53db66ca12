# SuperBIT single-star (FSC2 active, FSC1 passive) with the roll star camera (RSC)
# as a third camera, so the study's flight-data analysis (spec §9: passive-FSC vs
# RSC correlation, k_fit, selection flags) can run on emulated exposures.
scenario:
  extends: superbit_single.yaml
  name: superbit_single_rsc
  description: SuperBIT single-star (FSC2 active) plus the roll star camera (spec §2, §9)
  cameras: [fsc1, fsc2, rsc]

optics_plant:
  ros__parameters:
    rsc_arcsec_per_px: 2.37       # [arcsec/px] spec §2, IMX264 RSC (focal length ~300 mm)

rsc:
  ros__parameters:
    camera_id: 3
    role: roll_sensor             # coarse roll sensor: sees roll as translation, not through the FSM
    position_x_mm: 0.0            # [mm] not on the science focal plane (unused for the RSC)
    position_y_mm: 0.0
    pixel_um: 3.45                # [um] spec §2, IMX264
    detector_width_px: 2448       # [px] spec §2, IMX264 2448 x 2048
    detector_height_px: 2048      # [px]
    rate_hz: 10.0                 # [Hz] our choice (the study gives no RSC rate)
    rate_sigma_hz: 1.0            # [Hz] our choice
    noise_px: 0.05                # [px] our choice (the study gives no RSC centroid noise)
