"""The parameter schema, defined once.

Every parameter of the emulator is a :class:`ParamSpec` here, with its unit,
default, range, meaning and whether it is tunable (settable at run time; the
controller gains and gain scale, the estimator's weights, decay and maximum
age, a camera's noise) or structural (read-only for the run): the scenario block's settings
(:data:`SCENARIO_SETTINGS`), each node type's own keys (:data:`OWN`), and the
scenario settings each node receives as ROS parameters (:data:`FROM_SCENARIO`);
:data:`SCHEMA` is every ROS parameter of every node type. The scenario loader
validates YAML against it, the core's frozen parameter dataclasses take their
defaults and bounds from it (:func:`resolve`), and the ROS nodes declare their
parameters (with descriptors) from it.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

_MISSING = object()

TYPES = ("float", "int", "bool", "str", "float_list", "str_list")

# Enumerations the schema's choices come from (the message codes are their indices: see
# core.camera.ROLE_CODES and core.estimator.MODE_CODES, equal to fgs_msgs' constants).
ROLES = ("active", "passive", "estimator_input", "roll_sensor")
ESTIMATOR_MODES = ("single", "multi", "rigid", "kalman")
PROJECTIONS = ("exact", "uniform")
TIME_MODES = ("lockstep", "realtime")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (with unit suffix), type, default, range and meaning.

    ``default`` of ``None`` means required: the scenario must set it.
    """

    name: str
    type: str
    description: str
    default: Any = None
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    read_only: bool = True       # False: tunable, settable at run time (``ros2 param set``), applied at the next step
    min_exclusive: bool = False  # True: the value must be > min (not >=)

    def check(self, value: Any) -> Any:
        """Return ``value`` coerced to this type, or raise ``ValueError`` saying what was expected.

        Numbers must be finite (NaN and inf are refused everywhere) and within ``min``/``max``.
        """
        t = self.type
        if t == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"expected a number, got {value!r}")
            value = float(value)
        elif t == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"expected an integer, got {value!r}")
        elif t == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"expected true or false, got {value!r}")
        elif t == "str":
            if not isinstance(value, str):
                raise ValueError(f"expected a string, got {value!r}")
        elif t == "float_list":
            if not isinstance(value, (list, tuple)) or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
                raise ValueError(f"expected a list of numbers, got {value!r}")
            value = [float(v) for v in value]
        elif t == "str_list":
            if not isinstance(value, (list, tuple)) or any(not isinstance(v, str) for v in value):
                raise ValueError(f"expected a list of strings, got {value!r}")
            value = list(value)
        items = value if t == "float_list" else ([value] if t in ("float", "int") else [])
        for v in items:
            if not math.isfinite(v):
                raise ValueError(f"expected a finite number, got {v!r}")
            if self.min is not None and (v <= self.min if self.min_exclusive else v < self.min):
                raise ValueError(f"expected {'>' if self.min_exclusive else '>='} {self.min}, got {v!r}")
            if self.max is not None and v > self.max:
                raise ValueError(f"expected <= {self.max}, got {v!r}")
        if self.choices is not None and value not in self.choices:
            raise ValueError(f"expected one of {list(self.choices)}, got {value!r}")
        return value


def _p(name, type_, description, default=None, **kw) -> ParamSpec:
    return ParamSpec(name, type_, description, default, **kw)


MAX_ANGLE_ARCSEC = 3600.0  # 1 deg: disturbances beyond it are not fine guidance's (small-angle model)

# --- the scenario block (``scenario:``) -------------------------------------------------------------
SEED = _p("seed", "int", "Scenario seed; every random stream derives from it", min=0)
DT_S = _p("dt_s", "float", "[s] plant and control step", min=1e-5, max=1.0)
DURATION_S = _p("duration_s", "float", "[s] run length (at most a day: longer flights are many runs)", min=0.0,
                min_exclusive=True, max=86400.0)
TIME_MODE = _p("time_mode", "str", "Node-graph time mode", "lockstep", choices=TIME_MODES)
CAMERAS = _p("cameras", "str_list", "Camera node names, each with an fsc_camera block")
LOOP_CLOSED = _p("loop_closed", "bool", "false: FSM held at zero (open loop)", True)

