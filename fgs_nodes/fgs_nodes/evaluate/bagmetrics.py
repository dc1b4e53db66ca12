"""Metrics of a recorded bag (spec §8), plus the flight-data analysis (§9) when an RSC is present.

The science and FSC metrics are computed by the same function the reference
engine uses in-process (``core.engine.compute_metrics``), on arrays rebuilt
from the bag, so a bag of an engine run gives the engine's numbers.

A bag without ``/fgs/scenario`` (e.g. a foreign ``ros2 bag record``) is still
evaluated: camera names, roles and the estimator mode come from the messages,
the plate scale from ``default_plate_scale_arcsec_per_um`` (CLI
``--plate-scale``), and what could not be evaluated is listed under
``"missing"``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import topics as T
from ..bag import BagData, parse_scenario
from ..core import flight_analysis as fa
from ..core import gate
from ..core.camera import CameraParams
from ..core.metrics import RunInfo, compute_metrics
from ..core.engine import sigma_sci_without_roll_loop_arcsec
from ..core.model import roll_actuator_params, roll_boresight_per_image, scenario_plant_model
from ..core.roll import initial_applied_rad, roll_metrics
from ..core.scenario import Scenario

DEFAULT_PLATE_SCALE_ARCSEC_PER_UM = 0.0376  # spec §2, SuperBIT (also kept for GigaBIT)
RSC_ARCSEC_PER_PX = 2.37                    # spec §2, IMX264 roll star camera


@dataclass
class Context:
    """What evaluation knows about a bag beyond its arrays.

    Attributes
    ----------
    scenario : Scenario or None
    plate_scale_arcsec_per_mm : float
        [arcsec/mm]
    science_mm : ndarray, shape (S, 2)
        [mm] nominal science-star positions, NaN when unknown.
    camera_positions_mm : dict[str, tuple[float, float]]
        [mm] camera name -> nominal (x, y), NaN when unknown.
    pixel_um : dict[str, float]
        [µm] camera name -> pixel pitch (from the scenario, else the median x_mm/x_px).
    missing : list of str
        What could not be evaluated or was defaulted, for the report.
    """

    scenario: Scenario | None
    plate_scale_arcsec_per_mm: float
    science_mm: np.ndarray
    camera_positions_mm: dict
    pixel_um: dict
    missing: list[str]


def scenario_of(data: BagData) -> Scenario | None:
    """The scenario the bag carries, or None."""
    return parse_scenario(data.scenario_yaml) if data.scenario_yaml else None


def context(data: BagData, *, default_plate_scale_arcsec_per_um: float = DEFAULT_PLATE_SCALE_ARCSEC_PER_UM,
            scenario: Scenario | None = None) -> Context:
    """Scenario knowledge for ``data``: from ``/fgs/scenario``, a given ``scenario``, or defaults (listed as missing)."""
    sc = scenario if scenario is not None else scenario_of(data)
    missing: list[str] = []
    pix = {}
    for name, c in data.cameras.items():
        m = np.abs(c.x_px) > 1e-12
        pix[name] = float(np.median(c.x_mm[m] / c.x_px[m]) * 1e3) if m.any() else float("nan")
    S = data.science_truth_mm.shape[1] if data.science_truth_mm.ndim == 3 else 0
    if sc is not None:
        plant = scenario_plant_model(sc)
        pos = {n: (sc.nodes[n]["position_x_mm"], sc.nodes[n]["position_y_mm"]) for n in sc.cameras}
        pix.update({n: sc.nodes[n]["pixel_um"] for n in sc.cameras})
        return Context(sc, plant.plate_scale_arcsec_per_mm, plant.science_mm, pos, pix, missing)
    missing.append("/fgs/scenario (resolved scenario YAML) is absent: "
                   f"plate scale taken as {default_plate_scale_arcsec_per_um} arcsec/um (--plate-scale); "
                   "nominal science-star and FSC positions unknown, so no fitted rotation centre and no "
                   "to-scale focal-plane layout; settle_s taken as 0; seed, geometry and projection unknown")
    return Context(None, default_plate_scale_arcsec_per_um * 1e3, np.full((S, 2), np.nan),
                   {n: (np.nan, np.nan) for n in data.cameras}, pix, missing)


def run_info_of_messages(data: BagData, duration_s: float) -> RunInfo:
    """The :class:`~fgs_nodes.core.metrics.RunInfo` of a bag without ``/fgs/scenario``, from its messages.

    Camera roles and pixel pitches [µm] (median x_mm/x_px of the valid frames) come from
    the Centroid messages, the estimator mode from the Estimate messages; the rest is
    ``'unknown'``, ``settle_s`` 0 and ``duration_s`` [s] as given.
    """
    pixel_um = {}
    for n, c in data.cameras.items():
        ok = c.valid & (np.abs(c.x_px) > 0)
        pixel_um[n] = float(np.median(c.x_mm[ok] / c.x_px[ok]) * 1e3) if ok.any() else float("nan")
    return RunInfo(name="unknown (no /fgs/scenario)", geometry="unknown",
                   estimator_mode=data.estimate_mode or "unknown", projection="unknown", seed=None,
                   duration_s=duration_s, settle_s=0.0,
                   cameras=tuple(data.truth_camera_names) or tuple(sorted(data.cameras)),
                   roles={n: c.role for n, c in data.cameras.items()}, pixel_um=pixel_um)


def _truth_in_order(data: BagData, names: list[str]) -> np.ndarray:
    idx = [data.truth_camera_names.index(n) for n in names]
    return data.camera_truth_mm[:, idx, :]


def _series_t(data: BagData, steps, stamps, sc: Scenario | None):
    # step * dt reproduces the engine's time base exactly; header stamps otherwise
    return np.asarray(steps) * sc.dt_s if sc is not None else np.asarray(stamps)


def roll_loop_metrics(data: BagData, sc: Scenario | None, truth_step, t_s, science_truth_mm,
                      plate_scale_arcsec_per_mm: float) -> dict | None:
    """The roll loop's figures of a bag with a roll actuator (:func:`fgs_nodes.core.roll.roll_metrics`, as the
    engine's ``Result.metrics``): over the truth rows ``truth_step`` (times ``t_s`` [s], science truth
    ``science_truth_mm``) that have an estimate and an applied angle (``/fgs/roll/state``; r_0 is
    :func:`fgs_nodes.core.roll.initial_applied_rad`); the roll residual from the disturbance's roll the bag
    holds (``/fgs/attitude``, the attitude before the actuator; a row without one is left out of it). None
    without a roll_actuator block or its state."""
    rp = roll_actuator_params(sc) if sc is not None else None
    if rp is None or data.roll_state_step.size == 0 or data.estimate_step.size == 0:
        return None
    applied = {0: initial_applied_rad(rp, sc.seed)}
    applied.update(zip(data.roll_state_step.tolist(), data.roll_state_rad.tolist()))
    steps = np.asarray(truth_step)
    keep = np.isin(steps, data.estimate_step) & np.array([k in applied for k in steps.tolist()], dtype=bool)
    if keep.sum() < 2:
        return None
    i = np.searchsorted(data.estimate_step, steps[keep])
    roll = dict(zip(data.attitude_step.tolist(), data.attitude_rad[:, 2].tolist())) if data.attitude_rad.size else {}
    return roll_metrics(np.asarray(t_s)[keep], [applied[k] for k in steps[keep].tolist()], data.estimate_roll_rad[i],
                        data.estimate_roll_valid[i], np.asarray(science_truth_mm)[keep], plate_scale_arcsec_per_mm, sc,
                        [roll.get(k, np.nan) for k in steps[keep].tolist()],
                        roll_boresight_per_image(sc.nodes["optics_plant"]))


def without_roll_loop(sc: Scenario, part: dict | None) -> float:
    """σ̄_sci [arcsec] without the roll loop: :func:`fgs_nodes.core.engine.sigma_sci_without_roll_loop_arcsec` of the
    bag's scenario (its seed), over the recorded span of a partial run (``part``, :func:`partial_run`)."""
    if part is not None and part["recorded_s"] > 0:
        sc = sc.with_overrides(duration_s=part["recorded_s"])
    return sigma_sci_without_roll_loop_arcsec(sc)


