"""The roll-leakage study: open loop, then single- vs multi-star for each geometry; and the
estimator comparison (``fgs estimators``): every estimator mode on one geometry's disturbance.

One function runs each with any runner (the in-process reference engine, or the
node graph), so both print the same table and write the same JSON.

Geometry scenarios are found one way for both: ``scenarios/<geometry>_<variant>.yaml``
(:func:`geometry_scenario`), ``variant`` an estimator mode (``single``, ``multi``, ``rigid``).
The study runs each geometry's ``single`` and ``multi`` files as they are; the comparison loads
``<geometry>_multi.yaml`` once and derives every mode of ``params.ESTIMATOR_MODES`` from it with
:func:`with_estimator_mode` (the mode, and the inputs' roles as the shipped files set them;
nothing else), so every mode sees the same disturbance, cameras and seed.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np
import yaml

from .core.params import ESTIMATOR_MODES, PROJECTIONS
from .core.scenario import Scenario, ScenarioError, from_document, load_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
GEOMETRIES = ("superbit", "gigabit", "gigabit_imx811_field")
"""Study geometries, each a ``<geometry>_{single,multi}.yaml`` pair: SuperBIT; GigaBIT with the science
stars at SuperBIT's positions in mm (the study's reading); GigaBIT with them over the IMX811's field."""
N_CAMERA_GEOMETRIES = ("gigabit_4cam", "gigabit_asym")
"""Beyond the study (issue 12), also ``<geometry>_{single,multi}.yaml`` pairs (plus ``_rigid``), not run by
default: GigaBIT with four guide cameras around the science field, and with three on one side of it."""
THREE_AXIS_GEOMETRIES = ("superbit_3axis",)
"""Beyond the study's roll-only disturbance: SuperBIT with pitch and cross-pitch beside roll, as modes and
PSD-shaped noise (``superbit_3axis_multi.yaml``; its comments give the values' reasoning)."""
ESTIMATOR_GEOMETRIES = ("superbit", "gigabit") + N_CAMERA_GEOMETRIES + THREE_AXIS_GEOMETRIES
"""``fgs estimators``' default rows: issue 12's four geometries, then the 3-axis disturbance."""

Runner = Callable[[Scenario], dict]
"""Runs a scenario and returns its metrics dict (``core.engine.compute_metrics`` layout)."""


def reference() -> dict:
    """The study's published SuperBIT figures (scenarios/study_reference.yaml)."""
    return yaml.safe_load((SCENARIOS / "study_reference.yaml").read_text())


def with_projection(scenario: Scenario, projection: str) -> Scenario:
    """``scenario`` with ``optics_plant.projection`` replaced."""
    doc = scenario.to_document()
    doc["optics_plant"]["ros__parameters"]["projection"] = projection
    return from_document(doc, source=scenario.source)


def with_estimator_mode(doc: dict, mode: str) -> None:
    """Set ``estimator.mode`` in a scenario document and the inputs' roles the way the shipped scenarios do:
    multi-star and rigid (and any other fusing mode), every input an ``estimator_input``; single-star, the
    active camera ``active`` and the other inputs ``passive`` (roles only label the frames; a roll sensor
    keeps its role)."""
    est = doc["estimator"]["ros__parameters"]
    est["mode"] = mode
    for cam in est["inputs"]:
        r = doc[cam]["ros__parameters"]
        if r.get("role") == "roll_sensor":
            continue
        r["role"] = "estimator_input" if mode != "single" else ("active" if cam == est["active_camera"] else "passive")


def geometry_scenario(geometry: str, variant: str, *, scenarios_dir: Path = SCENARIOS,
                      duration_s: float | None = None, seed: int | None = None) -> Scenario:
    """``scenarios/<geometry>_<variant>.yaml``, with ``duration_s`` [s] and ``seed`` replaced when given."""
    over = {k: v for k, v in (("duration_s", duration_s), ("seed", seed)) if v is not None}
    return load_scenario(scenarios_dir / f"{geometry}_{variant}.yaml", **over)


def study_scenarios(*, scenarios_dir: Path = SCENARIOS, duration_s: float | None = None,
                    seed: int | None = None, geometries: Iterable[str] = GEOMETRIES) -> dict[str, dict[str, Scenario]]:
    """``{geometry: {"single": Scenario, "multi": Scenario}}`` from ``<geometry>_{single,multi}.yaml``."""
    return {g: {m: geometry_scenario(g, m, scenarios_dir=scenarios_dir, duration_s=duration_s, seed=seed)
                for m in ("single", "multi")} for g in geometries}


