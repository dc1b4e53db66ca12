"""Batched reference engine: one run advances ``B`` scenario points together.

Every per-point state is an array with a leading batch axis: the attitude, the plant, the cameras' integration
and readout, the guider's modes as a masked state machine, the estimator's holds and weights (single, multi
and rigid in one batch, each point its own mode), the Kalman filter (:class:`.batch_kalman.KalmanBatch`: each
point's filter, its events on slots shared by the batch), the PI controller and the FSM. What does not depend
on the loop is made ahead for the whole run: every frame's schedule, draws and budget
(:meth:`.batch_camera.CameraBatch.frames`), hence the held stamps, every input's age and weight, the steps at
which a shutter is open or a frame is read out; a step then costs a few dozen array operations, the truth
traced only where a shutter is open. A block of steps runs first on the assumption that every frame is valid
and no command reaches its limit (no masks, no anti-wind-up test; checked at the block's end for all its
frames and commands at once, the block run again test by test where not), and what equals for points of one
attitude and one geometry (the rotation, the rotated rays, the science stars' products with ``Cᵀ v`` for ``v``
= ``n_fp``, ``e_x``, ``e_y``) is made once per such group. The step is the scalar engine's
(:func:`fgs_nodes.core.engine.run`, the same order: disturbance → plant → cameras → estimator → controller),
each step function's arithmetic done on arrays in the scalar code's order, and each point draws the scalar
engine's named random streams, so **each point's loop is the scalar engine's run of that point to the bit**
(frames, estimates, commands, FSM angles), on every CPU: the input weights' exponentials are ``math.exp``'s,
as the scalar estimator takes them (numpy's own AVX-512 ``exp``, which numpy dispatches where the CPU has it,
is an ulp off for about 5 % of arguments), once per group of points with the same held stamps and decay.

Points of one batch share their structure (:func:`structure_key`: step, steps, cameras and roles,
estimator inputs, projection, whether the loop is closed, whether the estimator is ``kalman`` and then whether
gyro-aided and the gyro's rate); parameters, seeds and disturbances differ. The Kalman filter's arithmetic is
written out elementwise, in the scalar filter's order, with no BLAS or LAPACK in either
(:mod:`fgs_nodes.core.kalman`), so a kalman point's loop is the scalar engine's to the bit too.

The metrics are taken on the fly (:mod:`.batch_stats`): blocks of steps are traced for every focal-plane
point (:class:`.raytrace.FieldTrace`) and folded into running sums, so memory does not grow with the
run. They equal the scalar engine's metrics to about 1e-12 relative, not to the bit: the field trace
is arranged to round less than the scalar one (whose own rounding is 3e-11 mm on a 0.03 mm science-star
displacement) and the sums run block by block, not over the whole run as ``numpy.std`` does. With
``trajectories=True`` the batch also returns each point's full :class:`~fgs_nodes.core.engine.Result`,
whose metrics are the scalar engine's to the bit (small batches).

What it does not run (:func:`unsupported`, the callers run those points on the scalar engine): a recorded
attitude series and a roll actuator. Cameras with dropouts are batched (their frames walked ahead with the
scalar camera's draws, :func:`.batch_camera._schedule`).
Frames of cameras with a latency wait until their publication step. A point whose input camera makes a
non-finite centroid (which the hold skips, so its age is not the schedule's) is run on the scalar engine.
The array module is looked up once (``xp``, default numpy) and the loop uses only the numpy API, no
in-place updates; the tables made ahead are numpy arrays handed over with ``xp.asarray``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .batch_camera import CameraBatch
from .batch_stats import RunStats
from .raytrace import CameraStepTrace, FieldTrace, rotation
from .disturbance import Modes
from .engine import CameraRecord, Result
from .estimator import MIN_SPREAD_MM, roll_observable
from .metrics import RunInfo
from .model import camera_params, controller_params, disturbance_modes, estimator_params, plant_model
from .scenario import Scenario

MODES = ("single", "multi", "rigid", "kalman")
BLOCK_ELEMENTS = 1 << 18   # a block of steps holds about this many (step, point, camera) rays
FIELD_ELEMENTS = 1 << 15   # the metrics trace this many (step, point, star) at a time
TINY = 5e-324              # the least positive (subnormal) float


def structure_key(sc: Scenario) -> tuple:
    """What the points of one batch share: step, steps, cameras and which are roll sensors, estimator inputs,
    projection, science layout, loop closed, whether the estimator is ``kalman`` and then whether gyro-aided and
    the gyro's rate (the estimator mode may differ between single, multi and rigid)."""
    est = sc.nodes["estimator"]
    return (sc.dt_s, sc.n_steps, _kalman_key(sc), tuple(sc.cameras),
            tuple(sc.nodes[c]["role"] == "roll_sensor" for c in sc.cameras),
            tuple(est["inputs"]), sc.nodes["optics_plant"]["projection"], bool(sc.settings["loop_closed"]),
            len(sc.nodes["optics_plant"].get("science_x_mm") or ()) if sc.nodes["optics_plant"]["science_layout"]
            == "custom" else sc.nodes["optics_plant"]["science_layout"])


def _kalman_key(sc: Scenario) -> tuple:
    est = sc.nodes["estimator"]
    if est["mode"] != "kalman":
        return ()
    from .kalman import KalmanParams
    aided = KalmanParams.from_params(dict(est)).gyro_aided
    gyro = sc.nodes.get("gyro")
    if not aided or gyro is None:
        return ("kalman", aided, None)
    from .gyro import GyroParams
    return ("kalman", aided, GyroParams.from_params(dict(gyro)).rate_hz)


def unsupported(sc: Scenario) -> str | None:
    """Why the batch cannot run ``sc`` as the scalar engine does (None: it can; it runs every camera model)."""
    mode = sc.nodes["estimator"]["mode"]
    if mode not in MODES:
        return f"estimator mode {mode}"
    if sc.nodes["disturbance"].get("attitude_csv"):
        return "a recorded attitude series"
    if sc.nodes.get("roll_actuator") is not None:
        return "a roll actuator"
    return None


MAX_BATCH = 256   # points per batch at most (memory, and work to hand out)
MIN_BATCH = 8     # a group is split over the workers down to batches of this many
LOCAL_POINT_STEPS = 4_000_000   # [point-steps] less work than this is run in one process, no cluster
SCALAR_POINT_STEP = 30          # a point-step on the scalar engine costs about this many batched ones
KALMAN_POINT_STEP = 4           # a batched kalman point-step costs about this many batched single/multi ones (3.8x
                                # measured: 48 SuperBIT points, gyro-aided at 200 Hz)