SCENARIO_SETTINGS: tuple[ParamSpec, ...] = (
    _p("name", "str", "Scenario name"),
    _p("description", "str", "What the scenario is for", ""),
    _p("extends", "str", "Base scenario file, relative to this one", ""),
    _p("geometry", "str", "Instrument label used in tables (superbit, gigabit, ...)", ""),
    SEED, DURATION_S, DT_S, TIME_MODE, CAMERAS,
    _p("settle_s", "float", "[s] metrics ignore the first settle_s of the run", 0.0, min=0.0),
    LOOP_CLOSED,
    _p("liveness_s", "float", "[s] node graph: a node silent this long (lockstep: no step progress this long) is "
       "reported and, unless on_silent_node is continue, ends the run; 0: the default, max(5 s, 3 frame "
       "intervals of the slowest camera)", 0.0, min=0.0),
    _p("on_silent_node", "str", "node graph, realtime: what a silent node does to the run after its ERROR on "
       "/diagnostics (stop: the run ends, exit 1; continue: it carries on); lockstep always stops", "stop",
       choices=("stop", "continue")),
)
UNSET_UNLESS_GIVEN = ("liveness_s", "on_silent_node")   # left out of a resolved scenario that does not set them

# --- the optional ``calibration:`` block (core/calibration.py) ------------------------------------------
FLIGHT_LOOPS = ("single", "fsm_off", "multi")
CALIBRATION_SETTINGS: tuple[ParamSpec, ...] = (
    _p("flight_k_fit", "float", "[-] the flight's mean |k_fit| (passive FSC against RSC x, spec §9); with this "
       "block, optics_plant.empirical_gain is derived from it (core/calibration.py) and replaces the block's value",
       min=0.0, min_exclusive=True, max=1e4),
    _p("flight_fsc_separation_mm", "float", "[mm] FSC separation l of the instrument the flight data were taken "
       "with (not the scenario's: GigaBIT takes SuperBIT's flight)", min=0.0, min_exclusive=True, max=1e4),
    _p("flight_rsc_pixel_um", "float", "[um] pixel pitch of the flight's roll star camera", min=0.0,
       min_exclusive=True, max=1000.0),
    _p("flight_rsc_arcsec_per_px", "float", "[arcsec/px] plate scale of the flight's roll star camera (with its "
       "pixel: the RSC focal length)", min=0.0, min_exclusive=True, max=1000.0),
    _p("flight_loop", "str", "Loop state of the flight exposures: single = FSM locked on the other FSC's star "
       "(lever arm l, the spec's k_geo = l / f_RSC); fsm_off or multi = the passive FSC's own lever arm l/2",
       "single", choices=FLIGHT_LOOPS),
)
"""Keys of a scenario's optional ``calibration:`` block. It is not a node: no node type has these keys, and a
scenario without the block resolves as before."""

# Settings of the scenario block that a node receives as its own ROS parameters. A scenario sets
# them once, in the scenario block; a node block that repeats one is an error.
RUN = (SEED, DT_S, DURATION_S, TIME_MODE)
FROM_SCENARIO: dict[str, tuple[ParamSpec, ...]] = {
    "disturbance": RUN,
    "optics_plant": RUN + (CAMERAS,),
    "fsc_camera": RUN,
    "estimator": RUN,
    "fsm_controller": RUN + (LOOP_CLOSED,),
    "gyro": RUN,
    "roll_actuator": RUN + (LOOP_CLOSED,),
}
OPTIONAL_NODE_TYPES = ("gyro", "roll_actuator")
"""Node types a scenario may leave out: without its block the run has no such node (a gyro block adds the
gyro node and its topic; a roll_actuator block the roll actuator and its controller, core/roll.py)."""