def mode_scenarios(base: Scenario, geometry: str, modes: Iterable[str] = ESTIMATOR_MODES, *,
                   gyro: Mapping | None = None) -> tuple[dict[str, Scenario], dict[str, str]]:
    """Every estimator mode on ``base``'s disturbance: ``base`` with only the mode changed (:func:`with_estimator_mode`).

    Parameters
    ----------
    base : Scenario
        A geometry's scenario (``<geometry>_multi.yaml``).
    geometry : str
        Names the derived scenarios ``<geometry>_<mode>`` (the shipped files' names).
    modes : iterable of str
        Default: every mode of ``params.ESTIMATOR_MODES`` (a new mode is picked up by adding it there).
    gyro : mapping, optional
        A ``gyro`` block's parameters (:func:`gyro_block`). A mode the scenario refuses is tried again with this
        gyro added when ``base`` has none (``kalman``'s gyro-aided filter); only that mode gets it, so the
        other modes run exactly ``base``. The gyro draws from its own random stream (``core.gyro.STREAM``),
        so the disturbance and the cameras' noise are the same with and without it.

    Returns
    -------
    scenarios : dict
        ``{mode: Scenario}`` of the modes this scenario can run.
    skipped : dict
        ``{mode: reason}`` of the modes it cannot (one the loader or the estimator's parameters refuse on this
        scenario, e.g. a mode that needs a sensor the scenario lacks), the reason their error message.
    """
    from .core.model import estimator_params
    scenarios: dict[str, Scenario] = {}
    skipped: dict[str, str] = {}
    def derive(mode: str, gyro_params: Mapping | None) -> Scenario:
        doc = base.to_document()
        with_estimator_mode(doc, mode)
        doc["scenario"]["name"] = f"{geometry}_{mode}"
        if gyro_params is not None:
            doc["gyro"] = {"ros__parameters": dict(gyro_params)}
        sc = from_document(doc, source=base.source)
        estimator_params(sc)
        return sc

    for mode in modes:
        try:
            scenarios[mode] = derive(mode, None)
            continue
        except (ScenarioError, ValueError) as exc:
            reason = str(exc).replace(f"{base.source or '<scenario>'}: ", "", 1)
        if gyro is not None and "gyro" not in base.nodes:
            try:
                scenarios[mode] = derive(mode, gyro)
                continue
            except (ScenarioError, ValueError) as exc:
                reason = str(exc).replace(f"{base.source or '<scenario>'}: ", "", 1)
        skipped[mode] = reason
    return scenarios, skipped


def gyro_block(path: Path) -> dict:
    """The ``gyro`` block's own parameters (``ros__parameters``, the run-wide keys left out) of the scenario
    at ``path``; a :class:`ScenarioError` naming the file when it has none."""
    doc = load_scenario(path).to_document()
    if "gyro" not in doc:
        raise ScenarioError(f"{path}: gyro: expected a gyro block (rate and noise of the gyro to add for the "
                            f"gyro-aided estimator), the scenario has none")
    return dict(doc["gyro"]["ros__parameters"])


def run_each(runner: Runner, jobs: Iterable[tuple[str, Scenario]], *,
             log: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True)) -> list[dict]:
    """Run ``(label, scenario)`` jobs in order, logging ``[i/n] label`` before each; their metrics dicts."""
    jobs = list(jobs)
    out = []
    for i, (label, s) in enumerate(jobs, 1):
        log(f"[{i}/{len(jobs)}] {label}")
        out.append(runner(s))
    return out


def fsc_rms_arcsec(metrics: dict) -> dict[str, float]:
    """``{camera: residual rms [arcsec]}`` of every guide camera (the total of x and y) from a metrics dict."""
    return {cam: v["total_arcsec"] for cam, v in metrics["fsc_rms"].items()}


def open_loop_figures(camera_truth_mm, metrics: dict) -> dict:
    """Open-loop roll-only figures from the FSC truth (T, C, 2): x correlation of the first two
    cameras and the largest y/x rms ratio, with the per-camera rms from ``metrics``."""
    x = np.asarray(camera_truth_mm)[:, :2, 0]
    y = np.asarray(camera_truth_mm)[:, :2, 1]
    return {"x_correlation": float(np.corrcoef(x[:, 0], x[:, 1])[0, 1]),
            "max_y_over_x_rms": float(np.max(np.std(y, axis=0) / np.std(x, axis=0))),
            "fsc_rms": dict(metrics["fsc_rms"])}