def frame_stamps_s(data: BagData, names, sc: Scenario | None) -> dict:
    """Frame stamps per camera; lockstep stamps (all within 1 µs of the step grid) are snapped to k·dt,
    the engine's time base, so ns rounding in the bag does not show in the interval statistics."""
    out = {}
    for n in names:
        if n not in data.cameras:
            continue
        st = data.cameras[n].stamp_s
        if sc is not None and st.size:
            k = np.round(st / sc.dt_s)
            if np.all(np.abs(st - k * sc.dt_s) < 1e-6):
                st = k * sc.dt_s
        out[n] = st
    return out


def weights_summary(data: BagData) -> dict:
    """Estimator weights over time: per input mean, min, max, fraction of steps it dominates (> 0.5),
    fraction of steps it was used (a valid estimate with a weight > 0), and the age of its latest
    frame (mean, max; before its first frame an input's age counts from the run's start, and bags of
    earlier versions carry NaN there, left out; None if no step has one)."""
    out = {}
    if data.weights.size == 0:
        return out
    valid = data.estimate_valid
    for i, n in enumerate(data.estimate_inputs):
        w = data.weights[:, i]
        a = data.ages_s[:, i]
        a = a[np.isfinite(a)]  # earlier versions: NaN before an input's first frame
        out[n] = {"mean": float(w.mean()), "min": float(w.min()), "max": float(w.max()),
                  "std": float(w.std()), "fraction_dominant": float(np.mean(w > 0.5)),
                  "fraction_used": float(np.mean(valid & (w > 0))),
                  "age_mean_s": float(a.mean()) if a.size else None, "age_max_s": float(a.max()) if a.size else None}
    return out