def pays_no_cluster(scenarios: Sequence[Scenario], why: Sequence | None = None) -> bool:
    """True when ``scenarios`` are so little work that one process runs them sooner than a local cluster starts
    (a few seconds) and shares them out: fewer than :data:`LOCAL_POINT_STEPS` point-steps, a point the batch does
    not run counting :data:`SCALAR_POINT_STEP` times, a kalman point :data:`KALMAN_POINT_STEP` times; ``why`` their
    :func:`unsupported` if found already."""
    why = [unsupported(sc) for sc in scenarios] if why is None else why
    work = sum(sc.n_steps * (SCALAR_POINT_STEP if w else KALMAN_POINT_STEP
                             if sc.nodes["estimator"]["mode"] == "kalman" else 1) for sc, w in zip(scenarios, why))
    return work < LOCAL_POINT_STEPS


def plan_batches(scenarios: Sequence[Scenario], workers: int | None = None, *, max_batch: int = MAX_BATCH,
                 min_batch: int = MIN_BATCH, why: Sequence | None = None) -> list[tuple[str, list[int]]]:
    """Tasks for a set of points: grouped by :func:`structure_key`, each group split into batches of at most
    ``max_batch`` points and over ``workers`` (worker processes; None: one) down to ``min_batch`` points a batch;
    a point the batch does not run (:func:`unsupported`) alone, on the scalar engine. Returns ``("batch" or
    "scalar", indices into scenarios)`` per task, ordered by first index; ``why`` the points' :func:`unsupported`
    if found already."""
    groups: dict = {}
    out = []
    for i, sc in enumerate(scenarios):
        if (unsupported(sc) if why is None else why[i]):
            out.append(("scalar", [i]))
        else:
            groups.setdefault(structure_key(sc), []).append(i)
    for idx in groups.values():
        n = max(math.ceil(len(idx) / max_batch), min(workers or 1, math.ceil(len(idx) / min_batch)))
        size = math.ceil(len(idx) / n)
        out += [("batch", idx[j:j + size]) for j in range(0, len(idx), size)]
    return sorted(out, key=lambda t: t[1][0])


@dataclass
class BatchResult:
    """A batch's outcome, one entry per point, in the order of the scenarios.

    Attributes
    ----------
    scenarios : list of Scenario
    metrics : list of dict
        The metrics tables (:func:`fgs_nodes.core.metrics.compute_metrics` layout).
    cameras : list of dict[str, CameraRecord]
        Every point's frames per camera (as :attr:`fgs_nodes.core.engine.Result.cameras`).
    results : list of Result or None
        With ``trajectories``: each point's full run.
    wall_s : float
        [s] the batch's wall time.
    """

    scenarios: list
    metrics: list
    cameras: list
    results: list | None
    wall_s: float


def _check(scenarios: Sequence[Scenario]) -> None:
    if not scenarios:
        raise ValueError("batch: no scenarios")
    keys = {structure_key(s) for s in scenarios}
    if len(keys) > 1:
        raise ValueError(f"batch: the points differ in structure ({len(keys)} kinds); group them by structure_key")
    for s in scenarios:
        why = unsupported(s)
        if why:
            raise ValueError(f"batch: {s.name} (seed {s.seed}): {why} is run by the scalar engine only")