def run_study(runner: Runner, *, projections: Iterable[str] = PROJECTIONS, duration_s: float | None = None,
              seed: int | None = None, geometries: Iterable[str] = GEOMETRIES,
              log: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True)) -> dict:
    """Run single and multi for each geometry and projection.

    Returns
    -------
    dict
        ``{"by_projection": {proj: {geometry: {single, multi, reduction_pct, fsc_rms}}}}``
        plus the first projection's figures at the top level under each geometry.
    """
    projections = tuple(projections)
    scen = study_scenarios(duration_s=duration_s, seed=seed, geometries=geometries)
    keys = [(proj, geom, mode) for proj in projections for geom, pair in scen.items() for mode in pair]
    metrics = run_each(runner, [(f"study: {g} {m} ({p} projection, {scen[g][m].duration_s:g} s)",
                                 with_projection(scen[g][m], p)) for p, g, m in keys], log=log)
    by_proj: dict[str, dict] = {}
    for (proj, geom, mode), m in zip(keys, metrics):
        out = by_proj.setdefault(proj, {}).setdefault(geom, {"fsc_rms": {}})
        out[mode] = m["sigma_sci_arcsec"]
        out["fsc_rms"][mode] = fsc_rms_arcsec(m)
    for geoms in by_proj.values():
        for out in geoms.values():
            out["reduction_pct"] = 100.0 * (1.0 - out["multi"] / out["single"])
    result = {g: dict(by_proj[projections[0]][g]) for g in scen}
    result["projection"] = projections[0]
    result["by_projection"] = by_proj
    first = next(iter(scen.values()))["single"]
    result["seed"], result["duration_s"] = first.seed, first.duration_s
    return result


def format_table(result: dict) -> str:
    """The study's result table, one block per projection, beside the published SuperBIT row."""
    ref = reference()["superbit"]
    lines = []
    for proj, geoms in result["by_projection"].items():
        lines.append(f"FSM projection: {proj}   (seed {result['seed']}, {result['duration_s']:g} s)")
        head = ("geometry", 'single ["]', 'multi ["]', "reduction")
        lines.append(f"  {head[0]:<10} {head[1]:>11} {head[2]:>10} {head[3]:>10}   per-FSC rms [\"] single | multi")
        for g, d in geoms.items():
            fr = "  ".join(f"{cam} {d['fsc_rms']['single'][cam]:.3f}|{d['fsc_rms']['multi'][cam]:.3f}"
                           for cam in d["fsc_rms"]["single"])
            lines.append(f"  {g:<10} {d['single']:>11.3f} {d['multi']:>10.3f} {d['reduction_pct']:>9.1f}%   {fr}")
        lines.append("")
    lines.append(f"  study (SuperBIT row): single {ref['single_arcsec']:.3f}\"  multi {ref['multi_arcsec']:.3f}\"  "
                 f"reduction {ref['reduction_pct']:.1f}%")
    return "\n".join(lines)


