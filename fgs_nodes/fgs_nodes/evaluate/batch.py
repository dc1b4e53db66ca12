"""``fgs batch``: many emulated exposures with random roll phases and amplitudes, recorded as bags
and analysed like flight data (spec §9), then the study's histograms.

Each exposure ``i`` takes scenario ``scenarios[i % len(scenarios)]`` (by default one with FSC1
passive and one with FSC2 passive, both with the RSC), the scenario seed ``seed + i`` (camera
noise and rate jitter), and from one ``numpy.random.Generator(seed)``: the pendulation-mode roll
amplitude and frequency (uniform in the given ranges), the slow-mode amplitude, and both phases
(uniform in [0, 2π)). The study's selection is applied to every exposure and reported.

The exposures run on the batched reference engine by default (:mod:`fgs_nodes.core.batch_engine`: the
exposures of one structure together, Dask hands out batches; work too small to repay a local cluster's start
runs in this process), the flight analysis on each exposure's frames
as the engine made them (their stamps rounded to the nanosecond as a bag holds them), so the rows are those
of the bag path; with ``keep_bags`` each exposure is also written as a bag. ``engine="scalar"`` runs, records,
reads back and analyses each exposure alone (:func:`run_exposure`).
"""
from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np

from ..core.engine import run
from ..core.scenario import Scenario, from_document, load_scenario
from ..bag import read_bag, write_result
from . import bagmetrics, figures


def draw_scenario(base, rng: np.random.Generator, i: int, *, seed: int, duration_s: float,
                  roll_amplitude_arcsec, roll_frequency_hz, slow_amplitude_arcsec):
    """``base`` with exposure ``i``'s drawn roll modes; returns (Scenario, drawn values)."""
    a1 = float(rng.uniform(*roll_amplitude_arcsec))
    f1 = float(rng.uniform(*roll_frequency_hz))
    a2 = float(rng.uniform(*slow_amplitude_arcsec))
    p1, p2 = (float(v) for v in rng.uniform(0.0, 2 * np.pi, 2))
    doc = base.to_document()
    doc["scenario"].update(seed=seed + i, duration_s=duration_s, name=f"{base.name}_exp{i:03d}")
    d = doc["disturbance"]["ros__parameters"]
    d.update(roll_amplitudes_arcsec=[a1, a2], roll_frequencies_hz=[f1, d["roll_frequencies_hz"][1]],
             roll_phases_rad=[p1, p2], random_phases=False)
    drawn = {"roll_amplitudes_arcsec": [a1, a2], "roll_frequencies_hz": [f1, d["roll_frequencies_hz"][1]],
             "roll_phases_rad": [p1, p2]}
    return from_document(doc, source=base.source), drawn


