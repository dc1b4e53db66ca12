# SuperBIT multi-star with guide stars lost for a while (issue 10): FSC1 loses its
# star for 3 s (a cloud: no frames at all), later FSC2 for 2 s (a bright transient:
# frames go on, flagged invalid). Multi-star carries on with the other camera; with
# both back, it fuses both again. Intervals are our choice, not the study's.
# What it shows: FSC2 alone carries the loop through FSC1's loss, but FSC1 alone at
# its 8 +- 2 Hz does not close the loop with the spec §7 gains (see
# superbit_single_fsc1_rsc.yaml): during FSC2's loss the science error grows (the
# mean science-star displacement peaks at about 22 arcsec at 12.05 s in the
# reference engine; sigma_sci over 20 s is 2.0 arcsec against 0.155 without the
# losses) and decays once FSC2 is back.
scenario:
  extends: superbit_multi.yaml
  name: superbit_multi_star_loss
  description: SuperBIT multi-star, FSC1 lost 4-7 s (no frames), FSC2 lost 10-12 s (invalid frames)

fsc1:
  ros__parameters:
    star_lost_intervals_s: [4.0, 7.0]     # [s] our choice
    star_lost_mode: no_frames
fsc2:
  ros__parameters:
    star_lost_intervals_s: [10.0, 12.0]   # [s] our choice
    star_lost_mode: invalid