def write_json(result: dict, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")


# --- the estimator comparison (``fgs estimators``) -------------------------------------------------


def requirement() -> dict:
    """GigaBIT's pointing requirement and its source (``scenarios/study_reference.yaml``, ``gigabit``):
    ``{"arcsec": float, "source": str}``."""
    g = reference()["gigabit"]
    return {"arcsec": float(g["pointing_requirement_arcsec"]), "source": g["pointing_requirement_source"]}


def against(sigma_arcsec: float, requirement_arcsec: float) -> dict:
    """A residual against a requirement [arcsec]: the margin (requirement − residual; negative: over it),
    whether it is met, and the residual in units of the requirement."""
    return {"margin_arcsec": requirement_arcsec - sigma_arcsec, "meets_requirement": bool(sigma_arcsec <= requirement_arcsec),
            "times_requirement": sigma_arcsec / requirement_arcsec}


def run_estimators(runner: Runner, *, geometries: Iterable[str] = ESTIMATOR_GEOMETRIES,
                   projections: Iterable[str] = PROJECTIONS, seeds: Iterable[int] | None = None,
                   duration_s: float | None = None, requirement_arcsec: float | None = None,
                   modes: Iterable[str] = ESTIMATOR_MODES, gyro: Mapping | None = None,
                   gyro_source: str | None = None,
                   log: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True)) -> dict:
    """Every estimator mode on each geometry's disturbance, under each FSM projection and seed.

    Each geometry's ``<geometry>_multi.yaml`` is loaded once per seed and every mode derived from it by
    :func:`mode_scenarios` (only the mode changes); a mode it cannot run is skipped with the reason.

    Parameters
    ----------
    runner : Runner
    geometries : iterable of str
        Each with a ``scenarios/<geometry>_multi.yaml``.
    projections : iterable of str
    seeds : iterable of int, optional
        Default: each scenario's own.
    duration_s : float, optional
        [s] override the run length.
    requirement_arcsec : float, optional
        [arcsec] the pointing requirement σ̄_sci is held against (default: GigaBIT's, :func:`requirement`).
    modes : iterable of str
        Default: every mode of ``params.ESTIMATOR_MODES``.
    gyro : mapping, optional
        A gyro block's parameters given to the modes that need one where the geometry has none
        (:func:`mode_scenarios`); ``gyro_source`` says where it came from (kept in the result).

    Returns
    -------
    dict
        ``{"by_projection": {proj: {geometry: row}}, "seeds", "duration_s", "requirement", "modes", ...}``; a
        row is ``{"scenario", "cameras", "skipped": {mode: reason}, "modes": {mode: {"sigma_sci_arcsec"
        (mean over seeds), "sigma_sci_by_seed_arcsec": {seed: value}, "fsc_rms_arcsec": {camera: mean},
        "margin_arcsec", "meets_requirement", "times_requirement"}}}``.
    """
    projections, modes = tuple(projections), tuple(modes)
    req = requirement()
    if requirement_arcsec is not None and requirement_arcsec != req["arcsec"]:
        req = {"arcsec": float(requirement_arcsec), "source": "given on the command line (fgs estimators "
                                                              "--requirement-arcsec)"}
    rows: dict[str, dict] = {}
    jobs, keys = [], []
    all_seeds: list[int] = []
    for geom in geometries:
        for seed in (tuple(seeds) if seeds is not None else (None,)):
            base = geometry_scenario(geom, "multi", duration_s=duration_s, seed=seed)
            scen, skipped = mode_scenarios(base, geom, modes, gyro=gyro)
            rows.setdefault(geom, {"scenario": base.source.name if base.source else base.name,
                                   "cameras": base.cameras, "skipped": skipped,
                                   "gyro_added": [m for m, sc in scen.items()
                                                  if "gyro" in sc.nodes and "gyro" not in base.nodes]})
            all_seeds += [base.seed] if base.seed not in all_seeds else []
            for proj in projections:
                for mode, sc in scen.items():
                    keys.append((proj, geom, mode, base.seed))
                    jobs.append((f"estimators: {geom} {mode} ({proj} projection, seed {base.seed}, "
                                 f"{sc.duration_s:g} s)", with_projection(sc, proj)))
    metrics = run_each(runner, jobs, log=log)
    by_seed: dict[tuple, list[tuple[int, dict]]] = {}
    for (proj, geom, mode, seed), m in zip(keys, metrics):
        by_seed.setdefault((proj, geom, mode), []).append((seed, m))
    by_proj: dict[str, dict] = {proj: {} for proj in projections}
    for proj in projections:
        for geom, row in rows.items():
            out = by_proj[proj][geom] = {**row, "modes": {}}
            for mode in modes:
                runs = by_seed.get((proj, geom, mode))
                if not runs:
                    continue
                sig = [m["sigma_sci_arcsec"] for _, m in runs]
                fsc = [fsc_rms_arcsec(m) for _, m in runs]
                mean = sum(sig) / len(sig)
                out["modes"][mode] = {
                    "sigma_sci_arcsec": mean,
                    "sigma_sci_by_seed_arcsec": {str(seed): m["sigma_sci_arcsec"] for seed, m in runs},
                    "fsc_rms_arcsec": {cam: sum(f[cam] for f in fsc) / len(fsc) for cam in fsc[0]},
                    **against(mean, req["arcsec"]),
                }
    durations = sorted({s.duration_s for _, s in jobs})
    return {"by_projection": by_proj, "projections": list(projections), "modes": list(modes),
            "seeds": all_seeds, "duration_s": durations[0] if len(durations) == 1 else durations,
            "requirement": req,
            "gyro": None if gyro is None else {"source": gyro_source or "given", "ros__parameters": dict(gyro)}}


def _duration(result: dict) -> str:
    d = result["duration_s"]
    return f"{d:g} s" if isinstance(d, (int, float)) else ", ".join(f"{x:g}" for x in d) + " s"


