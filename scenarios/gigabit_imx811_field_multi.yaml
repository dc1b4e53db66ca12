# GigaBIT multi-star with the science stars spread over the IMX811's full field
# (spec §2, the second reading): the same 16 border points of a 5 x 5 grid, on
# the IMX811's medium format instead of at SuperBIT's positions in mm.
scenario:
  extends: gigabit_multi.yaml
  name: gigabit_imx811_field_multi
  geometry: gigabit_imx811_field
  description: GigaBIT multi-star, science stars over the IMX811 field (53.4 x 40 mm)

optics_plant:
  ros__parameters:
    science_extent_x_mm: 53.4   # [mm] IMX811 (spec §2): medium format of its predecessor IMX411, 53.4 x 40.0 mm
    science_extent_y_mm: 40.0   # [mm] long side across the FSC baseline, as for SuperBIT
