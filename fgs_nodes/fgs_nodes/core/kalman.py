"""Gyro-aided Kalman filter over the image motion: estimator mode ``kalman`` (issue 12).

State
-----
The image motion the gondola causes on the focal plane (the FSM's part excluded): the translation
and roll of :func:`fgs_nodes.core.estimator.rigid_fit` — a point ``p`` moves by about
``d(p) = T + ω J p`` with ``J p = (−p_y, p_x)`` — and their rates::

    s = [T_x, T_y, ω],   x = [s, v] = [T_x, T_y, ω, v_x, v_y, v_ω]      [mm, mm, rad, mm/s, mm/s, rad/s]

``T`` is the displacement of the boresight, ``ω`` the image roll about it (positive from +x towards
+y, empirical gain included: about ``−empirical_gain × δθ_z`` here).

Prediction (constant velocity, driven by the gyro)
--------------------------------------------------
Over an interval ``τ`` inside gyro sample ``j``'s interval, with ``ω̃_j`` its measured body rate::

    s' = s + τ (v + M_g ω̃_j),     v' = v,     M_g = −M,   M = ∂(T_x, T_y, ω)/∂δθ

``M`` maps the disturbance rotation vector to the state's image motion (:func:`image_jacobians`): the
boresight's ray-traced displacement and the roll of the equal-weight rigid fit of the displacements at
the inputs and the correction point, per small rotation about each body axis (central differences of
:meth:`~fgs_nodes.core.optics.OpticsPlant.displacement_mm`, the empirical gain included). For the 45°
fold of spec §3 it is, to first order in the field angle,
``T_x = G d δθ_y``, ``T_y = G d δθ_x``, ``ω = −G δθ_z`` (``G`` the empirical gain, ``d`` the FSM to
focal plane distance: 10.51 m/rad of translation for SuperBIT, 58.39 rad/rad of roll), which
:func:`image_jacobians` reproduces and a test checks. The gyro reads minus the rate of ``δθ``
(:mod:`fgs_nodes.core.gyro`), hence ``M_g = −M``. With a gyro the rate states ``v`` are the image
rate the gyro does not explain (its bias mapped: ``−M_g b``); without one (``gyro_aided: false``)
they are the image rate itself and ``M_g ω̃`` is absent: a plain constant-velocity model.

Process noise over ``τ`` (continuous white noise of the rates, so two steps of ``τ/2`` give exactly
one of ``τ``)::

    Q(τ) = [[Q_c τ³/3 + Σ_g τ², Q_c τ²/2], [Q_c τ²/2, Q_c τ]]
    Q_c  = diag(q_T², q_T², q_ω²) + K² M_g M_gᵀ,     Σ_g = σ_g² M_g M_gᵀ

``q_T``, ``q_ω`` the estimator's ``kalman_*_accel_*`` densities, ``K`` the gyro's bias random walk,
``σ_g`` its per-sample white noise (:attr:`GyroParams.sample_sigma_rad_per_s`; the rate noise of a
sample integrates to an angle error ``σ_g τ`` over ``τ``, treated as white within the sample).

Measurements, at their exposure time
------------------------------------
A frame of input ``i`` read out at step ``k`` averaged the plant's truth over its exposure, steps
``k_s .. k`` (``k − k_s = round(exposure_s / dt_s)``; 0 for an instantaneous frame). Its centroid is
``z = H_i s(t_m) + B_i ū + v``: ``H_i = A_i M⁻¹`` with ``A_i = ∂d(p_i)/∂δθ`` the plant's displacement
per rotation at the input's position (the rigid ``[[1, 0, −p_y], [0, 1, p_x]]`` but for the field
dependence of pitch and cross-pitch, ``1 + (y/d)²`` = 1.27 % more pitch motion at SuperBIT's FSCs
than on axis, which a rigid model would turn into a translation error at the correction point),
``t_m = (t_{k_s} + t_k)/2`` the exposure's mid time (the mean of a motion linear in time over the
exposure's samples), ``B_i`` the FSM Jacobian at the input (:meth:`OpticsPlant.jacobian_mm_per_rad`,
the boresight's for the uniform projection), ``ū`` the mean applied FSM angles over the exposure
(the filter keeps each step's), ``v ~ N(0, r_i I)``, ``r_i = (σ_i · pixel_mm)²`` from the
camera's block, ``σ_i`` its centroid noise (``noise_px``, or the photometric model's:
``CameraParams.centroid_noise_px``). The update is the Joseph form.

Frame ages are handled exactly by keeping a short history and re-filtering (not the approximate
Alonso/Larsen delayed-measurement gain): the filter holds a checkpoint ``(t, x, P)`` and the time-
ordered events after it (gyro samples and measurements), with the state after each. A measurement
stamped in the past is inserted at its time ``t_m`` and every later event is re-applied, which gives
exactly the estimate of a filter that received every event in time order. Likewise a gyro sample
that arrives after a measurement inside its interval (which was propagated with the previous sample's
rate, held) re-filters from the interval's start. The checkpoint moves up to ``max exposure + dt``
behind the newest step (and never past the last gyro sample), so the history stays a few events
long. Times are integer nanoseconds (:mod:`fgs_nodes.core.timebase`), so equal times are equal.

Output
------
The image error at the correction point ``c`` now, FSM included: ``ĉ = H_c ŝ(t_k) + B_c u_k`` (``H_c = A_c M⁻¹``; the
state extrapolated from the latest event with the held gyro rate), which the controller drives to
zero, like ``rigid``; the roll estimate is ``ŝ_ω`` (the gondola's image roll; the FSM, nearly a
translation, is not in it).

Everything here is a mutable :class:`KalmanFilter` object with no I/O; the engine and the estimator node
feed it the same calls in the same order (per step: the step's gyro samples, the step's FSM state, the
step's frames sorted by :func:`frame_order`), so they agree to the bit. Its arithmetic (prediction,
update, the gyro's image rate, the output) is written out as sums of elementwise terms in a fixed order,
no BLAS or LAPACK: on Python floats in the filter (:func:`_predict_py`, :func:`_update_py`, a few times
faster than numpy on 6 × 6 arrays), on arrays with a trailing batch axis in :func:`predict_state`,
:func:`predict_covariance` and :func:`update_xp`, the same operations in the same order, which the batched
engine's filters use (:mod:`fgs_nodes.core.batch_kalman`); so the batched engine's kalman points agree
with the engine to the bit as well, on every CPU. The update inverts the 2 × 2 innovation covariance by
its adjugate and applies the Joseph form as two rank-2 corrections (:func:`update_xp`).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Mapping, NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from .camera import delay_steps
from .gyro import GyroParams, sample_ns, samples_through_ns
from .optics import OpticsParams, OpticsPlant
from .params import check_fields, resolve, schema_fields
from .timebase import ns_from_s

NX = 6                       # state size
MIN_NOISE_PX = 1e-6          # [px] measurement sigma floor (a noise-free camera still gets a non-singular update)
JACOBIAN_STEP_RAD = 1e-6     # [rad] central-difference step of the image-motion Jacobians


@dataclass(frozen=True)
class KalmanParams:
    """The ``kalman`` keys of the ``estimator`` block (units, defaults and ranges in the schema).

    Attributes
    ----------
    gyro_aided : bool
    kalman_translation_accel_mm_per_s2_per_sqrt_hz : float
        [mm/s²/√Hz] ``q_T``.
    kalman_roll_accel_rad_per_s2_per_sqrt_hz : float
        [rad/s²/√Hz] ``q_ω``.
    kalman_initial_translation_sigma_mm, kalman_initial_roll_sigma_rad : float
        [mm], [rad] prior sigmas of ``T`` and ``ω``.
    kalman_initial_translation_rate_sigma_mm_per_s, kalman_initial_roll_rate_sigma_rad_per_s : float
        [mm/s], [rad/s] prior sigmas of the rate states.
    """

    gyro_aided: bool
    kalman_translation_accel_mm_per_s2_per_sqrt_hz: float
    kalman_roll_accel_rad_per_s2_per_sqrt_hz: float
    kalman_initial_translation_sigma_mm: float
    kalman_initial_roll_sigma_rad: float
    kalman_initial_translation_rate_sigma_mm_per_s: float
    kalman_initial_roll_rate_sigma_rad_per_s: float

    def __post_init__(self) -> None:
        check_fields(self, "estimator")

    @classmethod
    def from_params(cls, p: dict) -> "KalmanParams":
        """From an ``estimator`` block (missing keys take the schema's defaults)."""
        return cls(**resolve("estimator", p, keys=schema_fields(cls, "estimator")))


def rigid_matrix(x_mm: float, y_mm: float) -> NDArray[np.float64]:
    """``H(p)`` (2, 3): the rigid motion ``(T_x, T_y, ω)`` to the displacement at ``p = (x_mm, y_mm)``,
    ``d = T + ω (−p_y, p_x)``."""
    return np.array([[1.0, 0.0, -float(y_mm)], [0.0, 1.0, float(x_mm)]])


def image_jacobians(optics: OpticsParams, points_mm: ArrayLike2
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The plant's linear image motion: the state's definition, and each point's motion per disturbance
    rotation and per FSM angle (central differences of the ray trace, empirical gain included).

    Parameters
    ----------
    optics : OpticsParams
    points_mm : array_like, shape (N, 2)
        [mm] focal-plane points (the filter's inputs and the correction point). Fewer than two distinct
        points do not fix the roll: then four points 1 mm around the first are added for its fit.

    Returns
    -------
    sky_per_attitude : ndarray, shape (3, 3)
        ``M[:, q] = ∂(T_x, T_y, ω)/∂δθ_q`` [mm/rad, mm/rad, rad/rad] for a rotation about body axis ``q``
        (pitch, cross-pitch, roll): ``T`` the boresight's displacement, ``ω`` the roll of the equal-weight
        :func:`~fgs_nodes.core.estimator.rigid_fit` to the points' displacements.
    attitude_mm_per_rad : ndarray, shape (N, 2, 3)
        ``A[n] = ∂(x, y)/∂δθ`` [mm/rad] at each point (field dependence included).
    fsm_mm_per_rad : ndarray, shape (N, 2, 2)
        ``B[n] = ∂(x, y)/∂(tip, tilt)`` [mm/rad] at each point (the boresight's everywhere for the uniform
        projection).
    """
    from .estimator import MIN_SPREAD_MM, rigid_fit
    pts = np.atleast_2d(np.asarray(points_mm, float)).reshape(-1, 2)
    n = len(pts)
    fit_pts = pts
    if np.sqrt(np.mean(np.sum((pts - pts.mean(axis=0)) ** 2, axis=1))) <= MIN_SPREAD_MM:
        fit_pts = np.vstack([pts, pts[0] + np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])])
    traced = np.vstack([fit_pts, np.zeros((1, 2))])          # ... and the boresight, last
    plant = OpticsPlant(optics, traced)
    h = JACOBIAN_STEP_RAD
    a = np.zeros((len(traced), 2, 3))
    for q in range(3):
        e = np.zeros(3)
        e[q] = h
        a[:, :, q] = (plant.displacement_mm(e, 0.0, 0.0) - plant.displacement_mm(-e, 0.0, 0.0)) / (2.0 * h)
    roll = [rigid_fit([tuple(p) for p in fit_pts], [tuple(v) for v in a[:len(fit_pts), :, q]],
                      [1.0] * len(fit_pts)).roll_rad for q in range(3)]
    sky = np.vstack([a[-1], np.array(roll)[None, :]])
    if optics.projection == "uniform":
        fsm = np.broadcast_to(plant.boresight_jacobian_mm_per_rad, (n, 2, 2)).copy()
    else:
        fsm = plant.jacobian_mm_per_rad(pts)
    return sky, a[:n], fsm


ArrayLike2 = Sequence  # (N, 2) points


class KalmanModel(NamedTuple):
    """Everything the filter needs, fixed for the run (built by :func:`kalman_model`).

    Attributes
    ----------
    image_per_body : ndarray, shape (3, 3)
        ``M_g = −M`` [mm/rad, mm/rad, rad/rad]: image motion per body rotation (zero without a gyro).
    sky_per_attitude : ndarray, shape (3, 3)
        ``M`` (:func:`image_jacobians`).
    h : ndarray, shape (I, 2, 3)
        ``H_i = A_i M⁻¹`` per input (the rigid ``[[1, 0, -p_y], [0, 1, p_x]]`` to within the field dependence).
    fsm : ndarray, shape (I, 2, 2)
        ``B_i`` [mm/rad] per input.
    h_c : ndarray, shape (2, 3)
        ``H_c = A_c M⁻¹`` at the correction point.
    fsm_c : ndarray, shape (2, 2)
        ``B_c`` [mm/rad] at the correction point.
    r_mm2 : ndarray, shape (I,)
        [mm²] measurement variance per input and axis.
    q_c : ndarray, shape (3, 3)
        ``Q_c`` [(mm or rad)²/s³].
    q_gyro : ndarray, shape (3, 3)
        ``Σ_g`` [(mm or rad)²/s²].
    p0 : ndarray, shape (6, 6)
        Prior covariance.
    positions_mm : ndarray, shape (I, 2)
    dt_s : float
    gyro : GyroParams or None
        The gyro whose samples drive the prediction (None: constant-velocity model).
    max_exposure_steps : int
        [-] longest input exposure in steps (how far back a frame's samples reach).
    horizon_ns : int
        [ns] how far behind the newest step the checkpoint stays.
    """

    image_per_body: NDArray[np.float64]
    sky_per_attitude: NDArray[np.float64]
    h: NDArray[np.float64]
    fsm: NDArray[np.float64]
    h_c: NDArray[np.float64]
    fsm_c: NDArray[np.float64]
    r_mm2: NDArray[np.float64]
    q_c: NDArray[np.float64]
    q_gyro: NDArray[np.float64]
    p0: NDArray[np.float64]
    positions_mm: NDArray[np.float64]
    dt_s: float
    gyro: GyroParams | None
    max_exposure_steps: int
    horizon_ns: int


def kalman_model(kp: KalmanParams, inputs: Sequence[str], cameras: Mapping, correction_mm: tuple[float, float],
                 optics: OpticsParams, gyro: GyroParams | None, dt_s: float) -> KalmanModel:
    """Build the filter's model (module docstring) from the scenario's blocks.

    Parameters
    ----------
    kp : KalmanParams
    inputs : sequence of str
        The estimator's inputs, in order.
    cameras : mapping
        ``{name: CameraParams}`` holding every input (position, pixel, noise, exposure).
    correction_mm : (float, float)
        [mm] the correction point ``c``.
    optics : OpticsParams
        The plant's (``optics_plant`` block).
    gyro : GyroParams or None
        The gyro block's, when ``kp.gyro_aided``.
    dt_s : float
        [s] plant step.
    """
    if kp.gyro_aided and gyro is None:
        raise ValueError("estimator: mode kalman with gyro_aided needs the gyro block's parameters")
    cams = [cameras[n] for n in inputs]
    pos = np.array([(c.position_x_mm, c.position_y_mm) for c in cams], dtype=float).reshape(-1, 2)
    pts = np.vstack([pos, np.asarray(correction_mm, float).reshape(1, 2)])
    sky, att, fsm = image_jacobians(optics, pts)
    if not np.linalg.cond(sky) < 1e12:
        raise ValueError(f"estimator: mode kalman: the plant's image motion per rotation is singular ({sky.tolist()}): "
                         "some rotation moves no point of the focal plane")
    h = att @ np.linalg.inv(sky)   # (I + 1, 2, 3): each point's motion per state (T_x, T_y, ω)
    g = gyro if kp.gyro_aided else None
    m_g = -sky if g is not None else np.zeros((3, 3))
    q_c = np.diag([kp.kalman_translation_accel_mm_per_s2_per_sqrt_hz ** 2] * 2
                  + [kp.kalman_roll_accel_rad_per_s2_per_sqrt_hz ** 2])
    q_gyro = np.zeros((3, 3))
    p0_v = np.diag([kp.kalman_initial_translation_rate_sigma_mm_per_s ** 2] * 2
                   + [kp.kalman_initial_roll_rate_sigma_rad_per_s ** 2])
    if g is not None:
        mm = m_g @ m_g.T
        q_c = q_c + g.bias_walk_rad_per_s_per_sqrt_s ** 2 * mm
        q_gyro = g.sample_sigma_rad_per_s ** 2 * mm
        p0_v = p0_v + g.bias_sigma_rad_per_s ** 2 * mm
    p0 = np.zeros((NX, NX))
    p0[:3, :3] = np.diag([kp.kalman_initial_translation_sigma_mm ** 2] * 2 + [kp.kalman_initial_roll_sigma_rad ** 2])
    p0[3:, 3:] = p0_v
    r = np.array([(max(c.centroid_noise_px, MIN_NOISE_PX) * c.pixel_mm) ** 2 for c in cams], dtype=float)
    # steps a frame's exposure reaches back from its publication: the exposure, plus the latency (stamp to
    # publication, one step of slack) of a camera with one
    max_exp = max((int(round(c.exposure_s / dt_s)) + (delay_steps(c, dt_s) + 1 if c.latency_s > 0 else 0)
                   for c in cams), default=0)
    horizon = ns_from_s((max_exp + 1) * dt_s)
    return KalmanModel(m_g, sky, h[:-1], fsm[:-1], h[-1], fsm[-1], r, q_c, q_gyro, p0, pos, float(dt_s), g,
                       max_exp, horizon)


def process_noise(model: KalmanModel, tau_s: float) -> NDArray[np.float64]:
    """``Q(τ)`` (6, 6) of the module docstring."""
    q = np.empty((NX, NX))
    t2 = tau_s * tau_s
    q[:3, :3] = model.q_c * (t2 * tau_s / 3.0) + model.q_gyro * t2
    q[:3, 3:] = q[3:, :3] = model.q_c * (t2 / 2.0)
    q[3:, 3:] = model.q_c * tau_s
    return q


def _swap(xp, a):
    return xp.swapaxes(a, 0, 1)


# The filter's arithmetic on arrays whose trailing axes are a batch of points (x (6, ...), P (6, 6, ...)): every
# product written out as sums of elementwise terms in a fixed order (no BLAS, no LAPACK), so each point of a batch
# rounds as one point does, on every CPU; _predict_py and _update_py do the same operations on floats for one point.
# The batch axis last keeps numpy's inner loops long.

def gyro_drift(image_per_body, rate_rad_s):
    """``M_g ω̃`` (3, ...): the image motion rate a gyro rate explains, ``image_per_body`` (3, 3, ...) times
    ``rate_rad_s`` (3, ...)."""
    m, w = image_per_body, rate_rad_s
    return m[:, 0] * w[0] + m[:, 1] * w[1] + m[:, 2] * w[2]


def predict_state(xp, x, tau_s, drift):
    """The state part of :func:`predict`: ``x`` (6, ...) by ``tau_s`` (...) [s] with ``drift = M_g ω̃`` (3, ...)
    (None: no gyro)."""
    v = x[3:]
    d = v if drift is None else v + drift
    return xp.concatenate([x[:3] + tau_s * d, v], axis=0)


def predict_covariance(xp, q_c, q_gyro, p, tau_s):
    """The covariance part of :func:`predict`: ``F P Fᵀ + Q(τ)`` symmetrised, ``p`` (6, 6, ...), ``q_c`` and
    ``q_gyro`` (3, 3, ...), ``tau_s`` (...) [s]."""
    return predict_covariance_q(xp, p, tau_s, process_noise_xp(q_c, q_gyro, tau_s))


def process_noise_xp(q_c, q_gyro, tau_s):
    """``Q(τ)``'s blocks for :func:`predict_covariance_q`: ``(Q_pp, Q_pv, Q_vv)`` (3, 3, ...) of ``q_c`` and
    ``q_gyro`` (3, 3, ...), ``tau_s`` (...) [s] (what depends on τ alone, kept by a caller whose τ repeats)."""
    tt = tau_s
    t2 = tt * tt
    return q_c * (t2 * tt / 3.0) + q_gyro * t2, q_c * (t2 / 2.0), q_c * tt


def predict_covariance_q(xp, p, tau_s, q):
    """:func:`predict_covariance` with ``Q(τ)``'s blocks ``q`` made ahead (:func:`process_noise_xp` of the same
    ``tau_s``)."""
    tt = tau_s
    q_pp, qb, q_vv = q
    a, b, c = p[:3, :3], p[:3, 3:], p[3:, 3:]
    t2 = tt * tt
    bc = b + tt * c
    top = xp.concatenate([a + tt * (b + _swap(xp, b)) + t2 * c + q_pp, bc + qb], axis=1)
    bottom = xp.concatenate([_swap(xp, bc) + qb, c + q_vv], axis=1)
    out = xp.concatenate([top, bottom], axis=0)
    return 0.5 * (out + _swap(xp, out))


def update_xp(xp, x, p, z, h_pos, r):
    """:func:`update` over trailing batch axes: ``x`` (6, ...), ``p`` (6, 6, ...), ``z`` (2, ...), ``h_pos``
    (2, 3, ...), ``r`` (...): ``K = P Hᵀ S⁻¹`` with the 2 × 2 ``S`` inverted by its adjugate, then the Joseph form
    ``A P Aᵀ + r K Kᵀ`` (``A = I − K H``) as two rank-2 corrections, ``AP = P − K (HP)`` and
    ``AP Aᵀ = AP − (AP Hᵀ) Kᵀ``."""
    h = h_pos
    hr = (h[None, :, 0], h[None, :, 1], h[None, :, 2])                     # (1, 2, ...) each
    pht = p[:, 0:1] * hr[0] + p[:, 1:2] * hr[1] + p[:, 2:3] * hr[2]         # (6, 2, ...): P Hᵀ
    s = h[:, 0:1] * pht[None, 0] + h[:, 1:2] * pht[None, 1] + h[:, 2:3] * pht[None, 2]   # (2, 2, ...)
    s00, s11 = s[0, 0] + r, s[1, 1] + r
    s01, s10 = s[0, 1], s[1, 0]
    det = s00 * s11 - s01 * s10
    p0, p1 = pht[:, 0], pht[:, 1]                                           # (6, ...): P Hᵀ's columns, HP's rows
    k0 = (p0 * s11 - p1 * s10) / det
    k1 = (p1 * s00 - p0 * s01) / det
    inn = z - (h[:, 0] * x[0] + h[:, 1] * x[1] + h[:, 2] * x[2])
    x = x + (k0 * inn[0] + k1 * inn[1])
    k0c, k1c, k0r, k1r = k0[:, None], k1[:, None], k0[None], k1[None]
    ap = p - (k0c * p0[None] + k1c * p1[None])
    aph = ap[:, 0:1] * hr[0] + ap[:, 1:2] * hr[1] + ap[:, 2:3] * hr[2]      # (6, 2, ...)
    apa = ap - (aph[:, 0:1] * k0r + aph[:, 1:2] * k1r)
    out = apa + r * (k0c * k0r + k1c * k1r)
    return x, 0.5 * (out + _swap(xp, out))


def correction_error(h_c, fsm_c, x, u):
    """``H_c ŝ + B_c u`` (2, ...) [mm]: the image error at the correction point, ``h_c`` (2, 3, ...), ``fsm_c``
    (2, 2, ...), the state ``x`` (6, ...), the FSM angles ``u`` (2, ...) [rad]."""
    return (h_c[:, 0] * x[0] + h_c[:, 1] * x[1] + h_c[:, 2] * x[2]) + (fsm_c[:, 0] * u[0] + fsm_c[:, 1] * u[1])


def fsm_part(fsm, u):
    """``B u`` (2, ...) [mm]: an input's image motion from the FSM angles ``u`` (2, ...), ``fsm`` (2, 2, ...)."""
    return fsm[:, 0] * u[0] + fsm[:, 1] * u[1]


def predict(model: KalmanModel, x: NDArray[np.float64], p: NDArray[np.float64], tau_s: float,
            rate_rad_s: NDArray[np.float64] | None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Propagate ``(x, P)`` by ``τ`` [s] with the gyro rate ``rate_rad_s`` (3,) held over it (None: no gyro)."""
    tau = np.asarray(float(tau_s))
    drift = None if rate_rad_s is None else gyro_drift(model.image_per_body, np.asarray(rate_rad_s, float))
    return predict_state(np, np.asarray(x, float), tau, drift), predict_covariance(np, model.q_c, model.q_gyro,
                                                                                   np.asarray(p, float), tau)


def update(x: NDArray[np.float64], p: NDArray[np.float64], z: NDArray[np.float64], h_pos: NDArray[np.float64],
           r: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Measurement update (Joseph form) with ``z = [H_pos, 0] x + v``, ``v ~ N(0, r I)`` (:func:`update_xp`).

    Parameters
    ----------
    x, p : ndarray, shapes (6,), (6, 6)
    z : ndarray, shape (2,)
    h_pos : ndarray, shape (2, 3)
        The measurement matrix's position block (the rates are not measured).
    r : float
        Variance of each component of ``v``.
    """
    return update_xp(np, np.asarray(x, float), np.asarray(p, float), np.asarray(z, float), np.asarray(h_pos, float),
                     np.asarray(float(r)))


def _predict_state_py(x, tau, drift):
    """:func:`predict_state` of one point on Python floats (a list of 6; ``drift`` None without a gyro)."""
    v = x[3:]
    d = v if drift is None else [v[0] + drift[0], v[1] + drift[1], v[2] + drift[2]]
    return [x[0] + tau * d[0], x[1] + tau * d[1], x[2] + tau * d[2], v[0], v[1], v[2]]


def _predict_py(qc, qg, x, p, tau, drift):
    """:func:`predict_state` and :func:`predict_covariance` of one point on Python floats (lists): the same operations
    in the same order, hence the same bits, several times faster than numpy on 6 × 6 arrays."""
    xn = _predict_state_py(x, tau, drift)
    t2 = tau * tau
    t3 = t2 * tau / 3.0
    h2 = t2 / 2.0
    out = [[0.0] * 6 for _ in range(6)]
    for i in range(3):
        pi, pc, qci, qgi = p[i], p[3 + i], qc[i], qg[i]
        oi, oc = out[i], out[3 + i]
        for j in range(3):
            oi[j] = pi[j] + tau * (pi[3 + j] + p[j][3 + i]) + t2 * pc[3 + j] + (qci[j] * t3 + qgi[j] * t2)
            oi[3 + j] = pi[3 + j] + tau * pc[3 + j] + qci[j] * h2
            oc[j] = p[j][3 + i] + tau * p[3 + j][3 + i] + qci[j] * h2
            oc[3 + j] = pc[3 + j] + qci[j] * tau
    return xn, [[0.5 * (out[i][j] + out[j][i]) for j in range(6)] for i in range(6)]


def _update_py(x, p, z, h, r):
    """:func:`update_xp` of one point on Python floats (lists): the same operations in the same order."""
    h0, h1 = h
    pht = [((pa[0] * h0[0] + pa[1] * h0[1]) + pa[2] * h0[2], (pa[0] * h1[0] + pa[1] * h1[1]) + pa[2] * h1[2])
           for pa in p]
    s00 = (h0[0] * pht[0][0] + h0[1] * pht[1][0]) + h0[2] * pht[2][0] + r
    s01 = (h0[0] * pht[0][1] + h0[1] * pht[1][1]) + h0[2] * pht[2][1]
    s10 = (h1[0] * pht[0][0] + h1[1] * pht[1][0]) + h1[2] * pht[2][0]
    s11 = (h1[0] * pht[0][1] + h1[1] * pht[1][1]) + h1[2] * pht[2][1] + r
    det = s00 * s11 - s01 * s10
    k0 = [(a * s11 - b * s10) / det for a, b in pht]
    k1 = [(b * s00 - a * s01) / det for a, b in pht]
    i0 = z[0] - ((h0[0] * x[0] + h0[1] * x[1]) + h0[2] * x[2])
    i1 = z[1] - ((h1[0] * x[0] + h1[1] * x[1]) + h1[2] * x[2])
    xn = [x[a] + (k0[a] * i0 + k1[a] * i1) for a in range(6)]
    ap = [[p[a][b] - (k0[a] * pht[b][0] + k1[a] * pht[b][1]) for b in range(6)] for a in range(6)]
    aph = [((r_[0] * h0[0] + r_[1] * h0[1]) + r_[2] * h0[2], (r_[0] * h1[0] + r_[1] * h1[1]) + r_[2] * h1[2])
           for r_ in ap]
    out = [[ap[a][b] - (aph[a][0] * k0[b] + aph[a][1] * k1[b]) + r * (k0[a] * k0[b] + k1[a] * k1[b])
            for b in range(6)] for a in range(6)]
    return xn, [[0.5 * (out[a][b] + out[b][a]) for b in range(6)] for a in range(6)]


class Frame(NamedTuple):
    """One camera frame for the filter (a valid centroid of an input)."""

    input_index: int     # [-] index into the estimator's inputs
    frame_seq: int       # [-]
    x_mm: float          # [mm] centroid, focal-plane axes
    y_mm: float          # [mm]
    exposure_s: float    # [s] exposure length (0: an instantaneous sample at the readout step)
    latency_steps: int = 0   # [steps] publication step minus readout step (the camera's readout and processing)


def frame_order(frames: Sequence[Frame]) -> list[Frame]:
    """The order the filter takes one step's frames in: by exposure length (longest first: earliest mid
    time), input, frame sequence — whatever order they were received in."""
    return sorted(frames, key=lambda f: (-f.latency_steps, -f.exposure_s, f.input_index, f.frame_seq))


_GYRO, _MEAS = 0, 1


class KalmanFilter:
    """The filter with its short history (module docstring). Per step ``k``, call :meth:`add_gyro` for each
    new sample in order, :meth:`set_fsm`, :meth:`add_frames`, then read :meth:`output`.

    Parameters
    ----------
    model : KalmanModel
    """

    def __init__(self, model: KalmanModel):
        self.model = model
        # the state as Python floats: x a list of 6, P a list of 6 rows (_predict_py, _update_py)
        self._cp = (0, [0.0] * NX, model.p0.tolist())    # checkpoint (t_ns, x, P)
        self._keys: list[tuple] = []                     # events after it: (t_ns, kind, seq)
        self._events: list[tuple] = []                   # payloads: gyro -> (), measurement -> (z, H_pos, r)
        self._nodes: list[tuple] = []                    # (x, P) after each event
        self._rates: dict[int, list[float]] = {}         # M_g ω̃ of each gyro sample kept
        self._mg, self._qc, self._qg = model.image_per_body.tolist(), model.q_c.tolist(), model.q_gyro.tolist()
        self._h, self._fsm_in = model.h.tolist(), model.fsm.tolist()
        self._last_j = 0
        self._fsm: dict[int, tuple[float, float]] = {}
        self._k = 0
        self._seq = 0
        self.n_updates = 0                               # measurements applied so far

    # -------------------------------------------------------------- inputs

    def add_gyro(self, j: int, rate_rad_s) -> None:
        """Gyro sample ``j`` (the next one: ``j`` = last + 1) with its measured rate (3,) [rad/s]."""
        g = self.model.gyro
        if g is None:
            return
        if j != self._last_j + 1:
            raise ValueError(f"gyro sample {j} after {self._last_j}: samples must come in order, none missing")
        w0, w1, w2 = np.asarray(rate_rad_s, float).reshape(3).tolist()
        self._rates[j] = [(m[0] * w0 + m[1] * w1) + m[2] * w2 for m in self._mg]   # gyro_drift
        start_ns = sample_ns(g, j - 1)
        self._last_j = j
        first = bisect.bisect_right(self._keys, (start_ns, 2, math.inf))   # first event after the interval start
        key = (sample_ns(g, j), _GYRO, j)
        i = bisect.bisect_right(self._keys, key)
        self._keys.insert(i, key)
        self._events.insert(i, ())
        self._nodes.insert(i, None)
        self._refilter(min(first, i))

    def set_fsm(self, k: int, tip_rad: float, tilt_rad: float) -> None:
        """The FSM angles [rad] the plant applied at step ``k`` (``u_k``); step ``k`` becomes the current one."""
        self._fsm[k] = (float(tip_rad), float(tilt_rad))
        self._k = max(self._k, k)
        for old in [s for s in self._fsm if s < self._k - self.model.max_exposure_steps - 1]:
            del self._fsm[old]

    def add_frames(self, k: int, frames: Sequence[Frame]) -> None:
        """The valid frames published at step ``k`` (read out at ``k - latency_steps``), applied at their
        exposure times in :func:`frame_order`."""
        m = self.model
        for f in frame_order(frames):
            k_r = k - f.latency_steps
            back = int(round(f.exposure_s / m.dt_s))
            ks = k_r - back
            ux = uy = 0.0
            for s in range(ks, k_r + 1):   # the mean applied angles, summed in step order
                tip, tilt = self._fsm.get(s, (0.0, 0.0))
                ux, uy = ux + tip, uy + tilt
            n = float(k_r + 1 - ks)
            u0, u1 = ux / n, uy / n
            i = f.input_index
            b = self._fsm_in[i]
            z = (float(f.x_mm) - (b[0][0] * u0 + b[0][1] * u1),    # fsm_part
                 float(f.y_mm) - (b[1][0] * u0 + b[1][1] * u1))
            t_ns = max(ns_from_s(0.5 * (ks + k_r) * m.dt_s), self._cp[0])   # never before the checkpoint
            self._seq += 1
            key = (t_ns, _MEAS, self._seq)
            at = bisect.bisect_right(self._keys, key)
            self._keys.insert(at, key)
            self._events.insert(at, (z, self._h[i], float(m.r_mm2[i])))
            self._nodes.insert(at, None)
            self._refilter(at)
            self.n_updates += 1
        self._prune(ns_from_s(k * m.dt_s))

    # -------------------------------------------------------------- outputs

    def state_at(self, t_ns: int) -> NDArray[np.float64]:
        """The state (6,) at ``t_ns`` from the latest event at or before it (rate held beyond the last sample)."""
        i = bisect.bisect_right(self._keys, (t_ns, 2, math.inf)) - 1
        t0, x = (self._keys[i][0], self._nodes[i][0]) if i >= 0 else (self._cp[0], self._cp[1])
        if t_ns > t0:
            x = self._propagate_state(x, t0, t_ns)
        return np.array(x)

    def covariance(self) -> NDArray[np.float64]:
        """The covariance (6, 6) after the latest event."""
        return np.array(self._nodes[-1][1] if self._nodes else self._cp[2])

    def output(self, t_s: float) -> tuple[float, float, float]:
        """``(x_mm, y_mm, roll_rad)``: the image error at the correction point at ``t_s`` [s], FSM included
        (the current step's angles), and the image roll estimate."""
        m = self.model
        x = self.state_at(ns_from_s(t_s)).tolist()
        u0, u1 = self._fsm.get(self._k, (0.0, 0.0))
        e = [((h[0] * x[0] + h[1] * x[1]) + h[2] * x[2]) + (f[0] * u0 + f[1] * u1)    # correction_error
             for h, f in zip(m.h_c.tolist(), m.fsm_c.tolist())]
        return e[0], e[1], x[2]

    # -------------------------------------------------------------- internals

    def _rate_at(self, t_ns: int) -> list[float] | None:
        """The image rate ``M_g ω̃`` (:func:`gyro_drift`) of the gyro sample whose interval ends at or after ``t_ns``
        (the last sample's beyond it; zero before any; None without a gyro)."""
        g = self.model.gyro
        if g is None:
            return None
        if not self._last_j:
            return [0.0, 0.0, 0.0]
        j = samples_through_ns(g, t_ns - 1) + 1
        return self._rates[min(j, self._last_j)]

    def _propagate(self, x, p, t0_ns: int, t1_ns: int):
        return _predict_py(self._qc, self._qg, x, p, (t1_ns - t0_ns) * 1e-9, self._rate_at(t1_ns))

    def _propagate_state(self, x, t0_ns: int, t1_ns: int) -> list[float]:
        """The state part of :meth:`_propagate` alone (:func:`predict_state`)."""
        return _predict_state_py(x, (t1_ns - t0_ns) * 1e-9, self._rate_at(t1_ns))

    def _refilter(self, start: int) -> None:
        """Re-apply the events from index ``start`` on, from the state just before it."""
        if start > 0:
            t, (x, p) = self._keys[start - 1][0], self._nodes[start - 1]
        else:
            t, x, p = self._cp
        for i in range(start, len(self._keys)):
            t1 = self._keys[i][0]
            if t1 > t:
                x, p = self._propagate(x, p, t, t1)
                t = t1
            if self._keys[i][1] == _MEAS:
                z, h, r = self._events[i]
                x, p = _update_py(x, p, z, h, r)
            self._nodes[i] = (x, p)

    def _prune(self, now_ns: int) -> None:
        """Fold the events older than the horizon (and not after the last gyro sample) into the checkpoint."""
        m = self.model
        limit = now_ns - m.horizon_ns
        if m.gyro is not None:
            limit = min(limit, sample_ns(m.gyro, self._last_j))
        i = bisect.bisect_right(self._keys, (limit, 2, math.inf)) - 1
        if i < 0:
            return
        x, p = self._nodes[i]
        self._cp = (self._keys[i][0], x, p)
        del self._keys[:i + 1], self._events[:i + 1], self._nodes[:i + 1]
        if m.gyro is not None:
            keep = samples_through_ns(m.gyro, self._cp[0] - 1) + 1   # the sample whose interval holds the checkpoint
            for j in [j for j in self._rates if j < keep and j != self._last_j]:
                del self._rates[j]


def filter_from_blocks(estimator: Mapping, cameras: Mapping, optics: Mapping, gyro: Mapping | None,
                       dt_s: float) -> KalmanFilter:
    """A new :class:`KalmanFilter` from the scenario's blocks: the one builder of the engine and the estimator
    node (so both start from the same model, bit for bit).

    Parameters
    ----------
    estimator : mapping
        The ``estimator`` block (``mode: kalman``).
    cameras : mapping
        ``{name: CameraParams}`` holding every input.
    optics : mapping
        The ``optics_plant`` block.
    gyro : mapping or None
        The ``gyro`` block (used when ``gyro_aided``).
    dt_s : float
        [s] plant step.
    """
    kp = KalmanParams.from_params(dict(estimator))
    gp = GyroParams.from_params(dict(gyro)) if (kp.gyro_aided and gyro is not None) else None
    model = kalman_model(kp, list(estimator["inputs"]), cameras,
                         (float(estimator.get("correction_x_mm", 0.0)), float(estimator.get("correction_y_mm", 0.0))),
                         OpticsParams.from_params(dict(optics)), gp, dt_s)
    return KalmanFilter(model)