def format_estimators_table(result: dict) -> str:
    """The comparison as text: per projection, a line per geometry and mode (σ̄_sci, against the
    requirement, the per-camera residuals), then the modes skipped, each with its reason and geometries."""
    req = result["requirement"]["arcsec"]
    seeds = result["seeds"]
    band = len(seeds) > 1
    lines = [f'requirement: sigma_sci <= {req:.3f}" ({result["requirement"]["source"]})']
    dur = _duration(result)
    spread_col = " {:<13}" if band else "{:.0}"
    head = ("geometry", "mode", 'sigma_sci ["]', "(min-max)", f'vs {req:.3f}"', 'per-camera residual rms ["]')
    for proj, geoms in result["by_projection"].items():
        lines += ["", f"FSM projection: {proj}   (seed{'s' if band else ''} {', '.join(map(str, seeds))}; "
                      f"{dur}{'; mean over seeds' if band else ''})",
                  f"  {head[0]:<15} {head[1]:<7} {head[2]:>13}" + spread_col.format(head[3])
                  + f"  {head[4]:<27} {head[5]}"]
        for geom, row in geoms.items():
            for mode, d in row["modes"].items():
                vals = list(d["sigma_sci_by_seed_arcsec"].values())
                verdict = f"{'pass' if d['meets_requirement'] else 'FAIL'} x{d['times_requirement']:.1f} " \
                          f"(margin {d['margin_arcsec']:+.3f})"
                cams = "  ".join(f"{c} {v:.3f}" for c, v in d["fsc_rms_arcsec"].items())
                lines.append(f"  {geom:<15} {mode:<7} {d['sigma_sci_arcsec']:>13.3f}"
                             + spread_col.format(f"({min(vals):.3f}-{max(vals):.3f})") + f"  {verdict:<27} {cams}")
        skipped: dict[tuple[str, str], list[str]] = {}
        for geom, row in geoms.items():
            for mode, why in row["skipped"].items():
                skipped.setdefault((mode, why), []).append(geom)
        lines += [f"  skipped: {mode} on {', '.join(gs)}: {why}" for (mode, why), gs in skipped.items()]
    if result.get("gyro"):
        added = sorted({m for geoms in result["by_projection"].values() for row in geoms.values()
                        for m in row.get("gyro_added", ())})
        if added:
            lines += ["", f"{', '.join(added)}: with the gyro of {result['gyro']['source']} (the geometries' "
                          f"scenarios have none; the other modes run without it)"]
    return "\n".join(lines)


def estimators_figure(result: dict, path: Path) -> Path:
    """σ̄_sci per geometry and mode (bars, log scale; one panel per projection) beside the requirement; the
    modes skipped are named under the panels."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    req = result["requirement"]["arcsec"]
    projs = list(result["by_projection"])
    ran = [m for m in result["modes"] if any(m in row["modes"] for g in result["by_projection"].values()
                                             for row in g.values())]
    skipped: dict[str, list[str]] = {}
    for g, row in next(iter(result["by_projection"].values())).items():
        for m in row["skipped"]:
            skipped.setdefault(m, []).append(g)
    fig, axes = plt.subplots(1, len(projs), figsize=(6.5 * len(projs), 4.8), squeeze=False, sharey=True)
    width = 0.8 / max(1, len(ran))
    for ax, proj in zip(axes[0], projs):
        geoms = result["by_projection"][proj]
        for j, mode in enumerate(ran):
            xs = [i for i, g in enumerate(geoms) if mode in geoms[g]["modes"]]
            ys = [geoms[g]["modes"][mode]["sigma_sci_arcsec"] for g in geoms if mode in geoms[g]["modes"]]
            ax.bar([x + (j - (len(ran) - 1) / 2) * width for x in xs], ys, width, label=mode)
        ax.axhline(req, color="k", ls="--", lw=1, label=f"requirement {req:.3f}\"")
        ax.set_yscale("log")
        ax.set_ylim(bottom=req / 2)
        ax.set_xticks(range(len(geoms)), list(geoms), rotation=20, fontsize=8)
        ax.set_title(f"{proj} FSM projection", fontsize=10)
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[0][0].set_ylabel("σ̄_sci [arcsec]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", fontsize=8, ncol=len(labels))
    seeds = result["seeds"]
    fig.suptitle(f"every estimator mode on the same disturbance, reference engine (seed{'s' if len(seeds) > 1 else ''} "
                 f"{', '.join(map(str, seeds))}, {_duration(result)}{'; mean over seeds' if len(seeds) > 1 else ''})",
                 fontsize=10, x=0.01, ha="left")
    if skipped:
        fig.text(0.01, 0.01, "skipped (the scenario cannot run it; the reasons are in the JSON): "
                 + "; ".join(f"{m} on {', '.join(gs)}" for m, gs in skipped.items()), fontsize=7, va="bottom")
    fig.tight_layout(rect=(0, 0.04 if skipped else 0, 1, 0.95))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