def screen_centroids(data: BagData, sc: Scenario | None) -> tuple[BagData, dict[str, dict[str, int]]]:
    """The bag's centroids that pass the estimator's checks (:func:`fgs_nodes.core.gate.check_centroid`),
    and what the others failed: ``{camera: {reason: n}}``.

    A bag holds what was on the wire, including what a node rejected (a stray publisher, a broken
    bench camera); the metrics are computed on the frames that pass. Frames are checked in stamp
    order, against the camera's id and detector from the scenario (without one: finite values and the
    camera's most common id), with "now" the last per-step stamp of the bag (a frame stamped beyond
    the run is in the future) and the first one, less the tolerance, the earliest.
    """
    stamps = [a for a in (data.truth_t_s, data.estimate_t_s, data.attitude_t_s) if a.size]
    tol, gap = ((sc.nodes["estimator"]["future_tolerance_s"], sc.nodes["estimator"]["max_frame_gap"])
                if sc is not None else (0.5, 2 ** 31))
    now = max(float(a.max()) for a in stamps) if stamps else np.inf
    earliest = min(float(a.min()) for a in stamps) - tol if stamps else -np.inf
    kept, counts = {}, {}
    for name, c in data.cameras.items():
        if sc is not None and name in sc.nodes:
            p = gate.GateParams.for_camera(CameraParams.from_params(name, sc.nodes[name]), future_tolerance_s=tol,
                                           max_frame_gap=max(gap, len(c.stamp_s)))
        else:
            p = gate.GateParams(c.camera_id, np.inf, np.inf, 1.0, tol, max(gap, len(c.stamp_s)))
        state, ok, why = gate.GateState(), np.zeros(len(c.stamp_s), bool), {}
        for i in range(len(c.stamp_s)):
            reason, new = gate.check_centroid(p, state, camera_id=c.camera_id if c.camera_ids is None else
                                              int(c.camera_ids[i]), frame_seq=int(c.frame_seq[i]),
                                              valid=bool(c.valid[i]), x_px=c.x_px[i], y_px=c.y_px[i],
                                              x_mm=c.x_mm[i], y_mm=c.y_mm[i], stamp_s=c.stamp_s[i], now_s=now,
                                              earliest_s=earliest)
            if reason is None:
                state, ok[i] = new, True
            else:
                why[reason] = why.get(reason, 0) + 1
        if why:
            counts[name] = dict(sorted(why.items()))
            fields = {f.name: (v[ok] if isinstance(v := getattr(c, f.name), np.ndarray) else v)
                      for f in dataclasses.fields(c)}
            c = type(c)(**fields)
        kept[name] = c
    return (dataclasses.replace(data, cameras=kept) if counts else data), counts


def rejections_summary(data: BagData) -> dict | None:
    """What the graph's nodes rejected of what they received (``/diagnostics``): ``{"total": n,
    "by_node": {node: {topic: {reason: n}}}, "by_reason": {reason: n}}``; None when the bag has no
    ``/diagnostics`` (an engine run, or a bag recorded without them)."""
    if data.rejections is None:
        return None
    by_reason: dict[str, int] = {}
    for topics in data.rejections.values():
        for reasons in topics.values():
            for r, n in reasons.items():
                by_reason[r] = by_reason.get(r, 0) + n
    return {"total": sum(by_reason.values()), "by_node": data.rejections, "by_reason": dict(sorted(by_reason.items()))}


