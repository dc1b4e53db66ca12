# SuperBIT single-star (FSC2 drives the loop) with the same star losses as
# superbit_multi_star_loss.yaml: while FSC2 has no star the loop holds its last
# command (it cannot fall back: FSC1 only observes); FSC1's loss changes nothing.
scenario:
  extends: superbit_single.yaml
  name: superbit_single_star_loss
  description: SuperBIT single-star, FSC1 lost 4-7 s (no frames), FSC2 lost 10-12 s (invalid frames)

fsc1:
  ros__parameters:
    star_lost_intervals_s: [4.0, 7.0]     # [s] our choice
    star_lost_mode: no_frames
fsc2:
  ros__parameters:
    star_lost_intervals_s: [10.0, 12.0]   # [s] our choice
    star_lost_mode: invalid
