"""Evaluate one or more bags: metrics.json, report.md and the figures; and the compare table."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..bag import read_bag
from ..bag.files import atomic_write_text
from ..core.engine import print_progress
from . import bagmetrics


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def load(bag: Path, *, plate_scale: float = bagmetrics.DEFAULT_PLATE_SCALE_ARCSEC_PER_UM, quiet: bool = False):
    """Read and evaluate one bag.

    Parameters
    ----------
    bag : Path
        rosbag2 folder.
    plate_scale : float
        [arcsec/µm] plate scale for a bag without a scenario.
    quiet : bool
        No progress or ``missing`` lines on stderr.

    Returns
    -------
    (BagData, dict, Context)
        The arrays, :func:`~fgs_nodes.evaluate.bagmetrics.evaluate`'s metrics and context.
    """
    if not quiet:
        _log(f"reading {bag}")
    data = read_bag(bag, progress=None if quiet else print_progress(f"read {Path(bag).name}"))
    m, ctx = bagmetrics.evaluate(data, default_plate_scale_arcsec_per_um=plate_scale)
    for msg in m["missing"]:
        _log(f"  {Path(bag).name}: missing: {msg}")
    return data, m, ctx


def _urad(v_rad) -> str:
    """An angle [rad] in µrad to 3 decimals; "—" for None."""
    return _fmt(None if v_rad is None else v_rad * 1e6, "{:.3f}")


def _fmt(v, f="{:.4f}"):
    """A number in format ``f``; "—" for None (undefined: e.g. intervals of a camera with one frame)."""
    if v is None:
        return "—"
    return f.format(v) if isinstance(v, (int, float)) else str(v)


def markdown_report(m: dict, figs: dict[str, Path], out: Path) -> str:
    L = [f"# Evaluation of `{m['bag']}`", ""]
    part = m.get("partial")
    if part:
        planned = part.get("planned_s")
        L += ["**Partial run:** recorded " + f"{part['recorded_s']:.2f} s"
              + (f" of the planned {planned:g} s ({100 * part['fraction']:.1f} %)" if planned else
                 " (planned duration unknown)")
              + "; the metrics below are over the recorded steps only."
              + (f" The bag was cut short and recovered: {part['bag_recovered']}." if part.get("bag_recovered") else ""),
              ""]
    if m["missing"]:
        L += ["**Missing from the bag (not evaluated or defaulted):**", ""] + [f"- {x}" for x in m["missing"]] + [""]
    L += [f"- scenario: {m.get('scenario')} — geometry {m.get('geometry')}, estimator {m.get('estimator')}, "
          f"projection {m.get('projection')}, seed {m.get('seed')}, duration {m.get('duration_s')} s",
          f"- plate scale: {m['plate_scale_arcsec_per_mm'] / 1e3:.4f} ″/µm", ""]
    if "sigma_sci_arcsec" in m:
        L += [f"**σ̄_sci = {m['sigma_sci_arcsec']:.4f}″** (mean over {len(m['science_rms_arcsec'])} science stars "
              "of the rms image motion)", ""]
        L += ["| camera | x rms [″] | y rms [″] | total [″] |", "|---|---|---|---|"]
        L += [f"| {n} | {v['x_arcsec']:.4f} | {v['y_arcsec']:.4f} | {v['total_arcsec']:.4f} |"
              for n, v in m["fsc_rms"].items()]
        for n, v in (m.get("rsc_rms") or {}).items():
            L += ["", f"Roll star camera `{n}` (not on the focal plane; roll seen as translation): "
                  f"{v['x_px']:.3f} px rms, {v['roll_arcsec']:.3f}″ of roll."]
        L += ["", "| FSM command | rms [µrad] | std [µrad] | min [µrad] | max [µrad] | range [µrad] |",
              "|---|---|---|---|---|---|"]
        L += [f"| {ax} | {v['rms_urad']:.4f} | {v['std_urad']:.4f} | {v['min_urad']:.4f} | {v['max_urad']:.4f} | "
              f"{v['range_urad']:.4f} |" for ax, v in m["fsm_command"].items()]
        ra = m.get("roll_actuator")
        if ra:
            L += ["", f"Roll actuator ({ra['architecture']}): travel {ra['travel_rad'] * 1e6:.2f} µrad, largest "
                  f"rate {ra['rate_max_rad_per_s'] * 1e6:.2f} µrad/s, roll estimate rms "
                  f"{_urad(ra['estimate_rms_rad'])} µrad (the residual roll for the roll stage; the disturbance's "
                  "image roll for the derotator, which the guide stars do not see); σ̄_sci of the science stars' "
                  f"mean motion alone {ra['sigma_sci_translation_only_arcsec']:.4f}″.",
                  "", f"Roll residual of the science field (its true roll after the actuator, from the recorded "
                  f"disturbance): {_urad(ra['residual_rms_rad'])} µrad rms of image roll, "
                  f"{_fmt(ra['residual_boresight_rms_arcsec'])}″ of gondola roll."]
            wo = m.get("sigma_sci_without_roll_loop_arcsec")
            if wo is not None:
                L += ["", f"σ̄_sci with the roll loop {m['sigma_sci_arcsec']:.4f}″, without the roll loop {wo:.4f}″ "
                      "(the reference engine, same scenario and seed, roll_actuator removed)."]
        rc = m.get("rotation_centre_mm")
        L += ["", "Fitted rotation centre of the science field: "
              + (f"({rc[0]:.2f}, {rc[1]:.2f}) mm" if rc is not None else "not available (no nominal positions)"), ""]
    L += ["| camera | role | frames | rate [Hz] | interval mean [s] | std [s] | p95 [s] | max [s] | invalid |",
          "|---|---|---|---|---|---|---|---|---|"]
    for n, v in m["frame_intervals"].items():
        r = m.get("camera_rates", {}).get(n, {})
        cells = [_fmt(r.get("mean_rate_hz"), "{:.2f}")] + [_fmt(d.get(k)) for d, k in (
            (r, "interval_mean_s"), (r, "interval_std_s"), (v, "interval_p95_s"), (v, "interval_max_s"))]
        L.append(f"| {n} | {v['role']} | {v['frames']} | " + " | ".join(cells) + f" | {v['invalid_frames']} |")
    if m["estimator_weights"]:
        L += ["", f"Estimator ({m.get('estimator_mode')}) weights over time:", "",
              "| input | mean | min | max | fraction dominant | fraction used | mean age [s] | max age [s] |",
              "|---|---|---|---|---|---|---|---|"]
        L += [f"| {n} | {v['mean']:.3f} | {v['min']:.3f} | {v['max']:.3f} | {v['fraction_dominant']:.3f} | "
              f"{v['fraction_used']:.3f} | {_fmt(v['age_mean_s'])} | {_fmt(v['age_max_s'])} |"
              for n, v in m["estimator_weights"].items()]
    rej = m.get("input_rejections")
    if rej is None:
        L += ["", "Input checks: no `/diagnostics` in the bag (an engine run: nothing was received)."]
    elif not rej["total"]:
        L += ["", "Input checks: every message the nodes received passed their checks (0 rejected)."]
    else:
        L += ["", f"**Input checks: {rej['total']} received messages rejected** (dropped, or replaced by the last "
              "good value):", "", "| node | topic | reason | messages |", "|---|---|---|---|"]
        L += [f"| {node} | {topic} | {reason} | {n} |" for node, topics in rej["by_node"].items()
              for topic, reasons in topics.items() for reason, n in reasons.items()]
    if m.get("parameter_changes"):
        L += ["", "Parameters changed during the run (applied from the step at that time):", "",
              "| t [s] | node | parameter | value |", "|---|---|---|---|"]
        L += [f"| {c['t_run_s']:.3f} | {c['node']} | {c['name']} | {c['value']} |" for c in m["parameter_changes"]]
    fl = m.get("flight_analysis")
    if fl:
        L += ["", f"## Flight-data analysis (spec §9), RSC `{fl['rsc']}` rms {fl['rsc_rms_px']:.3f} px", "",
              "| passive FSC | ρ | k_fit | ± | α | max FSC range [px] | RSC range [px] | range < 10 px | high roll |",
              "|---|---|---|---|---|---|---|---|---|"]
        L += [f"| {n} | {v['rho']:+.3f} | {v['k_fit']:.3f} | {v['k_fit_stderr']:.3f} | {v['alpha']:.3f} | "
              f"{v['max_fsc_range_px']:.2f} | {v['rsc_range_px']:.2f} | {v['range_ok']} | {v['high_roll']} |"
              for n, v in fl["by_fsc"].items()]
    L += ["", "## Figures", ""]
    L += [f"- {k}: ![{k}]({p.relative_to(out) if p.is_relative_to(out) else p})" for k, p in figs.items()] or [
        "None drawn (`fgs evaluate --no-figures`)."]
    return "\n".join(L) + "\n"


def _names(bags) -> list[str]:
    """A distinct folder name per bag: the bag folder's name, or its run folder's when that is
    ``bag`` (the launcher's layout ``<run>/bag``), numbered if still not distinct."""
    names = [Path(b).parent.name if Path(b).name == "bag" else Path(b).name for b in bags]
    return [n if names.count(n) == 1 else f"{n}-{i}" for i, n in enumerate(names)]


def evaluate_bags(bags: list[Path], out: Path, *, plate_scale: float = bagmetrics.DEFAULT_PLATE_SCALE_ARCSEC_PER_UM,
                  labels: list[str] | None = None, figures: bool = True) -> dict:
    """Evaluate each bag into ``out/<bag name>/`` (or ``out`` for a single bag); with two or more bags
    also the side-by-side closed-loop figure and compare table in ``out``. Returns {bag: metrics}.

    ``figures=False`` writes ``metrics.json``, ``report.md`` (and the compare table) only: no PNG, and
    matplotlib is not imported (about 2 s of CPU less for one bag's five figures)."""
    out = Path(out)
    loaded = [load(b, plate_scale=plate_scale) for b in bags]
    F = None
    if figures:
        from . import figures as F   # matplotlib (half a second of imports) only once the bags have been read
    results = {}
    for b, name, (data, m, ctx) in zip(bags, _names(bags), loaded):
        d = out if len(bags) == 1 else out / name
        d.mkdir(parents=True, exist_ok=True)
        figs = _figures(F, data, ctx, m, d, name=name, label=Path(b).name, single=len(bags) == 1) if F else {}
        m["figures"] = {k: str(p) for k, p in figs.items()}
        atomic_write_text(d / "metrics.json", json.dumps(m, indent=2, default=_json_default) + "\n")
        atomic_write_text(d / "report.md", markdown_report(m, figs, d))
        results[str(b)] = m
    if len(bags) > 1:
        if F:
            labels = labels or [_label(m, Path(b).name) for b, (_, m, _) in zip(bags, loaded)]
            F.closed_loop_pair([(lab, d, c) for lab, (d, _, c) in zip(labels, loaded)], out / "closed_loop.png")
        write_compare([m for _, m, _ in loaded], out)
    return results


def _figures(F, data, ctx, m: dict, d: Path, *, name: str, label: str, single: bool) -> dict[str, Path]:
    """One bag's figures in ``d`` (``F``: :mod:`.figures`; ``label`` the closed-loop figure's for a single bag):
    {figure: path}."""
    _log(f"figures for {name} -> {d}")
    figs = {"centroids": F.centroid_motion(data, ctx, d / "centroids.png"),
            "psd": F.psd_figure(data, ctx, d / "psd.png")}
    t = F.science_trails(data, ctx, m, d / "trails.png")
    if t:
        figs["trails"] = t
    tri = F.triangle(data, ctx, d / "triangle.png")
    if tri:
        figs["triangle"] = tri
    if single and data.command_t_s.size:
        figs["closed_loop"] = F.closed_loop_pair([(label, data, ctx)], d / "closed_loop.png")
    return figs


def _label(m: dict, fallback: str) -> str:
    return m.get("estimator") or fallback


def compare_table(metrics: list[dict]) -> dict:
    """The study's result table from run metrics: one row per (geometry, projection), single vs multi."""
    rows: dict[tuple, dict] = {}
    other = []
    for m in metrics:
        key = (m.get("geometry"), m.get("projection"))
        est = m.get("estimator")
        if est in ("single", "multi") and "sigma_sci_arcsec" in m:
            rows.setdefault(key, {})[est] = m
        else:
            other.append(m)
    table = []
    for (geom, proj), d in rows.items():
        s = d.get("single", {}).get("sigma_sci_arcsec")
        mu = d.get("multi", {}).get("sigma_sci_arcsec")
        table.append({"geometry": geom, "projection": proj, "single_arcsec": s, "multi_arcsec": mu,
                      "reduction_pct": 100.0 * (1 - mu / s) if s and mu is not None else None,
                      "bags": {k: v["bag"] for k, v in d.items()}})
    ref = None
    try:  # the study's published SuperBIT row (scenarios/study_reference.yaml), for the table's foot
        from ..study import reference
        r = reference()["superbit"]
        ref = {"geometry": "superbit (study)", "single_arcsec": r["single_arcsec"], "multi_arcsec": r["multi_arcsec"],
               "reduction_pct": r["reduction_pct"]}
    except Exception:  # noqa: BLE001 - the reference file is optional for evaluation
        pass
    return {"rows": table, "unpaired": [m["bag"] for m in other], "study_reference": ref}


def compare_markdown(t: dict) -> str:
    f = (lambda v, spec: "—" if v is None else format(v, spec))
    L = ["| geometry | projection | σ̄_sci single [″] | σ̄_sci multi [″] | reduction |", "|---|---|---|---|---|"]
    L += [f"| {r['geometry']} | {r['projection']} | {f(r['single_arcsec'], '.3f')} | {f(r['multi_arcsec'], '.3f')} | "
          f"{f(r['reduction_pct'], '.1f')}{'' if r['reduction_pct'] is None else ' %'} |" for r in t["rows"]]
    r = t.get("study_reference")
    if r:
        L.append(f"| {r['geometry']} | published | {r['single_arcsec']:.3f} | {r['multi_arcsec']:.3f} | "
                 f"{r['reduction_pct']:.1f} % |")
    if t["unpaired"]:
        L += ["", "Not in the table (no single/multi estimator or no truth): " + ", ".join(t["unpaired"])]
    return "\n".join(L) + "\n"


def write_compare(metrics: list[dict], out: Path) -> dict:
    t = compare_table(metrics)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "compare.json", json.dumps(t, indent=2, default=_json_default) + "\n")
    atomic_write_text(out / "compare.md", compare_markdown(t))
    return t