def frame_interval_stats(data: BagData) -> dict:
    """Per camera: frames, invalid frames, role, camera id and frame-interval min/p50/p95/max [s], seq gaps."""
    out = {}
    for n, c in data.cameras.items():
        iv = np.diff(c.stamp_s)
        d = {"frames": int(len(c.stamp_s)), "invalid_frames": int(np.sum(~c.valid)), "role": c.role,
             "camera_id": c.camera_id}
        if len(iv):
            d.update({"interval_min_s": float(iv.min()), "interval_p50_s": float(np.median(iv)),
                      "interval_p95_s": float(np.percentile(iv, 95)), "interval_max_s": float(iv.max()),
                      "seq_gaps": int(np.sum(np.diff(c.frame_seq) != 1))})
        out[n] = d
    return out


def rsc_analysis(data: BagData, ctx: Context) -> dict | None:
    """Flight-data analysis (spec §9) on the recorded centroids: passive FSC(s) vs the RSC."""
    return flight_analysis(data.cameras, ctx.pixel_um)


def flight_analysis(cameras, pixel_um) -> dict | None:
    """Flight-data analysis (spec §9) of one exposure's frames: passive FSC(s) vs the RSC (None without one);
    :func:`fgs_nodes.core.flight_analysis.analyse_cameras` (a bag's frames, or an engine run's)."""
    return fa.analyse_cameras(cameras, pixel_um)


PER_STEP_SERIES = ("attitude_step", "truth_step", "estimate_step", "command_step")   # steps 0..K-1 each
REALTIME_SPAN_TOLERANCE = 0.01   # a complete realtime run may miss this fraction of its best-effort steps


def partial_run(data: BagData, sc: Scenario | None) -> dict | None:
    """How much of the planned run the bag holds, when it is partial; None for a complete run.

    The recorded span is the step range of the longest per-step series (attitude, truth,
    estimate, command) times ``dt_s`` [s]; planned is ``scenario.duration_s`` [s]. The run is
    partial when the bag was recovered after being cut short (:attr:`BagData.recovered`) or
    the span falls short of the planned duration: by more than half a step in lockstep, by
    more than 1 % in realtime (best-effort topics may drop a few messages).

    Returns
    -------
    dict or None
        ``recorded_s``, ``planned_s`` (None without a scenario), ``fraction``, ``steps_recorded``,
        ``steps_planned`` and ``bag_recovered`` (the recovery's one-line summary, or None).
    """
    series = [getattr(data, k) for k in PER_STEP_SERIES if getattr(data, k).size]
    steps = max((int(s.max()) - int(s.min()) + 1 for s in series), default=0)
    if sc is not None:
        dt = sc.dt_s
    else:
        t = data.truth_t_s if data.truth_t_s.size > 1 else data.attitude_t_s
        dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    recorded = steps * dt
    planned = sc.duration_s if sc is not None else None
    short = False
    if planned is not None:
        tol = 0.5 * dt if sc.time_mode == "lockstep" else REALTIME_SPAN_TOLERANCE * planned
        short = recorded < planned - tol
    if not short and not data.recovered:
        return None
    return {"recorded_s": recorded, "planned_s": planned,
            "fraction": recorded / planned if planned else None, "steps_recorded": steps,
            "steps_planned": sc.n_steps if sc is not None else None, "bag_recovered": data.recovered}


