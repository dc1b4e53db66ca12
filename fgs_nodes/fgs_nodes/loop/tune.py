"""``fgs tune``: the PI gains (and the multi-star decay) that minimise σ̄_sci on a scenario's disturbance,
subject to a gain and a phase margin.

The gains are searched as two factors on the scenario's own: ``g`` on all four (κp and κi of both axes)
and ``r`` on the integral gains, so the ratio between the axes (the study's, which equalises the two
loops' gains through the fold) is kept. For a given ``r`` (and decay) the margins fix the largest ``g``:
the gain margin falls by exactly ``20 log10 g`` (the phase of L does not depend on ``g``), taken as the
smaller of the LTI model's and the sampled-data one (:func:`.analysis.sampled_gain_margin`, the one that
predicts where the engine goes unstable); the phase margin (LTI model) is checked there and ``g``
lowered by bisection while it is short. So every point the search runs meets the constraints.

1. grid: for each ``r`` of ``ratio_factors`` (and each decay factor with ``estimator``), ``g`` at the
   ``gain_fractions`` of its largest; every point and the start run on the batched engine
   (:func:`fgs_nodes.core.batch_engine.run_batch`; the scalar engine where it cannot);
2. refine: ``g`` at the best grid point's ``r`` by a bounded scalar search (``scipy.optimize``) between
   the neighbouring grid fractions, up to ``refine`` runs of the engine;
3. the best point and the start run again on the scalar engine; when the start meets the margins the
   tuned scenario is the better of the two (never worse than the start); when it does not, the best
   point that does (``start_meets_margins`` false).
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..core.scenario import Scenario
from .analysis import margins, sampled_gain_margin
from .model import AXES, KERNEL_SIM_S, LoopError, Timing, build_loop, camera_timing

RATIO_FACTORS = (0.25, 1.0, 4.0, 16.0)
GAIN_FRACTIONS = (0.1, 0.3, 0.55, 0.8, 1.0)
DECAY_FACTORS = (0.25, 1.0, 4.0)
GAIN_KEYS = ("kp_x_rad_per_mm", "kp_y_rad_per_mm", "ki_x_rad_per_mm_s", "ki_y_rad_per_mm_s")


def gains_of(scenario: Scenario, g: float, r: float) -> dict:
    """The ``fsm_controller`` gains of ``scenario`` times ``g`` (κi also times ``r``), by path."""
    fc = scenario.nodes["fsm_controller"]
    return {f"fsm_controller.{k}": fc[k] * g * (r if k.startswith("ki") else 1.0) for k in GAIN_KEYS}


def point_scenario(scenario: Scenario, g: float, r: float, decay_s: float | None = None) -> Scenario:
    v = gains_of(scenario, g, r)
    if decay_s is not None:
        v["estimator.decay_s"] = decay_s
    return scenario.with_overrides(v)


def point_margins(scenario: Scenario, timing: Timing) -> dict:
    """The margins of one point: per axis the LTI gain margin, the sampled-data one, the phase margin; and the
    binding gain margin (the smaller) and phase margin over both axes."""
    model = build_loop(scenario, timing=timing)
    out = {}
    for ax in AXES:
        m = margins(model, ax)
        out[ax] = {"gain_margin_db": m["gain_margin_db"], "gain_margin_sampled_db": sampled_gain_margin(model, ax),
                   "phase_margin_deg": m["phase_margin_deg"], "crossover_hz": m["crossover_hz"],
                   "rejection_bandwidth_hz": m["rejection_bandwidth_hz"], "stable": m["stable"]}
    gms = [v for ax in AXES for v in (out[ax]["gain_margin_db"], out[ax]["gain_margin_sampled_db"]) if v is not None]
    pms = [out[ax]["phase_margin_deg"] for ax in AXES if out[ax]["phase_margin_deg"] is not None]
    out["gain_margin_db"] = min(gms) if gms else math.inf
    out["phase_margin_deg"] = min(pms) if pms else 180.0
    return out


def _pm_at(scenario, timing, g, r, decay):
    model = build_loop(point_scenario(scenario, g, r, decay), timing=timing)
    pms = [margins(model, ax)["phase_margin_deg"] for ax in AXES]
    return min((p for p in pms if p is not None), default=180.0)


def largest_gain(scenario: Scenario, timing: Timing, r: float, decay: float | None, min_gm_db: float,
                 min_pm_deg: float) -> tuple[float, dict]:
    """The largest ``g`` at ratio ``r`` meeting both margins, and the margins at ``g = 1`` (of that ratio)."""
    m1 = point_margins(point_scenario(scenario, 1.0, r, decay), timing)
    g = 10 ** ((m1["gain_margin_db"] - min_gm_db) / 20) if math.isfinite(m1["gain_margin_db"]) else 100.0
    if _pm_at(scenario, timing, g, r, decay) < min_pm_deg:
        lo, hi = g * 1e-3, g
        for _ in range(30):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if _pm_at(scenario, timing, mid, r, decay) >= min_pm_deg else (lo, mid)
            if hi / lo < 1.001:
                break
        g = lo
    return g, m1


def _sigma(scenarios: list[Scenario]) -> list[float]:
    """σ̄_sci of each scenario: the batched engine for a batch it runs, the scalar engine otherwise."""
    from ..core import batch_engine as be
    from ..core.engine import run
    if len(scenarios) > 1 and all(be.unsupported(s) is None for s in scenarios) and \
            len({be.structure_key(s) for s in scenarios}) == 1:
        return [float(m["sigma_sci_arcsec"]) for m in be.run_batch(scenarios).metrics]
    return [float(run(s).metrics()["sigma_sci_arcsec"]) for s in scenarios]


def tune(scenario: Scenario, *, min_gm_db: float = 6.0, min_pm_deg: float = 30.0, estimator: bool = False,
         duration_s: float | None = None, ratio_factors=RATIO_FACTORS, gain_fractions=GAIN_FRACTIONS,
         decay_factors=DECAY_FACTORS, refine: int = 8, sim_s: float = KERNEL_SIM_S, log=None) -> dict:
    """Search the gains (and with ``estimator`` the multi-star decay) of ``scenario``; see the module.

    Parameters
    ----------
    scenario : Scenario
        Estimator single or multi (``estimator`` needs multi).
    min_gm_db, min_pm_deg : float
        The margins every point meets [dB], [deg].
    duration_s : float, optional
        Each run's length [s] (default the scenario's).
    refine : int
        Engine runs of the refinement (0: the grid alone).

    Returns
    -------
    dict
        ``start`` and ``best`` (gain and ratio factors, decay, σ̄_sci on the scalar engine, margins,
        gains), ``points`` (every point run), the constraints, and ``scenario`` (the best as a Scenario,
        at the scenario's own length).
    """
    log = log or (lambda s: None)
    if estimator and scenario.nodes["estimator"]["mode"] != "multi":
        raise LoopError("--estimator tunes the multi-star decay: the scenario's estimator.mode must be multi")
    run_sc = scenario.with_overrides(duration_s=duration_s) if duration_s else scenario
    decay0 = scenario.nodes["estimator"]["decay_s"]
    decays = [decay0 * f for f in decay_factors] if estimator else [None]
    timings = {}
    for d in decays:
        timings[d] = camera_timing(scenario if d is None else scenario.with_overrides({"estimator.decay_s": d}),
                                   sim_s=sim_s)
    t_start = timings[None] if not estimator else timings.get(decay0) or camera_timing(scenario, sim_s=sim_s)
    start_m = point_margins(scenario, t_start)
    grid = []     # (g, r, decay, gm, pm)
    gmax = {}
    for d in decays:
        for r in ratio_factors:
            g_hi, m1 = largest_gain(scenario, timings[d], r, d, min_gm_db, min_pm_deg)
            gmax[(r, d)] = (g_hi, m1)
            log(f"  ratio x{r:g}{'' if d is None else f', decay {d:g} s'}: largest gain factor {g_hi:.3g}")
            for fr in gain_fractions:
                grid.append((g_hi * fr, r, d))
    pts = [(1.0, 1.0, None if not estimator else decay0)] + grid
    sig = _sigma([point_scenario(run_sc, g, r, d) for g, r, d in pts])
    rows = []
    for (g, r, d), s in zip(pts, sig):
        g_hi, m1 = gmax.get((r, d), (None, start_m)) if (g, r, d) != pts[0] else (None, start_m)
        gm = m1["gain_margin_db"] - 20 * math.log10(g)
        rows.append({"gain_factor": g, "ratio_factor": r, "decay_s": d if d is not None else decay0,
                     "sigma_sci_arcsec": s, "gain_margin_db": gm, "stage": "start" if not rows else "grid"})
    feasible = [x for x in rows[1:] if np.isfinite(x["sigma_sci_arcsec"])]
    best = min(feasible, key=lambda x: x["sigma_sci_arcsec"]) if feasible else rows[0]
    if refine and feasible:
        from scipy.optimize import minimize_scalar
        r, d = best["ratio_factor"], None if not estimator else best["decay_s"]
        g_hi, m1 = gmax[(r, d)]
        fr = best["gain_factor"] / g_hi
        lo = max([f for f in gain_fractions if f < fr - 1e-12], default=fr * 0.5)
        hi = min([f for f in gain_fractions if f > fr + 1e-12], default=1.0)

        def obj(x):
            g = g_hi * math.exp(x)
            s = _sigma([point_scenario(run_sc, g, r, d)])[0]
            rows.append({"gain_factor": g, "ratio_factor": r, "decay_s": d if d is not None else decay0,
                         "sigma_sci_arcsec": s, "gain_margin_db": m1["gain_margin_db"] - 20 * math.log10(g),
                         "stage": "refine"})
            return s if np.isfinite(s) else 1e9
        minimize_scalar(obj, bounds=(math.log(lo), math.log(hi)), method="bounded",
                        options={"maxiter": refine, "xatol": 1e-3})
        best = min([x for x in rows[1:] if np.isfinite(x["sigma_sci_arcsec"])], key=lambda x: x["sigma_sci_arcsec"])
    # the start and the best on the scalar engine, exactly
    start_sc = run_sc
    best_d = None if not estimator else best["decay_s"]
    best_sc = point_scenario(run_sc, best["gain_factor"], best["ratio_factor"], best_d)
    s0, s1 = _sigma([start_sc])[0], _sigma([best_sc])[0]
    start_ok = start_m["gain_margin_db"] >= min_gm_db and start_m["phase_margin_deg"] >= min_pm_deg
    if not s1 <= s0 and start_ok:     # the start meets the margins and scores better: keep it
        best, s1, best_sc = rows[0], s0, start_sc
        best_d = None
    tuned = scenario if best is rows[0] else point_scenario(scenario, best["gain_factor"], best["ratio_factor"], best_d)
    tuned_m = start_m if tuned is scenario else point_margins(
        tuned, timings.get(best_d) or camera_timing(tuned, sim_s=sim_s))
    fc0, fc1 = scenario.nodes["fsm_controller"], tuned.nodes["fsm_controller"]
    return {"scenario": scenario.name, "min_gain_margin_db": min_gm_db, "min_phase_margin_deg": min_pm_deg,
            "duration_s": run_sc.duration_s, "estimator": estimator,
            "start_meets_margins": bool(start_ok),
            "start": {"gain_factor": 1.0, "ratio_factor": 1.0, "decay_s": decay0, "sigma_sci_arcsec": s0,
                      "margins": start_m, "gains": {k: fc0[k] for k in GAIN_KEYS}},
            "best": {"gain_factor": best["gain_factor"], "ratio_factor": best["ratio_factor"],
                     "decay_s": tuned.nodes["estimator"]["decay_s"], "sigma_sci_arcsec": s1, "margins": tuned_m,
                     "gains": {k: fc1[k] for k in GAIN_KEYS}},
            "points": rows, "tuned_scenario": tuned}


def overlay_yaml(result: dict, source: Path, out_path: Path) -> str:
    """The tuned gains as a scenario overlay (``extends:`` the tuned scenario's file, relative to
    ``out_path``'s folder), which ``fgs run`` takes."""
    import yaml
    rel = os.path.relpath(Path(source).resolve(), Path(out_path).resolve().parent)
    b = result["best"]
    doc = {"scenario": {"extends": rel, "name": f"{result['scenario']}_tuned",
                        "description": f"{result['scenario']} with the gains of fgs tune (GM >= "
                                       f"{result['min_gain_margin_db']:g} dB, PM >= {result['min_phase_margin_deg']:g} deg)"},
           "fsm_controller": {"ros__parameters": {k: float(v) for k, v in b["gains"].items()}}}
    if result["estimator"]:
        doc["estimator"] = {"ros__parameters": {"decay_s": float(b["decay_s"])}}
    head = (f"# fgs tune: sigma_sci {result['start']['sigma_sci_arcsec']:.4f}\" -> {b['sigma_sci_arcsec']:.4f}\" "
            f"over {result['duration_s']:g} s (reference engine); gain margin {b['margins']['gain_margin_db']:.2f} dB "
            f"(the smaller of the LTI and sampled-data ones), phase margin {b['margins']['phase_margin_deg']:.1f} deg\n")
    return head + yaml.safe_dump(doc, sort_keys=False)