def exposure_rows(i: int, sc, cameras: dict, sigma_sci_arcsec: float, drawn: dict, bag: str | None) -> list[dict]:
    """An exposure's rows (one per passive FSC) from its frames, as :func:`run_exposure` takes them from its bag:
    the flight analysis (:func:`fgs_nodes.evaluate.bagmetrics.flight_analysis`) on the frames with their stamps
    as a bag holds them (integer nanoseconds, ``sec + nanosec * 1e-9``)."""
    import dataclasses
    cams = {}
    for name, c in cameras.items():
        ns = np.round(c.stamp_s * 1e9).astype(np.int64)
        cams[name] = dataclasses.replace(c, stamp_s=(ns // 1_000_000_000) + (ns % 1_000_000_000) * 1e-9)
    fl = bagmetrics.flight_analysis(cams, {n: sc.nodes[n]["pixel_um"] for n in sc.cameras})
    return [{"exposure": i, "scenario": sc.name, "bag": bag, "passive": passive,
             "rsc_rms_px": fl["rsc_rms_px"], "sigma_sci_arcsec": sigma_sci_arcsec, **drawn,
             **{k: a[k] for k in ("rho", "k_fit", "k_fit_stderr", "alpha", "max_fsc_range_px",
                                  "rsc_range_px", "range_ok", "high_roll")}}
            for passive, a in fl["by_fsc"].items()]


def run_exposures(task: tuple) -> list[tuple[int, list[dict]]]:
    """Exposures of one structure, in a worker, on the batched engine (:func:`fgs_nodes.core.batch_engine.run_batch`):
    ``task`` = (kind, [(i, scenario_yaml, drawn values, bag path), ...], keep_bags) (in this process the Scenario
    parsed from that text may stand in for it), kind ``batch``, or ``scalar``
    for exposures the batch does not run (:func:`run_exposure` each). Returns ``(i, rows)`` per exposure; with
    ``keep_bags`` each exposure is written as a bag (the batch then keeps its trajectories)."""
    from ..core.batch_engine import run_batch
    from ..core.scenario import parse_yaml
    kind, items, keep_bags = task
    if kind == "scalar":
        return [(it[0], run_exposure((*it, keep_bags))) for it in items]
    scs = [text if isinstance(text, Scenario) else from_document(parse_yaml(text, written=True))
           for _, text, _, _ in items]
    res = run_batch(scs, trajectories=keep_bags)
    out = []
    for j, (i, _text, drawn, bag) in enumerate(items):
        if keep_bags:
            write_result(res.results[j], Path(bag), overwrite=True)
        out.append((i, exposure_rows(i, scs[j], res.cameras[j], res.metrics[j]["sigma_sci_arcsec"], drawn,
                                     str(bag) if keep_bags else None)))
    return out


def run_exposure(task: tuple) -> list[dict]:
    """One exposure, in a worker: run the scenario on the reference engine, record it as a bag, analyse it
    like flight data; the rows (one per passive FSC). ``task`` = (i, scenario_yaml, drawn values, bag path,
    keep_bags)."""
    from ..core.scenario import parse_yaml
    i, text, drawn, bag, keep_bags = task
    sc = text if isinstance(text, Scenario) else from_document(parse_yaml(text, written=True))
    bag = Path(bag)
    write_result(run(sc), bag, overwrite=True)
    m, _ = bagmetrics.evaluate(read_bag(bag))
    fl = m["flight_analysis"]
    rows = [{"exposure": i, "scenario": sc.name, "bag": str(bag), "passive": passive,
             "rsc_rms_px": fl["rsc_rms_px"], "sigma_sci_arcsec": m["sigma_sci_arcsec"], **drawn,
             **{k: a[k] for k in ("rho", "k_fit", "k_fit_stderr", "alpha", "max_fsc_range_px",
                                  "rsc_range_px", "range_ok", "high_roll")}}
            for passive, a in fl["by_fsc"].items()]
    if not keep_bags:
        shutil.rmtree(bag)
    return rows


def run_batch(*, scenarios: list[Path], n: int, out: Path, seed: int = 0, duration_s: float = 60.0,
              roll_amplitude_arcsec=(0.5, 2.0), roll_frequency_hz=(0.4, 0.6), slow_amplitude_arcsec=(2.0, 6.0),
              keep_bags: bool = True, scheduler: str | None = None, workers: int | None = None, engine: str = "batch",
              log=lambda s: print(s, file=sys.stderr, flush=True)) -> list[dict]:
    """Run, record and analyse ``n`` exposures on Dask (:mod:`fgs_nodes.cluster`: a local cluster on the cores,
    or ``scheduler``); writes ``batch.json``, ``batch.md`` and ``histograms.png``. The draws are made here, in
    exposure order, so the result does not depend on where or in which order exposures run. ``engine``: ``batch``
    (the batched engine, :func:`run_exposures`; without ``keep_bags`` no bag is written) or ``scalar``
    (:func:`run_exposure`: each exposure recorded, read back and analysed)."""
    from ..cluster import map_as_completed
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bases = [load_scenario(s) for s in scenarios]
    for b in bases:
        if not any(b.nodes[c]["role"] == "roll_sensor" for c in b.cameras):
            raise SystemExit(f"fgs batch: {b.source}: no camera with role roll_sensor (the RSC is needed)")
    rng = np.random.default_rng(seed)
    tasks, scs = [], []
    for i in range(n):
        sc, drawn = draw_scenario(bases[i % len(bases)], rng, i, seed=seed, duration_s=duration_s,
                                  roll_amplitude_arcsec=roll_amplitude_arcsec, roll_frequency_hz=roll_frequency_hz,
                                  slow_amplitude_arcsec=slow_amplitude_arcsec)
        tasks.append((i, sc, drawn, str(out / "bags" / sc.name)))   # the text for a Dask task: as_text
        scs.append(sc)
    by_exposure: dict[int, list[dict]] = {}

    def as_text(task: tuple) -> tuple:   # a worker's task holds the scenario's text (YAML)
        return (task[0], task[1].to_yaml(), *task[2:])

    def show(i: int, rows_i: list[dict]) -> None:
        by_exposure[i] = rows_i
        r = rows_i[-1]
        log(f"  exposure {i}: {r['scenario']} passive {r['passive']} rho {r['rho']:+.3f} k_fit {r['k_fit']:.3f} "
            f"RSC rms {r['rsc_rms_px']:.3f} px")

    if engine == "batch":
        import os
        from ..core.batch_engine import pays_no_cluster, plan_batches, unsupported
        why = [unsupported(sc) for sc in scs]
        here = scheduler is None and workers is None and pays_no_cluster(scs, why)   # no cluster: one process, sooner
        plan = plan_batches(scs, 1 if here else (workers or os.cpu_count()) if scheduler is None else None, why=why)
        here = here or (scheduler is None and len(plan) == 1)
        log(f"batch: {n} exposures in {len(plan)} batch{'es' if len(plan) != 1 else ''}"
            + (", in this process" if here else ""))
        items = [(k, [tasks[j] if here else as_text(tasks[j]) for j in idx], keep_bags) for k, idx in plan]
        for _, results in map_as_completed(run_exposures, items,
                                           keys=[f"fgs-exposures-{seed}-{idx[0]}-{len(idx)}" for _, idx in plan],
                                           scheduler=scheduler, workers=workers, what="batch batches", log=log,
                                           in_process=here):
            for i, rows_i in results:
                show(i, rows_i)
    else:
        for i, rows_i in map_as_completed(run_exposure, [(*as_text(t), keep_bags) for t in tasks],
                                          keys=[f"fgs-exposure-{seed}-{i}" for i in range(n)],
                                          scheduler=scheduler, workers=workers, what="batch exposures", log=log):
            show(i, rows_i)
    rows = [r for i in sorted(by_exposure) for r in by_exposure[i]]
    (out / "batch.json").write_text(json.dumps({"seed": seed, "n": n, "duration_s": duration_s,
                                                "roll_amplitude_arcsec": list(roll_amplitude_arcsec),
                                                "roll_frequency_hz": list(roll_frequency_hz),
                                                "slow_amplitude_arcsec": list(slow_amplitude_arcsec),
                                                "scenarios": [str(s) for s in scenarios], "exposures": rows},
                                               indent=2) + "\n")
    figures.batch_histograms(rows, out / "histograms.png")
    (out / "batch.md").write_text(summary(rows) + "\n")
    return rows


def summary(rows: list[dict]) -> str:
    """Per passive FSC: exposures, mean |ρ|, mean |k_fit|, selection pass counts."""
    L = ["| passive FSC | exposures | mean RSC rms [px] | mean \\|ρ\\| | mean \\|k_fit\\| | range < 10 px | high roll |",
         "|---|---|---|---|---|---|---|"]
    by: dict[str, list] = {}
    for r in rows:
        by.setdefault(r["passive"], []).append(r)
    for p, rs in sorted(by.items()):
        L.append(f"| {p} | {len(rs)} | {np.mean([r['rsc_rms_px'] for r in rs]):.3f} | "
                 f"{np.mean([abs(r['rho']) for r in rs]):.3f} | {np.mean([abs(r['k_fit']) for r in rs]):.3f} | "
                 f"{sum(r['range_ok'] for r in rs)} | {sum(r['high_roll'] for r in rs)} |")
    return "\n".join(L)