def evaluate(data: BagData, *, default_plate_scale_arcsec_per_um: float = DEFAULT_PLATE_SCALE_ARCSEC_PER_UM,
             scenario: Scenario | None = None) -> tuple[dict, Context]:
    """All metrics of a bag as a JSON-ready dict.

    Parameters
    ----------
    data : BagData
        :func:`fgs_nodes.bag.read_bag` of the bag.
    default_plate_scale_arcsec_per_um : float
        [arcsec/µm] plate scale when the bag carries no scenario (``--plate-scale``).
    scenario : Scenario, optional
        Use this scenario instead of the one in the bag.

    Returns
    -------
    (dict, Context)
        The table of :func:`fgs_nodes.core.metrics.compute_metrics` (when the bag has the truth
        and the commands) plus the evaluation's extras (``missing``, ``topics``, frame
        intervals, estimator weights and use, received messages the nodes rejected
        (``input_rejections``), measured centroid rms [px], disturbance rms [arcsec],
        ``flight_analysis`` with an RSC, ``roll_actuator`` with a roll actuator (:func:`roll_loop_metrics`)
        and ``sigma_sci_without_roll_loop_arcsec`` (:func:`without_roll_loop`, simulated),
        ``partial`` when the bag holds less than the planned
        run, :func:`partial_run`: its metrics are over the steps recorded); and what was known
        of the run.
    """
    ctx = context(data, default_plate_scale_arcsec_per_um=default_plate_scale_arcsec_per_um, scenario=scenario)
    sc = ctx.scenario
    data, screened = screen_centroids(data, sc)
    missing = list(ctx.missing)
    if data.truth_step.size == 0:
        missing.append("/fgs/plant/truth is absent: no science or FSC residual metrics (σ̄_sci needs the truth)")
    if data.command_step.size == 0:
        missing.append("/fgs/fsm/command is absent: no FSM command statistics")
    for n in (sc.cameras if sc is not None else []):
        if n not in data.cameras:
            missing.append(f"{T.centroid_topic(n)} is absent")
    out: dict = {"bag": str(data.path), "scenario_in_bag": data.has_scenario, "missing": missing,
                 "topics": data.topics}
    part = partial_run(data, sc)
    if part is not None:
        out["partial"] = part
    rows = slice(None)
    if data.command_step.size and (part is not None or not np.array_equal(data.truth_step, data.command_step)):
        rows = np.isin(data.truth_step, data.command_step)   # a cut or damaged run: the steps with truth and command
    truth_step, truth_t_s = data.truth_step[rows], data.truth_t_s[rows]
    if truth_step.size and data.command_step.size:
        t = _series_t(data, truth_step, truth_t_s, sc)
        names = sc.cameras if sc is not None else list(data.truth_camera_names)
        duration = sc.duration_s if sc is not None else float(t[-1] - t[0] + np.median(np.diff(t)) if len(t) > 1 else 0)
        run = RunInfo.from_scenario(sc) if sc is not None else run_info_of_messages(data, duration)
        # command rows aligned to truth rows by step
        cmd = data.command_rad[np.searchsorted(data.command_step, truth_step).clip(0, len(data.command_step) - 1)]
        m = compute_metrics(run, t, _truth_in_order(data, names)[rows], data.science_truth_mm[rows], ctx.science_mm,
                            cmd,
                            ctx.plate_scale_arcsec_per_mm, frame_stamps_s(data, names, sc))
        if sc is None:
            m["rotation_centre_mm"] = None
        out.update(m)
        roll = roll_loop_metrics(data, sc, truth_step, t, data.science_truth_mm[rows], ctx.plate_scale_arcsec_per_mm)
        if roll is not None:
            out["roll_actuator"] = roll
            out["sigma_sci_without_roll_loop_arcsec"] = without_roll_loop(sc, part)
    out["plate_scale_arcsec_per_mm"] = ctx.plate_scale_arcsec_per_mm
    out["estimator_mode"] = data.estimate_mode
    out["estimator_weights"] = weights_summary(data)
    out["input_rejections"] = rejections_summary(data)
    # run time of each change: its stamp less the run's t0 (0 in lockstep; the wall-clock start in realtime)
    t0 = (float(data.attitude_t_s[0] - data.attitude_step[0] * sc.dt_s)
          if sc is not None and data.attitude_t_s.size else 0.0)
    out["parameter_changes"] = [dict(c, t_run_s=c["t_s"] - t0) for c in data.parameter_changes]
    # {topic: {reason: n}}: recorded messages the evaluation left out (failed the checks; a stray publisher's)
    # (a damaged bag's unreadable / undecodable messages too, on any topic)
    excluded = {t: dict(v) for t, v in data.skipped.items()}
    for c, v in screened.items():
        excluded[T.centroid_topic(c)] = {**excluded.get(T.centroid_topic(c), {}), **v}
    out["recorded_messages_excluded"] = excluded
    out["frame_intervals"] = frame_interval_stats(data)
    out["measured_centroid_rms_px"] = {n: {"x": float(np.std(c.x_px[c.valid])), "y": float(np.std(c.y_px[c.valid]))}
                                       for n, c in data.cameras.items() if c.valid.any()}
    if data.attitude_rad.size:
        out["disturbance_rms_arcsec"] = dict(zip(("pitch", "cross_pitch", "roll"),
                                                 (np.std(data.attitude_rad, axis=0) / np.deg2rad(1 / 3600)).tolist()))
    fl = rsc_analysis(data, ctx)
    if fl is not None:
        out["flight_analysis"] = fl
    return out, ctx