def run_batch(scenarios: Sequence[Scenario], *, trajectories: bool = False, xp=None,
              progress: Callable[[float], None] | None = None) -> BatchResult:
    """Run ``scenarios`` (one structure, :func:`structure_key`) together.

    Parameters
    ----------
    scenarios : sequence of Scenario
    trajectories : bool
        Also keep every step of every point and return each point's :class:`Result` (memory B × steps).
    xp : module, optional
        The array module (numpy API; default numpy).
    progress : callable, optional
        Called with the fraction done (0..1) at the end of a block of steps once another 10 % of the run is done.

    Returns
    -------
    BatchResult
    """
    wall0 = time.perf_counter()
    xp = np if xp is None else xp
    scs = list(scenarios)
    cparams = [camera_params(s) for s in scs]
    _check(scs)
    B, s0 = len(scs), scs[0]
    dt, K = s0.dt_s, s0.n_steps
    closed = bool(s0.settings["loop_closed"])
    plants = _plants(scs, cparams)
    eps_ = [estimator_params(s) for s in scs]
    cps = [controller_params(s) for s in scs]
    modes = [disturbance_modes(s.nodes["disturbance"]) for s in scs]
    att_src, att_of = _distinct_modes(modes)      # points with the same disturbance share its attitude series
    of_att = xp.asarray(att_of)
    names = list(s0.cameras)
    C = len(names)
    traced, rolls = plants[0].traced, plants[0].roll_sensors
    order = list(traced) + list(rolls)                     # truth columns -> camera order
    perm = [order.index(i) for i in range(C)]
    perm = None if perm == list(range(C)) else perm
    cams = CameraBatch(cparams, [s.seed for s in scs], s0.duration_s, xp)
    ft = cams.frames(K, dt)          # every frame's schedule, draws and budget (the loop adds the truth)
    steps = CameraStepTrace(plants, xp) if traced else None
    field = FieldTrace([p.optics for p in plants], xp, first=len(traced))
    shared = field.shared(att_of)    # points of one attitude and one set of stars: their products with it made once
    ray_groups = steps.shared(att_of) if steps is not None else None   # and of one attitude and cameras: their rays
    rsc_k = xp.asarray(np.array([p.rsc_mm_per_rad for p in plants], dtype=float).reshape(B, len(rolls)))

    # the estimator: holds (B, I), each point's mode, weights; the ages follow from the frames' schedule
    inputs = list(eps_[0].inputs)
    I = len(inputs)
    cam_of = [names.index(n) for n in inputs]
    f_arr = lambda f, dtype=float: np.array([f(e) for e in eps_], dtype=dtype)   # noqa: E731
    is_single_h = f_arr(lambda e: e.mode == "single", bool)
    is_multi_h = f_arr(lambda e: e.mode == "multi", bool)
    is_single, is_multi = xp.asarray(is_single_h), xp.asarray(is_multi_h)
    any_multi, any_rigid = bool(is_multi_h.any()), any(e.mode == "rigid" for e in eps_)
    act_h = f_arr(lambda e: e.inputs.index(e.active_camera), np.int64)
    act = xp.asarray(act_h)[:, None]
    act_is = [xp.asarray(act_h == i) for i in range(I)]
    act_is2 = [a[:, None] for a in act_is]
    wt_h = f_arr(lambda e: e.weights).reshape(B, I)
    decay_h = f_arr(lambda e: e.decay_s)[:, None]
    max_age_h = f_arr(lambda e: e.max_age_s)[:, None]
    pos = xp.asarray(np.array([e.positions_mm if e.positions_mm else [(0.0, 0.0)] * I for e in eps_],
                              dtype=float).reshape(B, I, 2))
    corr = xp.asarray(f_arr(lambda e: (e.correction_x_mm, e.correction_y_mm)).reshape(B, 2))
    onehot_h = (np.arange(I)[None, :] == act_h[:, None]).astype(float)
    held = xp.zeros((B, I, 2))                       # the held centroids (x, y) [mm]
    hvalid2 = xp.zeros((B, I, 2), dtype=bool)        # whether valid, once per coordinate (same-shape operations)
    identity = cam_of == list(range(C))
    in_cols = None if identity else (slice(cam_of[0], cam_of[0] + I) if cam_of == list(range(cam_of[0], cam_of[0] + I))
                                     else cam_of)    # the inputs' columns of the cameras' arrays
    mixed = any_multi or any_rigid
    hv_all = False                                   # every hold valid (the masks' fast path)
    all_b, all_bc = xp.ones(B, dtype=bool), xp.ones((B, C), dtype=bool)
    is_r2 = (~(is_single | is_multi))[:, None]
    kal = _kalman_batch(scs, B, K, dt, xp) if eps_[0].mode == "kalman" else None
    if kal is not None:   # the filters' fixed inputs: 1 / r per input, whether the usable inputs observe the roll
        inv_r = xp.asarray(1.0 / kal.r)
        roll_obs = _roll_observable(eps_, I)

    # the controller (core.control) on (B, 2) arrays, columns (tip, tilt) driven by (y, x): tilt =
    # -kp_x x - ki_x ix is (-kp_x) x + (-ki_x) ix to the bit, and (tilt > 0) == (x < 0) is (tilt > 0) == (-x > 0)
    c_arr = lambda f: xp.asarray(np.array([f(c) for c in cps], dtype=float))   # noqa: E731
    kp = xp.stack([c_arr(lambda c: c.kp_y_rad_per_mm), -c_arr(lambda c: c.kp_x_rad_per_mm)], axis=-1)
    ki = xp.stack([c_arr(lambda c: c.ki_y_rad_per_mm_s), -c_arr(lambda c: c.ki_x_rad_per_mm_s)], axis=-1)
    sgn = xp.asarray([1.0, -1.0])
    # the per-point constants at the state's shape (B, 2): numpy's broadcasting costs more than the arithmetic
    full2 = lambda a: xp.stack([a, a], axis=-1)   # noqa: E731
    lim = full2(c_arr(lambda c: c.limit_rad))
    neg_lim = -lim
    a_fsm = full2(c_arr(lambda c: 1.0 - math.exp(-dt / c.tau_s)))
    integ = cmd = u = xp.zeros((B, 2))              # integrators (y, x) [mm s], command and FSM (tip, tilt) [rad]
    dt2 = xp.full((B, 2), dt)                        # the step at the state's shape (the same products)

    stats = RunStats([RunInfo.from_scenario(s) for s in scs], np.stack([p.science_mm for p in plants]), xp)
    n_traced = len(traced)
    traj: dict[str, list] = {k: [] for k in ("fsm", "cmd", "int", "est", "valid", "w", "age", "roll", "rv")}
    chunk = int(max(16, min(1024, BLOCK_ELEMENTS // max(1, B * max(1, n_traced)))))
    sub = int(max(1, min(chunk, FIELD_ELEMENTS // max(1, B * field.r0[0].shape[1]))))
    next_report = 0.1

    # the frames' schedule per step (host): readouts, open shutters, publications
    F = len(ft.b)
    slot_of = np.array([inputs.index(n) if n in inputs else -1 for n in names])
    f_slot = slot_of[ft.c] if F else np.zeros(0, np.int64)
    sent = ft.published & (ft.k_pub < K)                      # frames the estimator gets
    to_hold = sent & (f_slot >= 0)
    now_h = to_hold & (ft.k_pub == ft.k_read)               # held at their readout step (no latency)
    late_h = to_hold & (ft.k_pub > ft.k_read)                # held steps later (a latency)
    read_at = np.zeros(K + 1, dtype=bool)
    read_at[ft.k_read] = True
    if cams.instantaneous:
        open_at = read_at
    else:
        d = np.zeros(K + 2, dtype=np.int64)
        np.add.at(d, ft.k_open, 1)
        np.add.at(d, ft.k_read + 1, -1)
        open_at = np.cumsum(d)[:K + 1] > 0
    read_at, open_at = read_at.tolist(), open_at.tolist()
    if kal is not None:   # the frames the filters get (valid ones, checked in the loop) by publication step, in
        # core.kalman.frame_order per point (latency, exposure longest first, input, frame sequence)
        # a frame's exposure as the scalar camera stamps it (core.camera.read_out: readout time minus the first
        # sample's, 0 for the first frame of a run), its first step as the filter takes it (KalmanFilter.add_frames)
        f_exp = np.maximum(ft.k_read * dt - ft.k_open * dt, 0.0)
        kf_ks = ft.k_read - np.rint(f_exp / dt).astype(np.int64)
        kf_idx = np.flatnonzero(to_hold)
        kf_idx = kf_idx[np.lexsort((ft.seq[kf_idx], f_slot[kf_idx], -f_exp[kf_idx],
                                    ft.k_read[kf_idx] - ft.k_pub[kf_idx], ft.b[kf_idx], ft.k_pub[kf_idx]))]
        kf_lo = np.searchsorted(ft.k_pub[kf_idx], np.arange(K + 1))
        kf_tm = np.rint(0.5 * (kf_ks + ft.k_read).astype(float) * dt * 1e9).astype(np.int64)   # timebase.ns_from_s
        read_lo = np.searchsorted(ft.k_read, np.arange(K + 1))
        kf_xy, kf_valid = np.zeros((F, 2)), np.zeros(F, dtype=bool)   # each frame's centroid [mm] and validity
    late_at = set(ft.k_read[late_h].tolist())
    # the usual structure: weighted inputs, the loop closed, one sample a frame, every camera traced in the cameras'
    # order and an input, no latency, guider, Kalman filter, rigid fit or trajectories (a step then a few operations)
    plain_run = (mixed and not any_rigid and closed and not trajectories and cams.instantaneous and not rolls
                 and perm is None and in_cols is None and not late_at and not cams.guiding and traced
                 and eps_[0].mode != "kalman")
    hold_order = np.argsort(ft.k_pub[to_hold], kind="stable")
    hold_k = ft.k_pub[to_hold][hold_order]
    hold_b = ft.b[to_hold][hold_order]
    hold_slot = f_slot[to_hold][hold_order]
    hold_stamp = (ft.k_read[to_hold] * dt)[hold_order]
    if mixed:   # the age weights' exp per group of points with the same held stamps and decay (a few, not B)
        exp_cols, exp_of = _weight_groups(hold_k, hold_b, hold_slot, hold_stamp, decay_h[:, 0], ~is_single_h)
    stamp_carry = np.zeros((B, I))                            # the held stamps [s] (none yet: 0, age t)
    # per-point constants at a block's shape (T, B, I) (a where with broadcast operands costs several times more)
    full = lambda a: np.ascontiguousarray(np.broadcast_to(a, (chunk, B, I)))   # noqa: E731
    max_age_f, single_f, onehot_f = full(max_age_h[None]), full(is_single_h[None, :, None]), full(onehot_h[None])
    fr_xy = np.zeros((F, 2))                                  # what the loop adds: the centroid [px], validity, mode
    fr_valid = np.zeros(F, dtype=bool)
    fr_mode = np.zeros(F)
    pending: dict[int, list] = {}                             # latency: publication step -> frames read out
    sum_xy, n_samp = xp.zeros((B, C, 2)), xp.zeros((B, C))
    g_on = cams.g_on if cams.guiding else None
    pix2 = xp.asarray(np.ascontiguousarray(np.broadcast_to(np.asarray(cams.pix2), np.shape(cams.half))))   # (B, C, 2)

    for k0 in range(0, K, chunk):
        k1 = min(K, k0 + chunk)
        T = k1 - k0
        t_blk = np.arange(k0, k1) * dt
        att_d = np.stack([m.attitude_rad(t_blk) for m in att_src], axis=1)                # (T, distinct, 3)
        att = xp.asarray(att_d[:, att_of])                                                  # (T, B, 3)
        rot = rotation(xp, xp.asarray(att_d))               # elementwise: each distinct attitude's, then each point's
        rot = rot if len(att_src) == B else [[xp.take(r, of_att, axis=1) for r in row] for row in rot]   # (T, B)
        if steps is not None:
            rays = steps.rays(att, rot, ray_groups)                                         # (2, 3, Ct, T, B)
            rays_r, rays_p = rays[0], rays[1]
            rays_k = steps.step_rays(rays)                                                  # (T, 3, ..., N)
        roll_blk = None
        if rolls:
            rx_ = att[:, :, 2, None] * rsc_k[None]
            roll_blk = xp.stack([rx_, xp.zeros_like(rx_)], axis=-1)                       # (T, B, R, 2)
        # the block's frames, by step: (T, B, C) masks and fields
        lo, hi = np.searchsorted(ft.k_read, [k0, k1])
        fk, fb, fc = ft.k_read[lo:hi] - k0, ft.b[lo:hi], ft.c[lo:hi]
        grid = lambda v, fill, dtype: _scatter((T, B, C) + np.shape(v)[1:], (fk, fb, fc), v, fill, dtype)  # noqa
        due_blk = xp.asarray(grid(np.ones(hi - lo, bool), False, bool))
        noise_blk = xp.asarray(grid(ft.noise_px[lo:hi], 0.0, float))
        dup = lambda a: xp.asarray(np.stack((a, a), axis=-1))   # noqa: E731  (..., 2): once per coordinate
        # True where no frame is due (those entries are never held nor recorded): a step's validity all true then
        # says every frame read out is valid; once per coordinate for the step-by-step tests (made when needed)
        ok_blk = grid(ft.ok[lo:hi], True, bool)                                           # (T, B, C)
        ok2_blk = None
        now_blk = grid(now_h[lo:hi], False, bool)
        now_blk = now_blk if identity else now_blk[:, :, cam_of]
        now2_blk = dup(now_blk)                                                           # (T, B, I, 2)
        hold_blk = grid(to_hold[lo:hi], False, bool)                                      # (T, B, C): frames held
        if late_at:
            late_blk = xp.asarray(grid(late_h[lo:hi], False, bool))
            kpub_blk = xp.asarray(grid(ft.k_pub[lo:hi], 0, np.int64))
        if cams.guiding:
            pub_blk = xp.asarray(grid(ft.published[lo:hi], False, bool)) & g_on
            snr_blk = xp.asarray(grid(ft.snr[lo:hi], 0.0, float))
            flux_blk = xp.asarray(grid(ft.flux_e[lo:hi], 0.0, float))
        if not cams.instantaneous:
            d = np.zeros((T + 1, B, C), dtype=np.int64)
            wlo, whi = np.searchsorted(ft.k_read, [k0, K + 1])
            sel = np.arange(wlo, whi)
            sel = sel[ft.k_open[sel] < k1]                     # exposures open in this block
            np.add.at(d, (np.maximum(ft.k_open[sel] - k0, 0), ft.b[sel], ft.c[sel]), 1)
            np.add.at(d, (np.minimum(ft.k_read[sel] - k0 + 1, T), ft.b[sel], ft.c[sel]), -1)
            expo_blk = xp.asarray(np.cumsum(d, axis=0)[:T] > 0)
        # the held stamps per step, hence every input's age and weight (core.estimator.age_weights)
        hlo, hhi = np.searchsorted(hold_k, [k0, k1])
        st = np.full((T + 1, B, I), -np.inf)
        st[0] = stamp_carry
        np.maximum.at(st, (hold_k[hlo:hhi] - k0 + 1, hold_b[hlo:hhi], hold_slot[hlo:hhi]), hold_stamp[hlo:hhi])
        st = np.maximum.accumulate(st, axis=0)[1:]
        stamp_carry = st[-1]
        age_h = t_blk[:, None, None] - st                                                 # (T, B, I)
        fresh_h = age_h <= max_age_f[:T]
        fresh_blk = xp.asarray(fresh_h)
        if mixed:   # an input's weight where its hold is fresh (0 where stale), once per coordinate
            arg = -np.maximum(np.take(age_h, exp_cols, axis=1), 0.0) / decay_h[exp_cols]
            w_h = np.where(single_f[:T], onehot_f[:T], wt_h * np.take(_libm_exp(arg), exp_of, axis=1))
            wf_h = np.where(fresh_h, w_h, 0.0)
            wf2_blk = dup(wf_h)                                                           # (T, B, I, 2)
            # the steps at which every point has an input of weight > 0: with every hold valid, each point's
            # Σw > 0 (a sum of non-negative numbers), so the estimate is used everywhere (no masks)
            pos_w = wf_h[:, :, 0] > 0.0
            for i in range(1, I):
                pos_w = pos_w | (wf_h[:, :, i] > 0.0)
            used_at = pos_w.all(axis=1).tolist()
            tot = wf_h[:, :, 0]
            for i in range(1, I):   # Σw in the loop's order (with every hold valid, the loop's Σw)
                tot = tot + wf_h[:, :, i]
            tot2_blk = dup(tot)                                                           # (T, B, 2)
        else:   # the active input fresh at every point: with every hold valid, the estimate is used everywhere
            used_at = np.take_along_axis(fresh_h, act_h[None, :, None], axis=2).all(axis=(1, 2)).tolist()
        if trajectories:
            age_blk = xp.asarray(age_h)
        where, minimum, maximum, half = xp.where, xp.minimum, xp.maximum, cams.half   # looked up once (the loop's)
        step_now = steps.step_now if steps is not None else None
        # A block is first run optimistically where every hold is valid and the camera has no guider: every frame
        # taken as valid and no command as clipped (the anti-wind-up's test left out), which the block's end checks
        # for all its frames and commands at once; where a held frame is not valid or a command reaches its limit,
        # the block is run again from its start with every test step by step (the state is arrays, never updated
        # in place: the start's are kept by reference)
        start = (held, hvalid2, hv_all, integ, cmd, u, sum_xy, n_samp, {q: list(v) for q, v in pending.items()},
                 {q: len(v) for q, v in traj.items()})
        for optimistic in ((True, False) if hv_all and not cams.guiding and kal is None else (False,)):
            if not optimistic:   # the block again from its start, with every test
                ok2_blk = dup(ok_blk)                                                     # (T, B, C, 2)
                held, hvalid2, hv_all, integ, cmd, u, sum_xy, n_samp, pend0, n_traj = start
                pending = {q: list(v) for q, v in pend0.items()}
                for q, n_ in n_traj.items():
                    del traj[q][n_:]
            fsm_blk, cmd_blk, rec = [], [], []
            plain = optimistic and plain_run
            for kk in range(T):
                k = k0 + kk
                if plain and used_at[kk]:   # the usual step, its few operations alone (the same as below)
                    if read_at[k]:
                        xy_px = step_now(rays_k, kk, u) / pix2 + noise_blk[kk]
                        rec.append((kk, xy_px, None, None))
                        held = where(now2_blk[kk], xy_px * pix2, held)
                    wh = wf2_blk[kk] * held
                    sxy = wh[:, 0]
                    for i in range(1, I):
                        sxy = sxy + wh[:, i]
                    ey = (sxy / tot2_blk[kk])[:, ::-1]                       # (y, x)
                    fsm_blk.append(u)
                    integ = integ + ey * dt2
                    cmd = minimum(maximum(kp * ey + ki * integ, neg_lim), lim)
                    u = u + a_fsm * (cmd - u)
                    cmd_blk.append(cmd)
                    continue
                # 3. cameras: the truth with the applied FSM state u_k where a shutter is open; read out where due
                if open_at[k]:
                    if step_now is not None:
                        xy = step_now(rays_k, kk, u)
                        if rolls:
                            xy = xp.concatenate([xy, roll_blk[kk]], axis=1)
                    else:
                        xy = roll_blk[kk]
                    if perm is not None:
                        xy = xy[:, perm]
                    if not cams.instantaneous:
                        on = expo_blk[kk]
                        sum_xy = xp.where(on[..., None], sum_xy + xy, sum_xy)
                        n_samp = xp.where(on, n_samp + 1.0, n_samp)
                    if read_at[k]:
                        if cams.instantaneous:
                            mean = xy
                        else:
                            due = due_blk[kk]
                            mean = sum_xy / xp.where(due, n_samp, 1.0)[..., None]
                            sum_xy = xp.where(due[..., None], 0.0, sum_xy)
                            n_samp = xp.where(due, 0.0, n_samp)
                        xy_px = mean / pix2 + noise_blk[kk]
                        xy_mm = xy_px * pix2
                        mode_f = None
                        if optimistic:   # every frame valid (the block's end checks)
                            valid_f = all_bc
                            rec.append((kk, xy_px, None, None))
                            held = where(now2_blk[kk], xy_mm if in_cols is None else xy_mm[:, in_cols], held)
                        else:
                            a_ = xp.abs(xy_px) <= half
                            valid2 = (ok2_blk[kk] & a_) & a_[..., ::-1]   # (B, C, 2): ok, |x|, |y| within
                            valid_f = valid2[..., 0]
                            if cams.guiding:
                                mode_f, valid_f = cams._guide(pub_blk[kk], valid_f, snr_blk[kk], flux_blk[kk], xy_px)
                                valid2 = xp.stack([valid_f, valid_f], axis=-1)
                            rec.append((kk, xy_px, valid_f, mode_f))
                            if kal is not None:
                                r0, r1 = read_lo[k], read_lo[k + 1]
                                kf_xy[r0:r1] = np.asarray(xy_mm)[ft.b[r0:r1], ft.c[r0:r1]]
                                kf_valid[r0:r1] = np.asarray(valid_f)[ft.b[r0:r1], ft.c[r0:r1]]
                            # 3b. published at once (no latency): the zero-order hold of every input
                            mm_in, v_in = ((xy_mm, valid2) if in_cols is None
                                           else (xy_mm[:, in_cols], valid2[:, in_cols]))
                            now2 = now2_blk[kk]
                            held = where(now2, mm_in, held)
                            if not (hv_all and bool(v_in.all())):   # every hold valid, every frame too: all stay valid
                                hvalid2 = where(now2, v_in, hvalid2)
                                hv_all = bool(hvalid2.all())
                        if k in late_at:   # read out now, published at a later step
                            lb, lc = xp.nonzero(late_blk[kk])
                            kp_ = np.asarray(kpub_blk[kk][lb, lc])
                            for kpv in np.unique(kp_).tolist():
                                j = kp_ == kpv
                                pending.setdefault(kpv, []).append((lb[j], lc[j], xy_mm[lb[j], lc[j]],
                                                                    valid_f[lb[j], lc[j]]))
                # 3b. (with a latency) the frames whose readout and processing are over by t_k, in readout order
                if pending and k in pending:
                    got = pending.pop(k)
                    held, hvalid = _hold_latest(xp, held, hvalid2[..., 0], xp.concatenate([g[0] for g in got]),
                                                xp.concatenate([g[1] for g in got]),
                                                xp.concatenate([g[3] for g in got]),
                                                xp.concatenate([g[2] for g in got]), slot_of, I)
                    hvalid2 = xp.stack([hvalid, hvalid], axis=-1)
                    hv_all = bool(hvalid2.all())
                # 4. estimator (core.estimator: estimate_single, age_weights, estimate_multi, rigid_fit)
                raw = total = None
                every = kal is None and hv_all and used_at[kk]   # the estimate used at every point: no masks
                if kal is not None:   # core.estimator.estimate_kalman: the filters' estimate where an input is usable
                    usable = hvalid2[..., 0] & fresh_blk[kk]
                    sel = kf_idx[kf_lo[k]:kf_lo[k + 1]]
                    sel = sel[kf_valid[sel]]
                    e, roll_k, upd = kal.step(k, u, ft.b[sel], f_slot[sel], kf_xy[sel], kf_ks[sel], ft.k_read[sel],
                                              kf_tm[sel])
                    info = where(usable, inv_r, 0.0)
                    total = info[:, 0]
                    for i in range(1, I):
                        total = total + info[:, i]
                    valid = (total > 0.0) & xp.asarray(upd)
                    e = where(valid[:, None], e, 0.0)
                    use = valid[:, None]
                    if trajectories:
                        code = np.asarray(usable).astype(np.int64) @ (1 << np.arange(I))
                        rv = valid & xp.asarray(roll_obs[np.arange(B), code])
                        w = where(valid[:, None], info / xp.where(valid, total, 1.0)[:, None], 0.0)
                        for key, v in (("est", e), ("valid", valid), ("w", w), ("age", age_blk[kk]),
                                       ("roll", where(valid, roll_k, 0.0)), ("rv", rv)):
                            traj[key].append(v)
                elif not mixed:   # the active input's hold (a where per input: cheaper than a gather)
                    if every:
                        e = held[:, 0]
                        for i in range(1, I):
                            e = where(act_is2[i], held[:, i], e)
                        valid = use = all_b
                    else:
                        usable = hvalid2[..., 0] & fresh_blk[kk]      # hvalid: false before an input's first frame
                        e, valid = held[:, 0], usable[:, 0]
                        for i in range(1, I):
                            e, valid = where(act_is2[i], held[:, i], e), where(act_is[i], usable[:, i], valid)
                        e = where(valid[:, None], e, 0.0)                                           # (B, 2)
                        use = valid[:, None]   # e is finite: a point with a non-finite frame runs on the scalar engine
                elif every:   # every weight as made ahead, every Σw > 0 (so at least the least subnormal: no maximum)
                    raw2 = wf2_blk[kk]
                    wh = raw2 * held
                    sxy = wh[:, 0]
                    for i in range(1, I):
                        sxy = sxy + wh[:, i]
                    total2 = tot2_blk[kk]
                    e = sxy / total2
                    if trajectories or any_rigid:
                        raw, total, valid = raw2[..., 0], total2[:, 0], all_b
                    if any_rigid:
                        rxy, roll, roll_ok = _rigid(xp, raw, total, total, valid, pos, held, corr, I)
                        e = xp.where(is_r2, rxy, e)
                else:   # single as multi with the active input's weight 1 and the others' 0 (adds exact zeros); the
                    # weights, their sum and the test on it once per coordinate (B, I, 2), (B, 2): no broadcasting
                    raw2 = where(hvalid2, wf2_blk[kk], 0.0)     # hvalid: false before an input's first frame
                    wh = raw2 * held
                    total2, sxy = raw2[:, 0], wh[:, 0]
                    for i in range(1, I):
                        total2 = total2 + raw2[:, i]
                        sxy = sxy + wh[:, i]
                    use = total2 > 0.0
                    # Σw > 0 is at least the least subnormal: the maximum is Σw to the bit where used; where not,
                    # every weight is 0 and e is ±0, the scalar estimator's 0 (equal as numbers; the controller holds
                    # there)
                    e = sxy / xp.maximum(total2, TINY)
                    if trajectories or any_rigid:
                        raw, total, valid = raw2[..., 0], total2[:, 0], use[:, 0]
                    if any_rigid:
                        safe, ok = xp.where(valid, total, 1.0), valid
                        rxy, roll, roll_ok = _rigid(xp, raw, total, safe, ok, pos, held, corr, I)
                        e = xp.where(is_r2, rxy, e)
                if trajectories and kal is None:
                    _record_estimate(xp, traj, e, valid, age_blk[kk], act, is_single, raw, total,
                                     (roll, roll_ok, ~(is_single | is_multi)) if any_rigid else None, B, I)
                # 5. controller and FSM (core.control.pi_update, fsm_update)
                fsm_blk.append(u)
                if closed:
                    ey = e[:, ::-1]                                          # (y, x)
                    i_new = integ + ey * dt2
                    c_new = kp * ey + ki * i_new
                    clip = minimum(maximum(c_new, neg_lim), lim)
                    if not optimistic and int(xp.count_nonzero(clip != c_new)):   # anti-wind-up: an axis clipped
                        # keeps its integrator
                        wind = (xp.abs(c_new) > lim) & ((c_new > 0) == (ey * sgn > 0)) & (ey != 0.0)
                        i_new = xp.where(wind, integ, i_new)
                        c_new = xp.where(wind, kp * ey + ki * i_new, c_new)
                        clip = xp.minimum(xp.maximum(c_new, neg_lim), lim)
                    if every:
                        integ, cmd = i_new, clip
                    else:
                        integ = where(use, i_new, integ)
                        cmd = where(use, clip, cmd)
                    u = u + a_fsm * (cmd - u)
                cmd_blk.append(cmd)
                if trajectories:
                    traj["int"].append(integ[:, ::-1])

            valid_blk = cmd_h = xyp = None
            if optimistic:   # every held frame valid and no command at its limit: the block stands
                rk = [r[0] for r in rec]
                xyp = _stack_steps(np, [np.asarray(r[1]) for r in rec]) if rec else np.zeros((0, B, C, 2))
                a_h = np.abs(xyp) <= np.asarray(half)
                valid_blk = (ok_blk[rk] & a_h[..., 0]) & a_h[..., 1]                              # (R, B, C)
                if np.any(hold_blk[rk] & ~valid_blk):
                    continue
                cmd_h = _stack_steps(np, [np.asarray(c_) for c_ in cmd_blk])                        # (T, B, 2)
                if closed and np.any(np.abs(cmd_h) >= np.asarray(lim)):
                    continue
            break
        if progress is not None and k1 >= next_report * K:
            progress(k1 / K)
            while next_report * K <= k1:
                next_report += 0.1
        # the block's frames: the centroids the loop made, in the table's order (step, point, camera)
        if rec:
            rk = np.array([r[0] for r in rec])
            sel = np.asarray(due_blk)[rk]
            fr_xy[lo:hi] = (xyp if xyp is not None else _stack_steps(np, [np.asarray(r[1]) for r in rec]))[sel]
            fr_valid[lo:hi] = (valid_blk if valid_blk is not None else
                               _stack_steps(np, [np.asarray(r[2]) for r in rec]))[sel]
            if cams.guiding:
                fr_mode[lo:hi] = _stack_steps(np, [np.asarray(r[3]) for r in rec])[sel]
        # the block's metrics: the cameras' truth and every focal-plane point traced with the applied FSM angles
        fsm_a = _stack_steps(xp, fsm_blk)                                                             # (T, B, 2)
        cmd_a = _stack_steps(xp, cmd_blk) if cmd_h is None else xp.asarray(cmd_h)
        parts = []
        if steps is not None:
            parts.append(steps.step(rays_r, rays_p, fsm_a[:, :, 0], fsm_a[:, :, 1]))
        if rolls:
            parts.append(roll_blk)
        cam_truth = parts[0] if len(parts) == 1 else xp.concatenate(parts, axis=2)
        if perm is not None:
            cam_truth = cam_truth[:, :, perm]
        stats.add_steps(t_blk, cam_truth, cmd_a)
        coef = field.coefficients(att, fsm_a[:, :, 0], fsm_a[:, :, 1], rot, shared)
        for j0 in range(0, T, sub):
            j1 = min(T, j0 + sub)
            stats.add_field(t_blk[j0:j1], field.field_mm(coef, j0, j1))
        if trajectories:
            traj["fsm"].append(fsm_a)
            traj["cmd"].append(cmd_a)

    records = _camera_records(ft, sent, fr_xy, fr_valid, fr_mode, cparams, names, dt, B)
    metrics = [stats.metrics(b, plants[b].plate_scale_arcsec_per_mm, {n: r.stamp_s for n, r in records[b].items()})
               for b in range(B)]
    results = _results(scs, plants, traj, records, B, K, dt) if trajectories else None
    # a point whose input camera made a non-finite centroid (the hold keeps the last finite one, and its age
    # grows, which the schedule above does not know): the scalar engine's run
    bad = np.unique(ft.b[to_hold & ~np.isfinite(fr_xy).all(axis=-1)]).tolist()
    if bad:
        from .engine import run
        for b in bad:
            r = run(scs[b])
            metrics[b], records[b] = r.metrics(), r.cameras
            if results is not None:
                results[b] = r
    return BatchResult(scs, metrics, records, results, time.perf_counter() - wall0)


def _kalman_batch(scs, B, K, dt, xp):
    """The batch's Kalman filters (:class:`.batch_kalman.KalmanBatch`): each point's model and measured gyro rates."""
    from .batch_kalman import KalmanBatch
    from .model import kalman_filter, scenario_gyro_series
    models = [kalman_filter(s).model for s in scs]
    rates = None
    if models[0].gyro is not None:
        for b, s in enumerate(scs):
            r = scenario_gyro_series(s).rate_rad_s
            if rates is None:
                rates = np.empty((len(r), B, 3))
            rates[:, b] = r
    return KalmanBatch(models, rates, dt, xp)


def _roll_observable(eps_, I) -> np.ndarray:
    """(B, 2^I): whether the usable inputs (bit i: input i) observe the roll, as
    :func:`fgs_nodes.core.estimator.estimate_kalman` decides it (two or more at distinct positions)."""
    out = np.zeros((len(eps_), 1 << I), dtype=bool)
    for b, ep in enumerate(eps_):
        for code in range(1, 1 << I):
            out[b, code] = roll_observable([p for i, p in enumerate(ep.positions_mm) if code >> i & 1])
    return out


def _distinct_modes(modes) -> tuple[list, np.ndarray]:
    """The distinct disturbances of a batch's points (mode tables equal in every number; any other attitude source
    its own) and each point's index into them."""
    first: dict = {}
    src, of = [], []
    for m in modes:
        fields = ("axis", "amplitude_rad", "frequency_hz", "phase_rad")
        key = tuple(np.asarray(getattr(m, f)).tobytes() for f in fields) if isinstance(m, Modes) else id(m)
        if key not in first:
            first[key] = len(src)
            src.append(m)
        of.append(first[key])
    return src, np.array(of, dtype=np.int64)


def _libm_exp(x: np.ndarray) -> np.ndarray:
    """``math.exp`` of every element, as the scalar estimator takes it: numpy's vectorised exp (its AVX-512 loops)
    differs from the C library's in the last bit for about one argument in twenty."""
    return np.array([math.exp(v) for v in x.ravel().tolist()], dtype=float).reshape(x.shape)


def _weight_groups(hold_k, hold_b, hold_slot, hold_stamp, decay_s, weighted) -> tuple[np.ndarray, np.ndarray]:
    """Points whose inputs hold the same stamps from the same steps on (hence the same ages) and decay alike have the
    same weights' exponentials: ``cols`` one point of each group of the ``weighted`` points (the others: the first
    point's group), ``of`` each point's index into ``cols``."""
    order = np.argsort(hold_b, kind="stable")
    bounds = np.searchsorted(hold_b[order], np.arange(len(decay_s) + 1))
    first: dict = {}
    cols, of = [], np.zeros(len(decay_s), dtype=np.int64)
    for b in range(len(decay_s)):
        if not weighted[b]:
            continue
        j = order[bounds[b]:bounds[b + 1]]
        key = (float(decay_s[b]), hold_k[j].tobytes(), hold_slot[j].tobytes(), hold_stamp[j].tobytes())
        if key not in first:
            first[key] = len(cols)
            cols.append(b)
        of[b] = first[key]
    return np.array(cols or [0], dtype=np.int64), of


def _stack_steps(xp, arrays):
    """``xp.stack`` of a block's per-step arrays (numpy: its conversion of a list, in C, some 3 times faster)."""
    return np.asarray(arrays) if xp is np else xp.stack(arrays)


def _plants(scs, cparams) -> list:
    """Each point's plant model; points with the same optics and cameras (seeds, modes) share one (the node's
    seed, which :func:`~fgs_nodes.core.model.plant_model` does not read, left out of the key)."""
    built: dict = {}
    out = []
    for s, c in zip(scs, cparams):
        key = (repr({k: v for k, v in s.nodes["optics_plant"].items() if k != "seed"}), c)
        if key not in built:
            built[key] = plant_model(s.nodes["optics_plant"], c)
        out.append(built[key])
    return out


def _scatter(shape, index, values, fill, dtype):
    """A host array of ``shape`` filled with ``fill``, ``values`` at ``index`` (the block's frames by step)."""
    out = np.full(shape, fill, dtype=dtype)
    if len(index[0]):
        out[index] = values
    return out


def _rigid(xp, raw, total, safe, ok, pos, held, corr, I):
    """:func:`fgs_nodes.core.estimator.rigid_fit` and :meth:`RigidFit.at` over the batch (zero weights add zeros):
    the estimate (B, 2), the roll (B,) and whether it is observed (B,)."""
    pxy = dxy = 0.0
    for i in range(I):
        pxy = pxy + raw[:, i, None] * pos[:, i]
        dxy = dxy + raw[:, i, None] * held[:, i]
    pxy, dxy = pxy / safe[:, None], dxy / safe[:, None]
    num = den = 0.0
    for i in range(I):
        q = pos[:, i] - pxy
        qx, qy = q[:, 0], q[:, 1]
        num = num + raw[:, i] * (qx * (held[:, i, 1] - dxy[:, 1]) - qy * (held[:, i, 0] - dxy[:, 0]))
        den = den + raw[:, i] * (qx * qx + qy * qy)
    roll_ok = ~(den <= total * MIN_SPREAD_MM ** 2)
    omega = xp.where(roll_ok, num / xp.where(roll_ok, den, 1.0), 0.0)
    x = dxy[:, 0] - omega * (corr[:, 1] - pxy[:, 1])
    y = dxy[:, 1] + omega * (corr[:, 0] - pxy[:, 0])
    return xp.where(ok[:, None], xp.stack([x, y], axis=-1), 0.0), xp.where(ok, omega, 0.0), ok & roll_ok


def _hold_latest(xp, held, hvalid, bi, ci, valid, mm, slot_of, I):
    """:func:`fgs_nodes.core.estimator.hold` of frames published at one step, in readout order (the latest per input
    stays held): ``bi``, ``ci`` point and camera of each, ``valid``, ``mm`` (n, 2) [mm] (the held stamps, hence the
    ages, follow from the schedule)."""
    slot = np.asarray(slot_of)[np.asarray(ci)]
    keep = slot >= 0
    idx = np.asarray(bi)[keep] * I + slot[keep]
    if not len(idx):
        return held, hvalid
    last = len(idx) - 1 - np.unique(idx[::-1], return_index=True)[1]     # the latest of each input
    sel = np.flatnonzero(keep)[last]
    h, v = xp.reshape(held, (-1, 2)), xp.reshape(hvalid, (-1,))
    upd = np.zeros(h.shape[0], dtype=bool)
    upd[idx[last]] = True
    vals = np.zeros((h.shape[0], 2))
    vals[idx[last]] = np.asarray(mm)[sel]
    vv = np.zeros(h.shape[0], dtype=bool)
    vv[idx[last]] = np.asarray(valid)[sel]
    upd = xp.asarray(upd)
    h = xp.where(upd[:, None], xp.asarray(vals), h)
    v = xp.where(upd, xp.asarray(vv), v)
    return xp.reshape(h, held.shape), xp.reshape(v, hvalid.shape)


def _record_estimate(xp, traj, e, valid, age, act, is_single, raw, total, rigid, B, I):
    """One step's estimator outputs for the trajectories (weights and ages as the scalar estimators report)."""
    onehot = (xp.arange(I)[None, :] == act).astype(float)
    w = onehot
    if raw is not None:
        ok = (total > 0.0)[:, None]
        w_m = xp.where(ok, raw / xp.where(ok, total[:, None], 1.0), 0.0)
        w = xp.where(is_single[:, None], onehot, w_m)
    traj["est"].append(e)
    traj["valid"].append(valid)
    traj["w"].append(w)
    traj["age"].append(age)
    if rigid is not None:
        roll, roll_ok, is_r = rigid
        traj["roll"].append(xp.where(is_r, roll, 0.0))
        traj["rv"].append(is_r & roll_ok)
    else:
        traj["roll"].append(xp.zeros(B))
        traj["rv"].append(xp.zeros(B, dtype=bool))


def _camera_records(ft, sent, xy_px, valid, mode, cparams, names, dt, B) -> list[dict]:
    """Every point's frames per camera, in publication order (:class:`fgs_nodes.core.engine.CameraRecord`): the
    frames of the table ``ft`` (:class:`~.batch_camera.FrameTable`) that are ``sent`` (published within the run),
    with the centroids ``xy_px`` (F, 2) [px], ``valid`` and ``mode`` codes the loop made."""
    C = len(names)
    idx = np.flatnonzero(sent)
    k_end = int(ft.k_read.max()) + 1 if len(ft.k_read) else 1
    idx = idx[np.argsort((ft.b[idx] * C + ft.c[idx]) * k_end + ft.k_read[idx], kind="stable")]   # point, camera, step
    bounds = np.searchsorted(ft.b[idx] * C + ft.c[idx], np.arange(B * C + 1))
    out = []
    for b in range(B):
        rec = {}
        for c, name in enumerate(names):
            f = idx[bounds[b * C + c]:bounds[b * C + c + 1]]
            p = cparams[b][c]
            x, y = xy_px[f, 0], xy_px[f, 1]
            rec[name] = CameraRecord(name, p.camera_id, p.role, stamp_s=ft.k_read[f] * dt, frame_seq=ft.seq[f],
                                     valid=valid[f], x_px=x, y_px=y, x_mm=x * p.pixel_mm, y_mm=y * p.pixel_mm,
                                     exposure_s=np.full(len(f), float(p.exposure_s)), step=ft.k_pub[f],
                                     mode=mode[f].astype(np.int64), snr=ft.snr[f], flux_e=ft.flux_e[f])
        out.append(rec)
    return out


def _results(scs, plants, traj, records, B, K, dt) -> list[Result]:
    """Each point's :class:`Result` from the kept trajectories, the post-loop arrays computed as the scalar
    engine computes them (so its metrics are the scalar engine's to the bit)."""
    from .model import scenario_gyro_series
    stack = {k: np.asarray(np.stack(v)) if v else None for k, v in traj.items() if k not in ("fsm", "cmd")}
    fsm = np.concatenate([np.asarray(a) for a in traj["fsm"]])
    cmd = np.concatenate([np.asarray(a) for a in traj["cmd"]])
    t_all = np.arange(K) * dt
    out = []
    for b, sc in enumerate(scs):
        pl = plants[b]
        att = disturbance_modes(sc.nodes["disturbance"]).attitude_rad(t_all) if K else np.zeros((0, 3))
        f = np.ascontiguousarray(fsm[:, b])
        gyro = scenario_gyro_series(sc)
        integ = stack["int"][:, b] if stack["int"] is not None else np.zeros((K, 2))
        out.append(Result(sc, t_all, att, f, np.ascontiguousarray(cmd[:, b]), integ, stack["est"][:, b],
                          stack["valid"][:, b], stack["w"][:, b], stack["age"][:, b], records[b],
                          pl.camera_truth_mm(att, f[:, 0], f[:, 1]), pl.science_truth_mm(att, f[:, 0], f[:, 1]),
                          pl.science_mm, pl.plate_scale_arcsec_per_mm, roll_rad=stack["roll"][:, b],
                          roll_valid=stack["rv"][:, b],
                          gyro_t_s=(gyro.t_ns * 1e-9) if gyro is not None else np.zeros(0),
                          gyro_rate_rad_s=gyro.rate_rad_s if gyro is not None else np.zeros((0, 3))))
    return out