_AXIS = []
for _ax in ("pitch", "cross_pitch", "roll"):
    _AXIS += [
        _p(f"{_ax}_amplitudes_arcsec", "float_list", f"[arcsec] {_ax} mode amplitudes (at most 1 deg: the "
           "residual after coarse pointing; beyond it the small-angle FGS model does not apply)", [], min=0.0,
           max=MAX_ANGLE_ARCSEC),
        _p(f"{_ax}_frequencies_hz", "float_list", f"[Hz] {_ax} mode frequencies", [], min=0.0),
        _p(f"{_ax}_phases_rad", "float_list", f"[rad] {_ax} mode phases (ignored with random_phases)", []),
        _p(f"{_ax}_psd_frequencies_hz", "float_list", f"[Hz] {_ax} PSD break-point frequencies", [], min=0.0),
        _p(f"{_ax}_psd_arcsec2_per_hz", "float_list", f"[arcsec^2/Hz] {_ax} PSD values at those frequencies "
           "(at most (1 deg)^2/Hz)", [], min=0.0, max=MAX_ANGLE_ARCSEC ** 2),
    ]

# Each node type's own keys (what its ``ros__parameters`` block in a scenario may set).
OWN: dict[str, tuple[ParamSpec, ...]] = {
    "disturbance": tuple(_AXIS) + (
        _p("random_phases", "bool", "Draw mode phases uniformly from [0, 2pi) from the seed", False),
        _p("psd_resolution_hz", "float", "[Hz] spacing of PSD-synthesised modes; 0 = 1/duration_s", 0.0, min=0.0),
        _p("attitude_csv", "str", "Recorded attitude CSV to play instead of the synthetic modes ('' = synthetic; "
           "format in core/attitude_series.py)", ""),
        _p("attitude_interpolation", "str", "Resampling of attitude_csv to the plant rate", "linear",
           choices=("linear", "cubic", "previous")),
        _p("attitude_time_offset_s", "float", "[s] run time 0 = first attitude_csv sample + this offset", 0.0),
    ),
    "optics_plant": (
        _p("fsm_to_focal_plane_mm", "float", "[mm] FSM centre to focal plane along the chief ray (d; 1 mm to 100 m)",
           min=1.0, max=1e5),
        _p("fold_alpha_deg", "float", "[deg] FSM mounting angle alpha about body x (45 = 45 deg fold)", min=1.0, max=89.0),
        _p("mount_beta_deg", "float", "[deg] FSM mounting angle beta about body y", 0.0, min=-45.0, max=45.0),
        _p("empirical_gain", "float", "[-] empirical FSC gain multiplying every focal-plane displacement "
           "(the study's is 58.39; at most 1000)", min=0.0, max=1000.0),
        _p("projection", "str", "FSM projection: exact ray trace or uniform field translation", "exact", choices=PROJECTIONS),
        _p("plate_scale_arcsec_per_um", "float", "[arcsec/um] focal-plane plate scale for arcsec figures (at most 1000)",
           min=0.0, min_exclusive=True, max=1000.0),
        _p("science_layout", "str", "Science-star layout on the science detector", choices=("border5x5", "grid4x4", "custom")),
        _p("science_extent_x_mm", "float", "[mm] science detector extent along focal-plane x", min=0.0),
        _p("science_extent_y_mm", "float", "[mm] science detector extent along focal-plane y", min=0.0),
        _p("science_x_mm", "float_list", "[mm] custom science-star x positions", []),
        _p("science_y_mm", "float_list", "[mm] custom science-star y positions", []),
        _p("rsc_arcsec_per_px", "float", "[arcsec/px] roll star camera scale (roll seen as translation); 0 = no RSC, "
           "else 0.01 to 1000", 0.0, min=0.0, max=1000.0),
    ),
    "fsc_camera": (
        _p("camera_id", "int", "[-] 1 = FSC1, 2 = FSC2, 3 = RSC, 4 and up = further FSCs", min=1, max=255),
        _p("role", "str", "What the camera does in the loop", choices=ROLES),
        _p("position_x_mm", "float", "[mm] camera centre on the focal plane, x (0 for the RSC)", 0.0),
        _p("position_y_mm", "float", "[mm] camera centre on the focal plane, y (0 for the RSC)", 0.0),
        _p("pixel_um", "float", "[um] pixel pitch (0.01 to 1000)", min=0.01, max=1000.0),
        _p("rate_hz", "float", "[Hz] mean frame rate", min=0.01),
        _p("rate_sigma_hz", "float", "[Hz] frame-rate jitter (per-frame Gaussian)", min=0.0),
        _p("min_rate_hz", "float", "[Hz] rate draws below this are redrawn (guards non-positive draws)", 0.5, min=1e-3),
        _p("noise_px", "float", "[px] centroid noise sigma per axis (at most 1000: a detector's width)", min=0.0, max=1000.0, read_only=False),
        _p("exposure_s", "float", "[s] exposure; 0 = instantaneous sample at readout", 0.0, min=0.0),
        _p("start_offset_s", "float", "[s] time of the first readout", 0.0, min=0.0),
        _p("dropout_probability", "float", "[-] probability that a frame loses its star (valid = false)", 0.0, min=0.0, max=1.0),
        _p("detector_width_px", "int", "[px] detector width along focal-plane x: a star farther than half of it from "
           "the camera centre is off the detector (the frame is flagged invalid; a received centroid beyond it is "
           "rejected)", 2048, min=1, max=100000),
        _p("detector_height_px", "int", "[px] detector height along focal-plane y (as detector_width_px)", 2048,
           min=1, max=100000),
        _p("star_lost_intervals_s", "float_list", "[s] run-time intervals in which the camera has no guide star, as "
           "start/end pairs [t0, t1, t2, t3, ...] (clouds, a bright transient, a star that drifts out)", [], min=0.0),
        _p("star_lost_mode", "str", "What the camera does while its star is lost: invalid = frames go on, flagged "
           "valid = false; no_frames = no frames at all (noise draws continue, so the rest of the run is unchanged)",
           "invalid", choices=("invalid", "no_frames")),
        # the photometric camera model (issue 16; formulas and sources in core/photometry.py)
        _p("noise_model", "str", "Centroid noise: fixed = noise_px per axis (the study's); photometric = computed "
           "from the guide star, the telescope and the detector (the keys below, core/photometry.py), and a frame "
           "whose brightest pixel exceeds full_well_e is flagged invalid (saturated); noise_px is then not used",
           "fixed", choices=("fixed", "photometric")),
        _p("guide_star_mag", "float", "[mag] photometric: guide-star magnitude in the catalogue band of the zero point",
           10.0, min=-5.0, max=30.0),
        _p("guide_star_color_mag", "float", "[mag] photometric: colour term for the star's spectral class, camera-band "
           "minus catalogue-band magnitude (0 = the catalogue band)", 0.0, min=-5.0, max=5.0),
        _p("star_photon_rate_per_s_m2", "float", "[photons/(s m^2)] photometric: the star's in-band photon flux at the "
           "aperture given directly; > 0 replaces guide_star_mag and guide_star_color_mag (0 = from the magnitude)",
           0.0, min=0.0, max=1e16),
        _p("band_zero_point_photons_per_s_m2", "float", "[photons/(s m^2)] photometric: in-band photon flux of a 0 mag "
           "star at the aperture (for the star's magnitude and the sky's); 0 = not set (photometric needs it)", 0.0,
           min=0.0, max=1e16),
        _p("aperture_diameter_m", "float", "[m] photometric: telescope aperture diameter D; 0 = not set", 0.0, min=0.0,
           max=100.0),
        _p("central_obstruction", "float", "[-] photometric: central obstruction, obstruction diameter over D (linear "
           "ratio; area A = pi D^2 (1 - e^2) / 4)", 0.0, min=0.0, max=0.95),
        _p("throughput", "float", "[-] photometric: optics transmission from the aperture to the guide detector "
           "(mirrors, windows, filters, beam splitters)", 1.0, min=0.0, min_exclusive=True, max=1.0),
        _p("quantum_efficiency", "float", "[-] photometric: detector quantum efficiency, band-averaged", 1.0, min=0.0,
           min_exclusive=True, max=1.0),
        _p("pixel_scale_arcsec_per_px", "float", "[arcsec/px] photometric: sky angle per guide-camera pixel (optical, "
           "without the empirical gain); 0 = not set", 0.0, min=0.0, max=1000.0),
        _p("psf_model", "str", "photometric: PSF shape, gaussian (psf_sigma_arcsec) or airy (the aperture's Airy "
           "pattern at wavelength_nm, by its best-fit Gaussian sigma 0.42 lambda/D)", "gaussian",
           choices=("gaussian", "airy")),
        _p("psf_sigma_arcsec", "float", "[arcsec] photometric, psf_model gaussian: PSF Gaussian sigma (FWHM / 2.355)",
           0.0, min=0.0, max=3600.0),
        _p("wavelength_nm", "float", "[nm] photometric, psf_model airy: effective wavelength of the guide band", 550.0,
           min=100.0, max=30000.0),
        _p("read_noise_e", "float", "[e-] photometric: read noise rms per pixel per frame", 0.0, min=0.0, max=1e4),
        _p("dark_current_e_per_s", "float", "[e-/(s px)] photometric: dark current per pixel", 0.0, min=0.0, max=1e6),
        _p("sky_mag_per_arcsec2", "float", "[mag/arcsec^2] photometric: sky surface brightness in the zero point's band "
           "(99 = no sky)", 99.0, min=-5.0, max=99.0),
        _p("full_well_e", "float", "[e-] photometric: pixel full-well capacity; a frame whose brightest pixel holds more "
           "is saturated (invalid); 0 = not set", 0.0, min=0.0, max=1e8),
        _p("roi_width_px", "int", "[px] photometric: region of interest read out around the star, width (at most the "
           "detector's)", 64, min=1, max=100000),
        _p("roi_height_px", "int", "[px] photometric: region of interest, height", 64, min=1, max=100000),
        _p("pixel_rate_px_per_s", "float", "[px/s] photometric: readout pixel rate (ROI readout time = ROI pixels / "
           "this + readout_overhead_s; rate_hz must not exceed 1 / (exposure_s + readout time)); 0 = not set", 0.0,
           min=0.0, max=1e12),
        _p("readout_overhead_s", "float", "[s] photometric: fixed time per readout beside the pixels (row and frame "
           "overheads, transfer)", 0.0, min=0.0, max=10.0),
        _p("snr_aperture_radius_fwhm", "float", "[FWHM] photometric: radius of the aperture the reported SNR is "
           "computed over (CCD equation), in PSF FWHMs", 1.0, min=0.0, min_exclusive=True, max=10.0),
        # readout and processing latency (issue 16; core/camera.py): a centroid stamped at the end of its exposure
        # reaches the estimator this much later (the ROI readout time of a photometric camera plus this)
        _p("processing_latency_s", "float", "[s] time from the end of the readout to the centroid's publication "
           "(centroiding, transfer); the centroid keeps its end-of-exposure stamp and is published at the first "
           "step at or after stamp + ROI readout time (photometric, pixel_rate_px_per_s set) + this", 0.0, min=0.0,
           max=10.0),
        # guiding modes (issue 16; core/guiding.py): ACQUIRE -> TRACK -> LOST -> ACQUIRE, photometric cameras only
        _p("guiding_modes", "bool", "Run the guider's modes (photometric cameras): ACQUIRE (acquire_frames co-added "
           "until their SNR reaches acquire_snr_min), TRACK, LOST (lost_after_frames frames in a row below "
           "track_snr_min, off the acquisition flux by more than flux_change_max, or beyond jump_gate_px of the last "
           "tracked centroid) and back to ACQUIRE; only TRACK frames are valid. false: every frame is TRACK", False),
        _p("acquire_frames", "int", "[frames] guiding: frames co-added in ACQUIRE before the star is declared found or "
           "not (N)", 3, min=1, max=1000),
        _p("acquire_snr_min", "float", "[-] guiding: SNR of the N co-added frames (the sum of their measured SNRs "
           "over sqrt(N)) at or above which ACQUIRE finds the star", 10.0, min=0.0, min_exclusive=True, max=1e6),
        _p("track_snr_min", "float", "[-] guiding: a TRACK frame whose measured SNR is below this is a miss", 5.0,
           min=0.0, min_exclusive=True, max=1e6),
        _p("flux_change_max", "float", "[-] guiding: a TRACK frame whose measured flux differs from the acquisition's "
           "mean flux by more than this fraction is a miss (a cloud, a satellite trail through the window)", 0.5,
           min=0.0, min_exclusive=True, max=1e6),
        _p("jump_gate_px", "float", "[px] guiding: a TRACK frame farther than this from the last tracked centroid is "
           "a miss; 0 = no gate", 0.0, min=0.0, max=1e6),
        _p("lost_after_frames", "int", "[frames] guiding: misses in a row after which TRACK declares the star LOST "
           "(K); a miss is an invalid frame", 3, min=1, max=1000),
        _p("flux_events", "float_list", "[s, s, -] photometric: changes of the guide star's flux as triples "
           "[t_start_s, t_end_s, factor, ...]: in [t_start, t_end) the flux is multiplied by factor (< 1: clouds, a "
           "dimming; > 1: a satellite trail, a transient); read at each frame's readout time", [], min=0.0),
    ),
    "estimator": (
        _p("mode", "str", "single: active camera only; multi: age-weighted mean; rigid: age-weighted least-squares "
           "fit of translation and roll, error at the correction point; kalman: Kalman filter over translation, "
           "roll and their rates (gyro-aided), error at the correction point", choices=ESTIMATOR_MODES),
        _p("inputs", "str_list", "Cameras feeding the estimator, in weight order"),
        _p("active_camera", "str", "Single-star: the camera that drives the loop"),
        _p("weights", "float_list", "[-] multi-star (and rigid) base weights w~_i, one per input", min=0.0,
           read_only=False),
        _p("decay_s", "float", "[s] multi-star (and rigid) age decay constant tau_d", min=1e-6, read_only=False),
        _p("max_age_s", "float", "[s] an input whose latest frame is older is not used (its star is taken as lost): "
           "multi-star drops it, single-star holds; must exceed every input's longest frame interval "
           "1/min_rate_hz", 2.5, min=0.0, min_exclusive=True, max=3600.0, read_only=False),
        _p("correction_x_mm", "float", "[mm] rigid and kalman: focal-plane x of the point whose image error is output (the "
           "FSM makes it the centre of rotation); default 0 = the science field's centre for the grid layouts "
           "(set it for a custom science field)", 0.0, min=-1e5, max=1e5),
        _p("correction_y_mm", "float", "[mm] rigid: focal-plane y of the correction point (as correction_x_mm)",
           0.0, min=-1e5, max=1e5),
        _p("future_tolerance_s", "float", "[s] a received centroid stamped more than this ahead of the estimator's "
           "clock is rejected (clock skew between hosts belongs here)", 0.5, min=0.0, max=3600.0),
        _p("max_frame_gap", "int", "[-] a received centroid whose frame_seq jumps more than this past the camera's "
           "last accepted frame is rejected (three consecutive frames of a new sequence re-synchronise: a "
           "restarted camera)", 100, min=1, max=2 ** 31),
        # mode kalman (core/kalman.py): a linear Kalman filter over image translation, roll and their rates
        _p("gyro_aided", "bool", "kalman: predict between camera frames with the gyro's body rates (the scenario "
           "needs a gyro block); false: a constant-velocity model without a gyro", True),
        _p("kalman_translation_accel_mm_per_s2_per_sqrt_hz", "float", "[mm/s^2/sqrt(Hz)] kalman: white-acceleration "
           "noise density of the image translation (x and y; constant-velocity process noise; with a gyro the "
           "motion the gyro does not explain)", 0.01, min=0.0, max=1e6),
        _p("kalman_roll_accel_rad_per_s2_per_sqrt_hz", "float", "[rad/s^2/sqrt(Hz)] kalman: the same for the image "
           "roll about the boresight", 1e-4, min=0.0, max=1e3),
        _p("kalman_initial_translation_sigma_mm", "float", "[mm] kalman: prior sigma of the image translation at t = 0",
           1.0, min=0.0, min_exclusive=True, max=1e5),
        _p("kalman_initial_roll_sigma_rad", "float", "[rad] kalman: prior sigma of the image roll at t = 0", 0.01,
           min=0.0, min_exclusive=True, max=1.0),
        _p("kalman_initial_translation_rate_sigma_mm_per_s", "float", "[mm/s] kalman: prior sigma of the translation "
           "rate state (with a gyro: the rate the gyro's bias adds, on top of the gyro block's bias_sigma_rad_per_s)",
           1.0, min=0.0, min_exclusive=True, max=1e5),
        _p("kalman_initial_roll_rate_sigma_rad_per_s", "float", "[rad/s] kalman: the same for the roll rate state",
           0.01, min=0.0, min_exclusive=True, max=1e3),
    ),
    "fsm_controller": (
        _p("kp_x_rad_per_mm", "float", "[rad/mm] proportional gain, x loop (tilt)", min=0.0, read_only=False),
        _p("kp_y_rad_per_mm", "float", "[rad/mm] proportional gain, y loop (tip)", min=0.0, read_only=False),
        _p("ki_x_rad_per_mm_s", "float", "[rad/(mm s)] integral gain, x loop", min=0.0, read_only=False),
        _p("ki_y_rad_per_mm_s", "float", "[rad/(mm s)] integral gain, y loop", min=0.0, read_only=False),
        _p("gain_scale", "float", "[-] multiplies all four gains (GigaBIT: 180/610)", 1.0, min=0.0, read_only=False),
        _p("tau_s", "float", "[s] FSM first-order time constant", min=1e-6),
        _p("limit_rad", "float", "[rad] FSM angle limit (command is clipped; at most 0.2 rad, far beyond any FSM's "
           "stroke, so the fold geometry holds)", 0.1, min=0.0, max=0.2),
    ),
    "gyro": (
        _p("rate_hz", "float", "[Hz] gyro sample rate: samples at t_j = j / rate_hz, j >= 1, each the mean body rate "
           "over (t_{j-1}, t_j]", min=100.0, max=1000.0),
        _p("noise_density_rad_per_s_per_sqrt_hz", "float", "[rad/s/sqrt(Hz)] white rate noise density N (angle random "
           "walk N rad/sqrt(s)): per-sample sigma N sqrt(rate_hz)", 0.0, min=0.0, max=1.0),
        _p("noise_rad_per_s", "float", "[rad/s] white rate noise per sample, sigma (adds in quadrature to the "
           "density's; set one of the two)", 0.0, min=0.0, max=1.0),
        _p("bias_sigma_rad_per_s", "float", "[rad/s] turn-on bias per axis, drawn once from N(0, sigma^2) of the seed",
           0.0, min=0.0, max=1.0),
        _p("bias_walk_rad_per_s_per_sqrt_s", "float", "[rad/s/sqrt(s)] bias random walk (rate random walk K): the bias "
           "moves by N(0, K^2 / rate_hz) per sample", 0.0, min=0.0, max=1.0),
    ),
    # the roll actuator and its PI roll controller (core/roll.py): angles are image roll on the focal plane
    "roll_actuator": (
        _p("architecture", "str", "Where the actuator acts: derotator = rotates the science field only (a science-"
           "camera derotator; the guide stars do not see it); roll_stage = the gondola's roll stage takes the fine "
           "roll correction (the whole boresight turns: guide stars, roll star camera and science field)",
           "derotator", choices=("derotator", "roll_stage")),
        _p("bandwidth_hz", "float", "[Hz] first-order actuator bandwidth (time constant 1 / (2 pi bandwidth_hz))",
           10.0, min=0.0, min_exclusive=True, max=1e9),
        _p("range_rad", "float", "[rad] actuator travel, +/- (image roll on the focal plane; the command is clipped "
           "to it)", 0.01, min=0.0, min_exclusive=True, max=0.5),
        _p("rate_limit_rad_per_s", "float", "[rad/s] actuator slew-rate limit (image roll); 0 = none", 0.0,
           min=0.0, max=1e6),
        _p("resolution_rad", "float", "[rad] applied angle quantised to this step (image roll); 0 = none", 0.0,
           min=0.0, max=0.1),
        _p("noise_rad", "float", "[rad] white noise sigma on the applied angle per step (image roll; seeded stream "
           "roll_actuator); 0 = none", 0.0, min=0.0, max=0.1),
        _p("kp_rad_per_rad", "float", "[rad/rad] roll controller proportional gain (command per image-roll error)",
           0.0, min=0.0, max=1e3, read_only=False),
        _p("ki_rad_per_rad_s", "float", "[rad/(rad s)] roll controller integral gain", 20.0, min=0.0, max=1e6,
           read_only=False),
    ),
    # infrastructure nodes: they read the resolved scenario from scenario_file
    "recorder": (
        _p("scenario_file", "str", "Resolved scenario YAML of the run (cameras, steps, seed; stored in the bag)"),
        _p("bag_path", "str", "rosbag2 folder to create (must not exist)"),
    ),
    "lockstep_clock": (
        _p("scenario_file", "str", "Resolved scenario YAML of the run (published on /fgs/scenario)"),
        _p("connect_timeout_s", "float", "[s] give up when the graph is not connected by then", 60.0, min=0.1),
        _p("expect_recorder", "bool", "the graph has a recorder (false: a launch with record:=false; the run "
           "is then not paced by the recorder and leaves no bag)", True),
        _p("expect_viewer", "bool", "the graph has a Foxglove bridge (fgs run --foxglove): time starts once its "
           "subscriptions are connected too", False),
        _p("max_sim_s_per_wall_s", "float", "[sim-s per wall-s] lockstep: time goes at most this fast (fgs run "
           "--max-speed; 1: at the run's own pace, to watch it live); 0 = as fast as the graph goes", 0.0,
           min=0.0, max=1e6),
    ),
    "foxglove_bridge": (
        _p("scenario_file", "str", "Resolved scenario YAML of the run (its cameras; served on /fgs/scenario)"),
        _p("host", "str", "address the Foxglove WebSocket server listens on (0.0.0.0: every interface)",
           "127.0.0.1"),
        _p("port", "int", "[-] TCP port of the Foxglove WebSocket server (0: a free one, printed at the start)", 8765,
           min=0, max=65535),
    ),
}

