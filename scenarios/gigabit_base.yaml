# GigaBIT: SuperBIT's model with only geometry, detectors and the gain scaling
# changed (spec §2, §8 scenario 3). Same disturbance realisation and estimators.
scenario:
  extends: superbit_base.yaml
  name: gigabit_base
  geometry: gigabit
  description: GigaBIT geometry (spec §2)

optics_plant:
  ros__parameters:
    fsm_to_focal_plane_mm: 610.0      # [mm] spec §2, GigaBIT d
    plate_scale_arcsec_per_um: 0.0376 # [arcsec/um] spec §2: no GigaBIT plate scale given; SuperBIT's kept
    science_extent_x_mm: 53.4         # [mm] IMX811 (spec §2), medium format of its predecessor IMX411: 53.4 x 40.0 mm
    science_extent_y_mm: 40.0         # [mm] same layout reading and orientation as SuperBIT

fsc1:
  ros__parameters:
    position_y_mm: 75.0           # [mm] +l/2, l = 150 mm (spec §2)
    pixel_um: 2.74                # [um] spec §2, IMX540
    detector_width_px: 5328       # [px] Sony IMX540 (24.5 MP, 5328 x 4608); the study gives no format
    detector_height_px: 4608      # [px]
fsc2:
  ros__parameters:
    position_y_mm: -75.0          # [mm] -l/2
    pixel_um: 2.74                # [um] spec §2, IMX540
    detector_width_px: 5328       # [px] Sony IMX540 (24.5 MP, 5328 x 4608); the study gives no format
    detector_height_px: 4608      # [px]

fsm_controller:
  ros__parameters:
    gain_scale: 0.29508196721311475   # [-] spec §2: gains x 180/610
