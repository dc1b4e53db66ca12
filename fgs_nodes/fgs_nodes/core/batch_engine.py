"""Batched reference engine: one run advances ``B`` scenario points together.

Every per-point state is an array with a leading batch axis: the attitude, the plant, the cameras'
schedules, integration and readout (:mod:`.batch_camera`), the guider's modes as a masked state
machine, the estimator's holds and weights (single, multi and rigid in one batch, each point its own
mode), the PI controller and the FSM. The step is the scalar engine's (:func:`fgs_nodes.core.engine.run`,
the same order: disturbance → plant → cameras → estimator → controller), each step function's
arithmetic done on arrays in the scalar code's order, and
each point draws the scalar engine's named random streams, so **each point's loop is the scalar engine's
run of that point to the bit** (frames, estimates, commands, FSM angles).

Points of one batch share their structure (:func:`structure_key`: step, steps, cameras and roles,
estimator inputs, projection, whether the loop is closed); parameters, seeds and disturbances differ.

The metrics are taken on the fly (:mod:`.batch_stats`): blocks of steps are traced for every focal-plane
point (:class:`.batch_trace.FieldTrace`) and folded into running sums, so memory does not grow with the
run. They equal the scalar engine's metrics to about 1e-12 relative, not to the bit: the field trace
is arranged to round less than the scalar one (whose own rounding is 3e-11 mm on a 0.03 mm science-star
displacement) and the sums run block by block, not over the whole run as ``numpy.std`` does. With
``trajectories=True`` the batch also returns each point's full :class:`~fgs_nodes.core.engine.Result`,
whose metrics are the scalar engine's to the bit (small batches).

What it does not run (:func:`unsupported`, the callers run those points on the scalar engine): the
``kalman`` estimator, cameras with dropouts, a recorded attitude series and a roll actuator.
Frames of cameras with a latency wait in a pool until their publication step. The array module is looked up
once (``xp``, default numpy) and the loop uses only the numpy API, no in-place updates (but for the scatter
of frames published late, with a latency).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from . import camera as cam
from .batch_camera import CameraBatch
from .batch_camera import unsupported as camera_unsupported
from .batch_stats import RunStats
from .raytrace import CameraStepTrace, FieldTrace
from .engine import CameraRecord, Result
from .estimator import MIN_SPREAD_MM
from .metrics import RunInfo
from .model import camera_params, controller_params, disturbance_modes, estimator_params, plant_model
from .scenario import Scenario

HOLD_MODES = ("single", "multi", "rigid")
BLOCK_ELEMENTS = 1 << 18   # a block of steps holds about this many (step, point, camera) rays
FIELD_ELEMENTS = 1 << 13   # the metrics trace this many (step, point, star) at a time (temporaries in cache)


def structure_key(sc: Scenario) -> tuple:
    """What the points of one batch share: step, steps, cameras and which are roll sensors, estimator inputs,
    projection, science layout, loop closed (the estimator mode may differ between single, multi and rigid)."""
    est = sc.nodes["estimator"]
    return (sc.dt_s, sc.n_steps, tuple(sc.cameras), tuple(sc.nodes[c]["role"] == "roll_sensor" for c in sc.cameras),
            tuple(est["inputs"]), sc.nodes["optics_plant"]["projection"], bool(sc.settings["loop_closed"]),
            len(sc.nodes["optics_plant"].get("science_x_mm") or ()) if sc.nodes["optics_plant"]["science_layout"]
            == "custom" else sc.nodes["optics_plant"]["science_layout"])


def unsupported(sc: Scenario) -> str | None:
    """Why the batch cannot run ``sc`` as the scalar engine does (None: it can)."""
    mode = sc.nodes["estimator"]["mode"]
    if mode not in HOLD_MODES:
        return f"estimator mode {mode}"
    if sc.nodes["disturbance"].get("attitude_csv"):
        return "a recorded attitude series"
    if sc.nodes.get("roll_actuator") is not None:
        return "a roll actuator"
    for c in camera_params(sc):
        why = camera_unsupported(c)
        if why:
            return f"{c.name}: {why}"
    return None


MAX_BATCH = 256   # points per batch at most (memory, and work to hand out)
MIN_BATCH = 8     # a group is split over the workers down to batches of this many


def plan_batches(scenarios: Sequence[Scenario], workers: int | None = None, *, max_batch: int = MAX_BATCH,
                 min_batch: int = MIN_BATCH) -> list[tuple[str, list[int]]]:
    """Tasks for a set of points: grouped by :func:`structure_key`, each group split into batches of at most
    ``max_batch`` points and over ``workers`` (worker processes; None: one) down to ``min_batch`` points a batch;
    a point the batch does not run (:func:`unsupported`) alone, on the scalar engine. Returns ``("batch" or
    "scalar", indices into scenarios)`` per task, ordered by first index."""
    groups: dict = {}
    out = []
    for i, sc in enumerate(scenarios):
        if unsupported(sc):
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
        Called with the fraction done (0..1) about every 10 % of the run.

    Returns
    -------
    BatchResult
    """
    wall0 = time.perf_counter()
    xp = np if xp is None else xp
    _check(scenarios)
    scs = list(scenarios)
    B, s0 = len(scs), scs[0]
    dt, K = s0.dt_s, s0.n_steps
    closed = bool(s0.settings["loop_closed"])
    cparams = [camera_params(s) for s in scs]
    plants = [plant_model(s.nodes["optics_plant"], c) for s, c in zip(scs, cparams)]
    eps_ = [estimator_params(s) for s in scs]
    cps = [controller_params(s) for s in scs]
    modes = [disturbance_modes(s.nodes["disturbance"]) for s in scs]
    names = list(s0.cameras)
    C = len(names)
    traced, rolls = plants[0].traced, plants[0].roll_sensors
    order = list(traced) + list(rolls)                     # truth columns -> camera order
    perm = [order.index(i) for i in range(C)]
    cams = CameraBatch(cparams, [s.seed for s in scs], s0.duration_s, xp)
    steps = CameraStepTrace(plants, xp) if traced else None
    field = FieldTrace([p.optics for p in plants], xp, first=len(traced))
    rsc_k = xp.asarray(np.array([p.rsc_mm_per_rad for p in plants], dtype=float).reshape(B, len(rolls)))

    # the estimator: holds (B, I), each point's mode, weights, ages
    inputs = list(eps_[0].inputs)
    I = len(inputs)
    cam_of = [names.index(n) for n in inputs]
    f_arr = lambda f, dtype=float: xp.asarray(np.array([f(e) for e in eps_], dtype=dtype))   # noqa: E731
    is_single = f_arr(lambda e: e.mode == "single", bool)
    is_multi = f_arr(lambda e: e.mode == "multi", bool)
    any_multi, any_rigid = bool(is_multi.any()), any(e.mode == "rigid" for e in eps_)
    act = f_arr(lambda e: e.inputs.index(e.active_camera), np.int64)[:, None]
    act_flat = xp.arange(B) * I + act[:, 0]
    wt = f_arr(lambda e: e.weights).reshape(B, I)
    decay = f_arr(lambda e: e.decay_s)[:, None]
    max_age = f_arr(lambda e: e.max_age_s)[:, None]
    pos = xp.asarray(np.array([e.positions_mm if e.positions_mm else [(0.0, 0.0)] * I for e in eps_],
                              dtype=float).reshape(B, I, 2))
    corr = f_arr(lambda e: (e.correction_x_mm, e.correction_y_mm)).reshape(B, 2)
    held = xp.zeros((B, I, 2))                       # the held centroids (x, y) [mm]
    hstamp = xp.zeros((B, I))
    hvalid = xp.zeros((B, I), dtype=bool)
    identity = cam_of == list(range(C))

    # the controller (core.control) on (B, 2) arrays, columns (tip, tilt) driven by (y, x): tilt =
    # -kp_x x - ki_x ix is (-kp_x) x + (-ki_x) ix to the bit, and (tilt > 0) == (x < 0) is (tilt > 0) == (-x > 0)
    c_arr = lambda f: xp.asarray(np.array([f(c) for c in cps], dtype=float))   # noqa: E731
    kp = xp.stack([c_arr(lambda c: c.kp_y_rad_per_mm), -c_arr(lambda c: c.kp_x_rad_per_mm)], axis=-1)
    ki = xp.stack([c_arr(lambda c: c.ki_y_rad_per_mm_s), -c_arr(lambda c: c.ki_x_rad_per_mm_s)], axis=-1)
    sgn = xp.asarray([1.0, -1.0])
    lim = c_arr(lambda c: c.limit_rad)[:, None]
    a_fsm = c_arr(lambda c: 1.0 - math.exp(-dt / c.tau_s))[:, None]
    integ = cmd = u = xp.zeros((B, 2))              # integrators (y, x) [mm s], command and FSM (tip, tilt) [rad]

    stats = RunStats([RunInfo.from_scenario(s) for s in scs], np.stack([p.science_mm for p in plants]), xp)
    n_traced = len(traced)
    frames: list[tuple] = []
    traj: dict[str, list] = {k: [] for k in ("fsm", "cmd", "int", "est", "valid", "w", "age", "roll", "rv")}
    chunk = int(max(16, min(1024, BLOCK_ELEMENTS // max(1, B * max(1, n_traced)))))
    sub = int(max(1, min(chunk, FIELD_ELEMENTS // max(1, B * field.r0[0].shape[1]))))
    next_report = 0.1
    roll_zero = xp.zeros((B, len(rolls)))
    mixed = any_multi or any_rigid
    raw = total = None
    next_event = float((cams.next_readout - cams.exposure).min())
    latent = bool((cams.latency > 0.0).any())
    pool, pool_min = xp.zeros((0, 13)), math.inf     # read out, not yet published: b, c, available, k, fields
    slot_of = np.array([inputs.index(n) if n in inputs else -1 for n in names])

    for k0 in range(0, K, chunk):
        k1 = min(K, k0 + chunk)
        t_blk = np.arange(k0, k1) * dt
        att = xp.asarray(np.stack([m.attitude_rad(t_blk) for m in modes], axis=1))     # (T, B, 3)
        if steps is not None:
            rays_r, rays_p = steps.rays(att)
        fsm_blk, cmd_blk = [], []
        for kk in range(k1 - k0):
            k = k0 + kk
            t = k * dt
            # 3. cameras: the truth with the applied FSM state u_k; integrate; read out where due
            if t >= next_event - cam.TIME_EPS_S:   # some camera's shutter is open (the scalar engine's gate)
                due = cams.due(t)
                expo = due if cams.instantaneous else cams.exposing(t)
                parts = []
                if steps is not None:
                    parts.append(steps.step(rays_r[:, kk], rays_p[:, kk], u[:, 0], u[:, 1]))
                if rolls:
                    parts.append(xp.stack([att[kk, :, 2, None] * rsc_k, roll_zero], axis=-1))
                xy = parts[0] if len(parts) == 1 else xp.concatenate(parts, axis=1)
                if perm != list(range(C)):
                    xy = xy[:, perm]
                if not cams.instantaneous:
                    cams.integrate(expo, t, xy)
                if bool(due.any()):
                    fr = cams.read_out(due, t, xy)
                    pub = fr["frame"]
                    bi, ci = xp.nonzero(pub)
                    fields = xp.concatenate([fr["seq"][..., None], fr["valid"][..., None], fr["xy_px"], fr["xy_mm"],
                                             xp.stack([fr["mode"], fr["snr"], fr["flux_e"]], axis=-1)],
                                            axis=-1)[bi, ci]                         # (n, 9)
                    if latent:   # read out, published at the first step at or after stamp + latency
                        new = xp.concatenate([xp.stack([bi * 1.0, ci * 1.0, t + cams.latency[bi, ci],
                                                        xp.full(bi.shape, float(k))], axis=-1), fields], axis=-1)
                        pool = xp.concatenate([pool, new])
                        pool_min = float(pool[:, 2].min()) if len(pool) else math.inf
                    else:
                        frames.append((k, bi, ci, k, fields))
                        # 3b. published at once (no latency): the zero-order hold of every input
                        mm = fr["xy_mm"] if identity else fr["xy_mm"][:, cam_of]
                        p_in = (pub if identity else pub[:, cam_of]) & xp.isfinite(mm).all(axis=-1)
                        held = xp.where(p_in[..., None], mm, held)
                        hstamp = xp.where(p_in, t, hstamp)
                        hvalid = xp.where(p_in, fr["valid"] if identity else fr["valid"][:, cam_of], hvalid)
                next_event = float((cams.next_readout if cams.instantaneous else
                                    cams.next_readout - cams.exposure).min())
            # 3b. (with a latency) the frames whose readout and processing are over by t_k, in readout order
            if latent and t >= pool_min - cam.TIME_EPS_S:
                now = t >= pool[:, 2] - cam.TIME_EPS_S
                out_, pool = pool[now], pool[~now]
                pool_min = float(pool[:, 2].min()) if len(pool) else math.inf
                bi, ci = out_[:, 0].astype(np.int64), out_[:, 1].astype(np.int64)
                frames.append((k, bi, ci, out_[:, 3].astype(np.int64), out_[:, 4:]))
                held, hstamp, hvalid = _hold_latest(xp, held, hstamp, hvalid, bi, ci, out_[:, 3] * dt, out_[:, 5] > 0.5,
                                                    out_[:, 8:10], slot_of, I)
            # 4. estimator (core.estimator: estimate_single, age_weights, estimate_multi, rigid_fit)
            age = t - hstamp                 # an input with no frame yet: stamp 0, age t (its weight is 0)
            usable = hvalid & (age <= max_age)   # hvalid: false before an input's first frame
            valid = xp.take(xp.reshape(usable, (-1,)), act_flat)
            e = xp.where(valid[:, None], xp.take(xp.reshape(held, (-1, 2)), act_flat, axis=0), 0.0)   # (B, 2) x, y
            if mixed:
                raw = xp.where(usable, wt * xp.exp(-xp.maximum(age, 0.0) / decay), 0.0)
                total, sxy = 0.0, 0.0
                for i in range(I):
                    total = total + raw[:, i]
                    sxy = sxy + raw[:, i, None] * held[:, i]
                ok = total > 0.0
                safe = xp.where(ok, total, 1.0)
                if any_multi:
                    e = xp.where(is_multi[:, None], xp.where(ok[:, None], sxy / safe[:, None], 0.0), e)
                    valid = xp.where(is_multi, ok, valid)
                if any_rigid:
                    rxy, roll, roll_ok = _rigid(xp, raw, total, safe, ok, pos, held, corr, I)
                    is_r = ~(is_single | is_multi)
                    e, valid = xp.where(is_r[:, None], rxy, e), xp.where(is_r, ok, valid)
            if trajectories:
                _record_estimate(xp, traj, e, valid, age, act, is_single, raw, total,
                                 (roll, roll_ok, ~(is_single | is_multi)) if any_rigid else None, B, I)
            # 5. controller and FSM (core.control.pi_update, fsm_update)
            fsm_blk.append(u)
            if closed:
                use = valid[:, None]         # e is finite: the hold keeps only finite centroids
                ey = e[:, ::-1]                                          # (y, x)
                i_new = integ + ey * dt
                c_new = kp * ey + ki * i_new
                if bool((xp.abs(c_new) > lim).any()):   # anti-wind-up: an axis clipped keeps its integrator
                    wind = (xp.abs(c_new) > lim) & ((c_new > 0) == (ey * sgn > 0)) & (ey != 0.0)
                    i_new = xp.where(wind, integ, i_new)
                    c_new = xp.where(wind, kp * ey + ki * i_new, c_new)
                integ = xp.where(use, i_new, integ)
                cmd = xp.where(use, xp.minimum(xp.maximum(c_new, -lim), lim), cmd)
                u = u + a_fsm * (cmd - u)
            cmd_blk.append(cmd)
            if trajectories:
                traj["int"].append(integ[:, ::-1])
            if progress is not None and (k + 1) >= next_report * K:
                progress((k + 1) / K)
                next_report += 0.1
        # the block's metrics: every focal-plane point traced with the applied FSM angles
        fsm_a, cmd_a = xp.stack(fsm_blk), xp.stack(cmd_blk)                            # (T, B, 2)
        for j0 in range(0, k1 - k0, sub):
            j1 = min(k1 - k0, j0 + sub)
            sci = field.displacement_mm(att[j0:j1], fsm_a[j0:j1, :, 0], fsm_a[j0:j1, :, 1])
            parts = []
            if steps is not None:
                parts.append(steps.step(rays_r[:, j0:j1], rays_p[:, j0:j1], fsm_a[j0:j1, :, 0], fsm_a[j0:j1, :, 1]))
            if rolls:
                rx_ = att[j0:j1, :, 2, None] * rsc_k[None]
                parts.append(xp.stack([rx_, xp.zeros_like(rx_)], axis=-1))
            cam_truth = parts[0] if len(parts) == 1 else xp.concatenate(parts, axis=2)
            if perm != list(range(C)):
                cam_truth = cam_truth[:, :, perm]
            stats.add(t_blk[j0:j1], cam_truth, sci, cmd_a[j0:j1])
        if trajectories:
            traj["fsm"].append(fsm_a)
            traj["cmd"].append(cmd_a)

    records = _camera_records(frames, cparams, names, dt, B)
    metrics = [stats.metrics(b, plants[b].plate_scale_arcsec_per_mm, {n: r.stamp_s for n, r in records[b].items()})
               for b in range(B)]
    results = _results(scs, plants, traj, records, B, K, dt) if trajectories else None
    return BatchResult(scs, metrics, records, results, time.perf_counter() - wall0)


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


def _hold_latest(xp, held, hstamp, hvalid, bi, ci, stamp, valid, mm, slot_of, I):
    """:func:`fgs_nodes.core.estimator.hold` of frames published at one step, in readout order (the latest per input
    stays held): ``bi``, ``ci`` point and camera of each, ``stamp`` [s], ``valid``, ``mm`` (n, 2) [mm]."""
    slot = np.asarray(slot_of)[np.asarray(ci)]
    keep = (slot >= 0) & np.all(np.isfinite(np.asarray(mm)), axis=-1)
    idx = np.asarray(bi)[keep] * I + slot[keep]
    if not len(idx):
        return held, hstamp, hvalid
    last = len(idx) - 1 - np.unique(idx[::-1], return_index=True)[1]     # the latest of each input
    sel = np.flatnonzero(keep)[last]
    flat = lambda a: xp.reshape(a, (-1,) + a.shape[2:])   # noqa: E731
    h, s_, v = flat(held), flat(hstamp), flat(hvalid)
    upd = xp.zeros(h.shape[0], dtype=bool)
    upd[idx[last]] = True      # a scatter (numpy, CuPy); only with a camera latency
    vals = xp.zeros_like(h)
    vals[idx[last]] = mm[sel]
    st = xp.zeros_like(s_)
    st[idx[last]] = stamp[sel]
    vv = xp.zeros_like(v)
    vv[idx[last]] = valid[sel]
    h = xp.where(upd[:, None], vals, h)
    s_ = xp.where(upd, st, s_)
    v = xp.where(upd, vv, v)
    return xp.reshape(h, held.shape), xp.reshape(s_, hstamp.shape), xp.reshape(v, hvalid.shape)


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


def _camera_records(frames, cparams, names, dt, B) -> list[dict]:
    """Every point's frames per camera, in publication order (:class:`fgs_nodes.core.engine.CameraRecord`);
    ``frames``: per step with frames ``(k published, point, camera, k read out, fields)``, fields (n, 9) seq, valid,
    x_px, y_px, x_mm, y_mm, mode code, snr, flux_e."""
    k = np.concatenate([np.full(len(f[1]), f[0], dtype=np.int64) for f in frames] or [np.zeros(0, np.int64)])
    bi = np.concatenate([np.asarray(f[1]) for f in frames] or [np.zeros(0, np.int64)])
    ci = np.concatenate([np.asarray(f[2]) for f in frames] or [np.zeros(0, np.int64)])
    kr = np.concatenate([np.broadcast_to(np.asarray(f[3]), (len(f[1]),)) for f in frames] or [np.zeros(0, np.int64)])
    fields = np.concatenate([np.asarray(f[4]) for f in frames] or [np.zeros((0, 9))])
    order = np.lexsort((kr, ci, bi))
    k, bi, ci, kr, fields = k[order], bi[order], ci[order], kr[order], fields[order]
    bounds = np.searchsorted(bi * len(names) + ci, np.arange(B * len(names) + 1))
    out = []
    for b in range(B):
        rec = {}
        for c, name in enumerate(names):
            s = slice(bounds[b * len(names) + c], bounds[b * len(names) + c + 1])
            p, f, n = cparams[b][c], fields[s], s.stop - s.start
            rec[name] = CameraRecord(name, p.camera_id, p.role, stamp_s=kr[s] * dt, frame_seq=f[:, 0].astype(np.int64),
                                     valid=f[:, 1].astype(bool), x_px=f[:, 2], y_px=f[:, 3], x_mm=f[:, 4],
                                     y_mm=f[:, 5], exposure_s=np.full(n, float(p.exposure_s)), step=k[s],
                                     mode=f[:, 6].astype(np.int64), snr=f[:, 7], flux_e=f[:, 8])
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