SCENARIO_NODE_TYPES = tuple(FROM_SCENARIO)  # node types a scenario configures with a block
SCHEMA: dict[str, tuple[ParamSpec, ...]] = {t: FROM_SCENARIO.get(t, ()) + own for t, own in OWN.items()}
"""Every ROS parameter of every node type: the scenario settings it receives, then its own keys."""


def spec_table(node_type: str) -> dict[str, ParamSpec]:
    """``{name: ParamSpec}`` of every parameter of ``node_type`` (see :data:`SCHEMA`)."""
    return {p.name: p for p in SCHEMA[node_type]}


def own_table(node_type: str) -> dict[str, ParamSpec]:
    """``{name: ParamSpec}`` of the keys a scenario block of ``node_type`` may set (see :data:`OWN`)."""
    return {p.name: p for p in OWN[node_type]}


def resolve(node_type: str, values: dict[str, Any], *, keys=None) -> dict[str, Any]:
    """``values`` checked against ``node_type``'s table and completed with its defaults.

    Parameters
    ----------
    node_type : str
        A key of :data:`SCHEMA`.
    values : dict
        Parameter values; unknown names are ignored (callers pick their fields).
    keys : iterable of str, optional
        Only these parameters (default: every parameter of the type).

    Raises
    ------
    ValueError
        Naming the parameter and what was expected (a required one missing, a bad value).
    """
    table = spec_table(node_type)
    out = {}
    for key in (table if keys is None else keys):
        spec = table[key]
        if key in values:
            try:
                out[key] = spec.check(values[key])
            except ValueError as exc:
                raise ValueError(f"{node_type}.{key}: {exc}") from None
        elif spec.default is None:
            raise ValueError(f"{node_type}.{key}: required ({spec.description})")
        else:
            out[key] = list(spec.default) if isinstance(spec.default, list) else spec.default
    return out


def schema_fields(cls, node_type: str) -> tuple[str, ...]:
    """The fields of dataclass ``cls`` that are parameters of ``node_type`` (same name)."""
    table = spec_table(node_type)
    return tuple(f.name for f in dataclasses.fields(cls) if f.name in table)


def check_fields(obj, node_type: str) -> None:
    """Check a frozen parameter dataclass against the schema: every field that is a parameter of
    ``node_type`` must satisfy its spec (type, range, choices). Raises ``ValueError`` naming it."""
    table = spec_table(node_type)
    for name in schema_fields(type(obj), node_type):
        try:
            table[name].check(getattr(obj, name))
        except ValueError as exc:
            raise ValueError(f"{node_type}.{name}: {exc}") from None
