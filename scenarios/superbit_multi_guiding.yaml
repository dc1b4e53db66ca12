# SuperBIT multi-star with the guider's modes (issue 16): both FSCs photometric (superbit_multi_photometric.yaml:
# V = 10 guide stars, the 0.5 m aperture, assumed detectors; their ROI readout of 1.01 ms is now also the
# frames' latency), each running ACQUIRE -> TRACK -> LOST -> ACQUIRE (fgs_nodes/core/guiding.py), with a
# cloud that dims both guide stars and a satellite trail through FSC1's window. Everything else as
# superbit_multi_photometric.yaml.
#
# What it shows (tests/core/test_core_guiding.py, tests/graph/test_graph_photometric.py):
# - t = 0: both cameras ACQUIRE; there is no estimate (the FSM command holds at 0) until a camera has
#   co-added acquire_frames = 3 frames: the third frame is its first tracked one.
# - t = 2.0-2.2 s: a satellite trail crosses FSC1's window: 30x the star's flux, so its brightest pixel
#   (105753 e-) is far above the 10000 e- full well: saturated frames, which are misses. The trail lasts
#   0.2 s, one or two of FSC1's frames at 8 Hz, fewer than lost_after_frames = 3: FSC1 stays in TRACK.
# - t = 4-6 s: a cloud over the telescope takes both stars to 0.1 % (7.5 magnitudes): SNR 122 -> 1.6 at
#   FSC1 and 76 -> 0.39 at FSC2 (read-noise bound), below track_snr_min = 5 and off the acquisition flux by
#   99.9 %: every frame a miss, LOST at the third, then ACQUIRE, which finds no star (co-added SNR <= 3).
#   Once neither input's latest frame is valid there is no estimate and the FSM command holds. After the
#   cloud each camera tracks again from its third frame. (At 1 % FSC1 keeps SNR 10, photon-limited: it
#   would re-acquire under the cloud and be lost again when it clears.)
# The thresholds are the schema defaults but for the ones set here (our choices, not flight values).
# processing_latency_s: 2 ms of centroiding and transfer (ASSUMED) after the ROI readout.
scenario:
  extends: superbit_multi_photometric.yaml
  name: superbit_multi_guiding
  description: SuperBIT multi-star, photometric cameras with guiding modes, a cloud at 4-6 s and a satellite trail

fsc1:
  ros__parameters:
    guiding_modes: true
    acquire_frames: 3                 # [frames] our choice
    acquire_snr_min: 10.0             # [-] our choice
    track_snr_min: 5.0                # [-] our choice
    flux_change_max: 0.5              # [-] our choice
    lost_after_frames: 3              # [frames] our choice
    processing_latency_s: 0.002       # [s] ASSUMED centroiding and transfer
    flux_events: [2.0, 2.2, 30.0,     # satellite trail: 30x the star's flux for 0.2 s (our choice)
                  4.0, 6.0, 0.001]    # cloud: 0.1 % of the flux (7.5 mag) for 2 s (our choice)

fsc2:
  ros__parameters:
    guiding_modes: true
    acquire_frames: 3
    acquire_snr_min: 10.0
    track_snr_min: 5.0
    flux_change_max: 0.5
    lost_after_frames: 3
    processing_latency_s: 0.002
    flux_events: [4.0, 6.0, 0.001]    # the same cloud
