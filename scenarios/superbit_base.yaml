# SuperBIT fine-guidance scenario: the values every SuperBIT run shares.
# Source of study values: Voyer et al. 2026, restated in shared/spec/fgs-model.md
# (cited below as "spec §N"). Values marked "our choice" are where the study is
# silent; the spec section says why.
scenario:
  name: superbit_base
  geometry: superbit
  description: SuperBIT geometry, study defaults (spec §7)
  seed: 1                       # [-] any; every random stream derives from it
  duration_s: 300.0             # [s] spec §7, T
  dt_s: 0.01                    # [s] spec §7, step (plant and control at 100 Hz)
  time_mode: lockstep           # node graph: deterministic simulated time
  cameras: [fsc1, fsc2]         # the two focal-plane star cameras
  settle_s: 0.0                 # [s] metrics over the whole run, as the study
  loop_closed: true

disturbance:
  ros__parameters:
    roll_amplitudes_arcsec: [1.0, 4.0]              # [arcsec] spec §7 roll modes a_z
    roll_frequencies_hz: [0.5, 0.0033333333333333335]  # [Hz] spec §7: 0.5 Hz and 1/300 Hz
    roll_phases_rad: [0.0, 0.0]                     # [rad] spec §7 phi_z
    pitch_amplitudes_arcsec: []                     # spec §7: pitch 0
    pitch_frequencies_hz: []
    pitch_phases_rad: []
    cross_pitch_amplitudes_arcsec: []               # spec §7: cross-pitch 0
    cross_pitch_frequencies_hz: []
    cross_pitch_phases_rad: []
    random_phases: false                            # spec §7: fixed phases

optics_plant:
  ros__parameters:
    fsm_to_focal_plane_mm: 180.0      # [mm] spec §2, SuperBIT d
    fold_alpha_deg: 45.0              # [deg] our choice (spec §3): 45 deg fold; tip in-plane (y), tilt out of plane (x)
    mount_beta_deg: 0.0               # [deg] our choice (spec §3): no second mounting angle
    empirical_gain: 58.39             # [-] spec §3, the study's empirical FSC gain
    projection: exact                 # exact ray trace (default for new work, spec §3); 'uniform' is the study-like option
    plate_scale_arcsec_per_um: 0.0376 # [arcsec/um] spec §2: 0.13"/3.45 um ~ 0.17"/4.54 um
    science_layout: border5x5         # spec §2 reading: 16 border points of a 5x5 grid, corners included (reproduces the SuperBIT row)
    science_extent_x_mm: 36.0         # [mm] spec §2 IMX455-class 36 x 24 mm; long side across the FSC baseline
    science_extent_y_mm: 24.0         # [mm] short side along the FSC baseline (y)

fsc1:
  ros__parameters:
    camera_id: 1
    role: passive                 # single-star: FSC1 observes only (spec §5)
    position_x_mm: 0.0            # [mm] FSCs lie on the focal-plane y axis (spec §2)
    position_y_mm: 20.3           # [mm] +l/2, l = 40.6 mm (spec §2); our choice of side, see README
    pixel_um: 3.45                # [um] spec §2, IMX392
    detector_width_px: 1920       # [px] spec §2, IMX392 1920 x 1200 (orientation on the focal plane: our choice)
    detector_height_px: 1200      # [px]
    rate_hz: 8.0                  # [Hz] spec §7, f1
    rate_sigma_hz: 2.0            # [Hz] spec §7, sigma_f1
    noise_px: 0.04                # [px] spec §7, sigma_v1

fsc2:
  ros__parameters:
    camera_id: 2
    role: active                  # spec §5: FSC2, the faster camera, is active in the study
    position_x_mm: 0.0            # [mm]
    position_y_mm: -20.3          # [mm] -l/2 (spec §2)
    pixel_um: 4.54                # [um] spec §2, ICX674
    detector_width_px: 1940       # [px] spec §2, ICX674 1940 x 1460 (orientation: our choice)
    detector_height_px: 1460      # [px]
    rate_hz: 20.0                 # [Hz] spec §7, f2
    rate_sigma_hz: 5.0            # [Hz] spec §7, sigma_f2
    noise_px: 0.07                # [px] spec §7, sigma_v2

estimator:
  ros__parameters:
    mode: single                  # spec §5, SuperBIT flight architecture
    inputs: [fsc1, fsc2]
    active_camera: fsc2           # spec §5
    weights: [1.0, 1.0]           # [-] spec §7, w~1, w~2
    decay_s: 1.0                  # [s] spec §7, tau_d

fsm_controller:
  ros__parameters:
    kp_x_rad_per_mm: 1.0e-4       # [rad/mm] spec §7
    kp_y_rad_per_mm: 6.94e-5      # [rad/mm] spec §7
    ki_x_rad_per_mm_s: 1.0e-4     # [rad/(mm s)] spec §7
    ki_y_rad_per_mm_s: 1.0e-4     # [rad/(mm s)] spec §7
    gain_scale: 1.0               # [-] SuperBIT: gains as given (spec §2)
    tau_s: 0.05                   # [s] spec §7, FSM time constant
