# GigaBIT: SuperBIT's model with only geometry (l, d), detectors and the gain
# scaling changed (spec §2, §8 scenario 3). Same disturbance realisation,
# estimators and science-star positions.
scenario:
  extends: superbit_base.yaml
  name: gigabit_base
  geometry: gigabit
  description: GigaBIT geometry (spec §2)

optics_plant:
  ros__parameters:
    fsm_to_focal_plane_mm: 610.0      # [mm] spec §2, GigaBIT d
    plate_scale_arcsec_per_um: 0.0376 # [arcsec/um] spec §2: no GigaBIT plate scale given; SuperBIT's kept
    # Science stars at SuperBIT's focal-plane positions in mm (spec §2, the study reading): the study puts
    # them "in the same relative positions as with the SuperBIT design" without an extent, and its GigaBIT
    # multi-star sigma_sci is within 2 % of its SuperBIT one; with multi-star FSM commands near zero,
    # sigma_sci then depends only on where the stars are and on the roll, so they sat where SuperBIT's
    # did. The IMX811's full field is the second reading: gigabit_imx811_field_{single,multi}.yaml.
    science_extent_x_mm: 36.0         # [mm] SuperBIT's 36 x 24 mm (same layout reading and orientation)
    science_extent_y_mm: 24.0         # [mm]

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
