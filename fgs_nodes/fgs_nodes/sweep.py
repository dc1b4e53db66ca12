"""``fgs sweep``: any scenario parameter over a range, every estimator mode at every point, on Dask.

A sweep is a base scenario, axes (``--set block.key=SPEC``), links
(``--link target=FACTOR*source``: e.g. FSC2 at minus FSC1's position), seeds and
estimator modes. :func:`plan` expands them into points (the Cartesian product of
the axes, or the axes zipped), each a complete, validated scenario, before
anything runs; :func:`run_sweep` runs the points on a Dask distributed cluster
(an in-process ``LocalCluster`` on the machine's cores by default, or any
scheduler address), appends each result to ``points.jsonl`` as it arrives (a
restarted sweep skips what is there), and writes the tidy table
``points.csv`` and ``points.parquet`` (the same columns), ``summary.json`` (seed
mean, min and max per point) and ``sweep.png``. On a batch system, dask-jobqueue's
SLURM and PBS clusters run the same path (:class:`~fgs_nodes.cluster.JobQueue`).

Every row holds its full resolved scenario (``points.jsonl``), so any point can be
re-run alone with ``fgs run`` or ``fgs engine-record``. Points run on the
reference engine (:func:`run_point`), or with ``graph`` on the ROS 2 node graph in
lockstep (:class:`GraphRunner`: one graph per worker at a time, each on a ROS
domain leased for it, its bag kept under ``<out>/runs/``), whose metrics are the
engine's bit for bit; the same point gives the same metrics wherever it runs.

SPEC: ``a:b:step`` (a to b inclusive), ``v1,v2,...`` (a list), ``[v1, v2]`` (a
YAML list), or one value. ``block`` is a node block (``optics_plant``,
``fsc1``, ...) or ``scenario``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import yaml

from .cluster import JobQueue, map_as_completed
from .core.params import ESTIMATOR_MODES
from .core.scenario import Scenario, ScenarioError, from_document, load_scenario, parse_yaml
from .study import with_estimator_mode  # a point's mode, as fgs estimators sets it

RESULTS = "points.jsonl"
RUNS = "runs"   # with --graph: one run folder (bag, logs, summary.json) per point, <out>/runs/<key>-<mode>


class SweepError(ValueError):
    """A sweep specification or one of its points is not valid (named)."""


@dataclass(frozen=True)
class Axis:
    """One swept parameter: ``path`` = ``block.key``, its values in order."""

    path: str
    values: tuple


@dataclass(frozen=True)
class Link:
    """``target = factor * source`` at every point (``fsc2.position_y_mm = -1 * fsc1.position_y_mm``)."""

    target: str
    source: str
    factor: float = 1.0


def _finite(v, text: str):
    """``v`` (a value or nested lists of them) with every number finite, else a SweepError."""
    if isinstance(v, list):
        return [_finite(x, text) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        raise SweepError(f"{text!r}: expected finite numbers")
    return v


def _scalar(text: str):
    try:
        number = float(text)   # 'nan', 'inf', '-Infinity': YAML would read them as strings
    except ValueError:
        number = 0.0
    if not math.isfinite(number):
        raise SweepError(f"{text!r}: expected a finite number")
    return _finite(yaml.safe_load(text), text)


def parse_values(text: str) -> tuple:
    """The values of a SPEC: ``a:b:step`` (inclusive), ``v1,v2``, ``[v1, v2]`` or one value."""
    text = text.strip()
    m = re.fullmatch(r"([^:]+):([^:]+):([^:]+)", text)
    if m:
        try:
            a, b, step = (float(x) for x in m.groups())
        except ValueError:
            raise SweepError(f"{text!r}: a range is a:b:step of numbers") from None
        if not all(math.isfinite(x) for x in (a, b, step)) or step <= 0 or b < a:
            raise SweepError(f"{text!r}: a range needs finite a <= b and step > 0")
        n = int(math.floor((b - a) / step + 1e-9)) + 1
        return tuple(a + i * step for i in range(n))
    if text.startswith("["):
        v = yaml.safe_load(text)
        if not isinstance(v, list) or not v:
            raise SweepError(f"{text!r}: expected a non-empty YAML list")
        return tuple(_finite(v, text))
    return tuple(_scalar(x) for x in text.split(",")) if "," in text else (_scalar(text),)


def parse_set(text: str) -> Axis:
    """``block.key=SPEC`` -> :class:`Axis`."""
    path, sep, spec = text.partition("=")
    if not sep or "." not in path:
        raise SweepError(f"--set {text!r}: expected block.key=SPEC (e.g. optics_plant.science_extent_x_mm=24:72:8)")
    return Axis(path.strip(), parse_values(spec))


def parse_link(text: str) -> Link:
    """``target=source``, ``target=-source`` or ``target=FACTOR*source`` -> :class:`Link`."""
    target, sep, expr = text.partition("=")
    m = re.fullmatch(r"\s*(-?)\s*(?:([0-9.eE+-]+)\s*\*\s*)?([A-Za-z_][\w]*\.[\w.]+)\s*", expr)
    if not sep or "." not in target or not m:
        raise SweepError(f"--link {text!r}: expected target=[-][FACTOR*]source, e.g. "
                         "fsc2.position_y_mm=-fsc1.position_y_mm")
    factor = float(m.group(2)) if m.group(2) else 1.0
    if not math.isfinite(factor):
        raise SweepError(f"--link {text!r}: the factor must be finite")
    return Link(target.strip(), m.group(3), -factor if m.group(1) else factor)


def seeds_of(text: str) -> tuple[int, ...]:
    """``1:5`` (inclusive) or ``1,2,7`` -> seeds."""
    m = re.fullmatch(r"(\d+):(\d+)", text.strip())
    if m:
        a, b = int(m.group(1)), int(m.group(2))
        if b < a:
            raise SweepError(f"--seeds {text!r}: expected a <= b")
        return tuple(range(a, b + 1))
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise SweepError(f"--seeds {text!r}: expected a:b or a list of integers") from None


@dataclass(frozen=True)
class Point:
    """One run of a sweep: the swept values, the seed, the estimator mode and the full scenario."""

    params: dict
    seed: int
    mode: str
    scenario_yaml: str
    key: str = field(default="")

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.params.items()) + f", seed {self.seed}, {self.mode}"


def _set_path(doc: dict, path: str, value) -> None:
    block, key = path.split(".", 1)
    if block == "scenario":
        doc["scenario"][key] = value
        return
    if block not in doc:
        raise SweepError(f"{path}: no block {block!r} in the scenario (blocks: {', '.join(doc)})")
    doc[block]["ros__parameters"][key] = value


def _get_path(doc: dict, path: str):
    block, key = path.split(".", 1)
    src = doc["scenario"] if block == "scenario" else doc.get(block, {}).get("ros__parameters", {})
    if key not in src:
        raise SweepError(f"{path}: not a parameter of the scenario")
    return src[key]


def plan(base: str | Path | Scenario, axes: Iterable[Axis] = (), links: Iterable[Link] = (), *,
         seeds: Iterable[int] | None = None, modes: Iterable[str] = ("single", "multi"),
         duration_s: float | None = None, zip_axes: bool = False) -> list[Point]:
    """Every point of a sweep, each a validated scenario.

    Parameters
    ----------
    base : path or Scenario
    axes : iterable of Axis
        Swept parameters; their Cartesian product, or zipped with ``zip_axes`` (equal lengths).
    links : iterable of Link
        Parameters set from another at every point.
    seeds : iterable of int, optional
        Scenario seeds (default: the base's).
    modes : iterable of str
        Estimator modes run at every point.
    duration_s : float, optional
        Override the run length [s].

    Raises
    ------
    SweepError
        Naming the axis, link or point that is not valid (a point's scenario error included), before
        anything runs.
    """
    import itertools
    sc = base if isinstance(base, Scenario) else load_scenario(base)
    axes, links, modes = tuple(axes), tuple(links), tuple(modes)
    for m in modes:
        if m not in ESTIMATOR_MODES:
            raise SweepError(f"--modes: {m!r} is not one of {list(ESTIMATOR_MODES)}")
    base_doc = sc.to_document()
    for p in [a.path for a in axes] + [x.source for x in links] + [x.target for x in links]:
        _get_path(base_doc, p)
    if zip_axes and len({len(a.values) for a in axes}) > 1:
        raise SweepError("--zip: every --set needs the same number of values "
                         f"({', '.join(f'{a.path}: {len(a.values)}' for a in axes)})")
    combos = (list(zip(*(a.values for a in axes))) if zip_axes else list(itertools.product(*(a.values for a in axes)))) \
        if axes else [()]
    seeds = tuple(seeds) if seeds is not None else (sc.seed,)
    out = []
    for combo in combos:
        params = {a.path: v for a, v in zip(axes, combo)}
        for seed in seeds:
            for mode in modes:
                doc = sc.to_document()
                for path, v in params.items():
                    _set_path(doc, path, v)
                for link in links:
                    v = link.factor * _get_path(doc, link.source)
                    _set_path(doc, link.target, v)
                with_estimator_mode(doc, mode)
                doc["scenario"]["seed"] = int(seed)
                if duration_s is not None:
                    doc["scenario"]["duration_s"] = float(duration_s)
                doc["scenario"]["name"] = f"{sc.name}_sweep"
                try:
                    point_sc = from_document(doc, source=sc.source)
                except ScenarioError as exc:
                    label = ", ".join(f"{k}={v}" for k, v in params.items())
                    raise SweepError(f"point {label or '(base)'}, seed {seed}, {mode}: {exc}") from None
                text = point_sc.to_yaml()
                out.append(Point(params, int(seed), mode, text, point_key(text)))
    return out


def point_key(scenario_yaml: str) -> str:
    """A point's id: the first 16 hex digits of the SHA-256 of its resolved scenario text."""
    return hashlib.sha256(scenario_yaml.encode()).hexdigest()[:16]


METRIC_KEYS = ("sigma_sci_arcsec",)


def run_point(scenario_yaml: str) -> dict:
    """Run one point's scenario on the reference engine; its metrics (JSON-ready, finite or None).

    A function of the scenario text alone, so a Dask worker anywhere gives the same numbers."""
    from .core.engine import run
    sc = from_document(parse_yaml(scenario_yaml))
    t0 = time.perf_counter()
    m = run(sc).metrics()
    return point_metrics(m, sc, time.perf_counter() - t0)


def point_metrics(metrics: dict, sc: Scenario, wall_s: float) -> dict:
    """A sweep row's metrics from a run's metrics table (the engine's, or a graph bag's evaluation: one
    layout): σ̄_sci and each FSC's total rms [arcsec], and the run's wall time [s].

    Raises
    ------
    ValueError
        σ̄_sci is not a finite number.
    """
    out = {"sigma_sci_arcsec": metrics.get("sigma_sci_arcsec"),
           "fsc_rms_arcsec": {c: v["total_arcsec"] for c, v in metrics.get("fsc_rms", {}).items()},
           "wall_s": wall_s}
    if not (isinstance(out["sigma_sci_arcsec"], float) and math.isfinite(out["sigma_sci_arcsec"])):
        raise ValueError(f"point {sc.name} seed {sc.seed}: sigma_sci is {out['sigma_sci_arcsec']!r}")
    return out


@dataclass(frozen=True)
class GraphRunner:
    """``scenario_yaml -> metrics`` on the ROS 2 node graph in lockstep (picklable: a Dask task).

    Each call runs one graph (every node its own process) on a free ROS domain leased for the run
    (:func:`fgs_nodes.graph.run.run_scenario`), in the run folder ``<runs_dir>/<point key>-<mode>``
    (its bag, logs and ``summary.json`` are kept), and evaluates the bag into the engine's metrics
    (:func:`fgs_nodes.graph.run.run_and_evaluate`, the path ``fgs study --graph`` uses). A folder left
    by a point that did not finish is replaced.

    Attributes
    ----------
    runs_dir : str
        Absolute path, as the workers see it (a shared file system on a batch system).
    timeout_s : float, optional
        Wall-clock limit of one run [s] (default: :func:`fgs_nodes.graph.run.default_timeout_s`).
    """

    runs_dir: str
    timeout_s: float | None = None

    def __call__(self, scenario_yaml: str) -> dict:
        import shutil
        from .graph.run import run_and_evaluate
        sc = from_document(parse_yaml(scenario_yaml))
        run_dir = Path(self.runs_dir) / f"{point_key(scenario_yaml)}-{sc.nodes['estimator']['mode']}"
        if run_dir.exists():   # not in points.jsonl, so that run did not finish: run the point again
            shutil.rmtree(run_dir)
        t0 = time.perf_counter()
        m, s = run_and_evaluate(sc, out_dir=run_dir, time_mode="lockstep", progress=False, timeout_s=self.timeout_s)
        if m is None:
            raise RuntimeError(f"point {sc.name} seed {sc.seed} ({sc.nodes['estimator']['mode']}): "
                               f"the graph run failed: {s.message} (see {run_dir})")
        out = point_metrics(m, sc, time.perf_counter() - t0)
        out.update(run_dir=str(run_dir), domain_id=s.data["domain_id"])
        return out


def check_graph(points: list[Point]) -> None:
    """Refuse, before anything runs, points the node graph would not run as the engine does.

    Raises
    ------
    SweepError
        A point's scenario runs in realtime (``scenario.time_mode``): ``--graph`` runs lockstep only.
    """
    for p in points:
        doc = yaml.load(p.scenario_yaml, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))   # libyaml: fast
        mode = doc["scenario"].get("time_mode", "lockstep")
        if mode != "lockstep":
            raise SweepError(f"--graph: point {p.label.lstrip(', ')}: scenario.time_mode is {mode!r}, expected "
                             "'lockstep' (a graph sweep runs in lockstep, where its metrics are the engine's bit for "
                             "bit)")


def load_done(out: Path) -> dict[str, dict]:
    """Rows already in ``out/points.jsonl`` by point key (a cut last line, from a killed sweep, is ignored)."""
    done = {}
    path = Path(out) / RESULTS
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[row["key"]] = row
    return done


def run_sweep(points: list[Point], out: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              jobqueue: JobQueue | None = None, graph: bool = False,
              runner: Callable[[str], dict] = run_point, limit: int | None = None,
              log: Callable[[str], None] | None = lambda s: print(s, file=sys.stderr, flush=True)) -> list[dict]:
    """Run the points not yet in ``out`` on Dask; returns every row of the sweep, in plan order.

    Parameters
    ----------
    points : list of Point
        From :func:`plan`.
    out : path
        The sweep folder (``points.jsonl``; :func:`write_outputs` adds the tables and the figure; with
        ``graph``, ``runs/<key>-<mode>/`` per point).
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:8786``); default: an in-process ``LocalCluster``.
    workers : int, optional
        ``LocalCluster`` worker processes (default: the machine's cores).
    jobqueue : JobQueue, optional
        Run on a SLURM or PBS cluster through dask-jobqueue instead (:func:`fgs_nodes.cluster.client`).
    graph : bool
        Run every point on the node graph in lockstep (:class:`GraphRunner`, run folders under
        ``out/runs``) instead of ``runner``; each row records ``"runner": "graph"`` (else ``"engine"``).
    runner : callable
        ``scenario_yaml -> metrics`` (default :func:`run_point`, the reference engine).
    limit : int, optional
        Stop after this many new points (the rest stay to do: a later run resumes).

    Raises
    ------
    SweepError
        ``graph`` with a point that is not lockstep (:func:`check_graph`), or ``out`` holds rows of the
        other runner (an engine sweep and a graph sweep each need their own folder); before anything runs.
    """
    out = Path(out)
    kind = "graph" if graph else "engine"
    if graph:
        check_graph(points)
        runner = GraphRunner(str((out / RUNS).resolve()))
    done = load_done(out)
    if {r.get("runner", "engine") for r in done.values()} - {kind}:
        raise SweepError(f"--out {out}: holds points run on the " + ("reference engine; a --graph sweep" if graph else
                         "node graph; a sweep without --graph") + " needs a folder of its own")
    out.mkdir(parents=True, exist_ok=True)
    todo = [p for p in points if p.key not in done]
    already = len(points) - len(todo)
    if limit is not None:
        todo = todo[:limit]
    if log:
        log(f"sweep: {len(points)} points, {already} already in {out}, {len(todo)} to run")
    if todo:
        with open(out / RESULTS, "a+b") as fb:   # a killed sweep may have left a cut last line: end it
            if fb.tell() and (fb.seek(-1, os.SEEK_END), fb.read(1))[1] != b"\n":
                fb.write(b"\n")
        with open(out / RESULTS, "a") as f:
            for i, result in map_as_completed(runner, [p.scenario_yaml for p in todo],
                                              keys=[f"fgs-point-{p.key}" for p in todo], scheduler=scheduler,
                                              workers=workers, jobqueue=jobqueue, what="sweep points", log=log):
                p = todo[i]
                row = {"key": p.key, "params": p.params, "seed": p.seed, "mode": p.mode, **result,
                       "runner": kind, "scenario_yaml": p.scenario_yaml}
                f.write(json.dumps(row) + "\n")
                f.flush()
                os.fsync(f.fileno())
                done[p.key] = row
    return [done[p.key] for p in points if p.key in done]


def tidy(rows: list[dict]) -> list[dict]:
    """One flat dict per row: the swept values, seed, mode, the metrics (no scenario text)."""
    out = []
    for r in rows:
        d = dict(r["params"])
        d.update(seed=r["seed"], mode=r["mode"], sigma_sci_arcsec=r["sigma_sci_arcsec"])
        d.update({f"fsc_rms_{c}_arcsec": v for c, v in r["fsc_rms_arcsec"].items()})
        d["key"] = r["key"]
        out.append(d)
    return out


def summarise(rows: list[dict], axes: list[str]) -> list[dict]:
    """Per point of the swept values: each mode's σ̄_sci over seeds (mean, min, max, n) and the
    multi-star reduction ``1 - multi/single`` per seed (mean, min, max) [%]."""
    groups: dict = {}
    for r in rows:
        k = tuple(r["params"].get(a) for a in axes)
        groups.setdefault(k, {}).setdefault(r["mode"], {})[r["seed"]] = r["sigma_sci_arcsec"]
    out = []
    for k, by_mode in groups.items():
        d = {"params": dict(zip(axes, k))}
        for mode, by_seed in by_mode.items():
            v = list(by_seed.values())
            d[mode] = {"mean": sum(v) / len(v), "min": min(v), "max": max(v), "n": len(v)}
        if "single" in by_mode and "multi" in by_mode:
            red = [100 * (1 - by_mode["multi"][s] / by_mode["single"][s]) for s in by_mode["single"]
                   if s in by_mode["multi"]]
            if red:
                d["reduction_pct"] = {"mean": sum(red) / len(red), "min": min(red), "max": max(red), "n": len(red)}
        out.append(d)
    return out


def write_outputs(rows: list[dict], axes: list[str], out: str | Path, *, title: str = "", zipped: bool = False,
                  x_label: str | None = None) -> dict[str, Path]:
    """``points.csv`` and ``points.parquet`` (the tidy table, same columns), ``summary.json`` and ``sweep.png`` in
    ``out`` (the figure: against the first axis; one curve per combination of the others, or a single curve when
    the axes were ``zipped``)."""
    import csv
    out = Path(out)
    flat = tidy(rows)
    cols = list(dict.fromkeys(k for d in flat for k in d))
    with open(out / "points.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(flat)
    write_parquet(flat, cols, out / "points.parquet")
    summ = summarise(rows, axes)
    (out / "summary.json").write_text(json.dumps({"axes": axes, "points": summ}, indent=1) + "\n")
    paths = {"csv": out / "points.csv", "parquet": out / "points.parquet", "summary": out / "summary.json"}
    if axes and summ:
        paths["figure"] = _figure(summ, axes, out / "sweep.png", title, zipped=zipped, x_label=x_label)
    return paths


def write_parquet(flat: list[dict], cols: list[str], path: Path) -> Path:
    """The tidy table as Parquet (pyarrow), columns in ``cols`` order, a missing value null.

    Each column's type is inferred by pyarrow (a swept value that is a list becomes a list column); a
    column of values it cannot put in one type (a mix of numbers and text) is written as their text, as
    in the CSV."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    arrays = {}
    for c in cols:
        values = [d.get(c) for d in flat]
        try:
            arrays[c] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arrays[c] = pa.array([None if v is None else str(v) for v in values], type=pa.string())
    pq.write_table(pa.table(arrays), path)
    return path


def _figure(summ: list[dict], axes: list[str], path: Path, title: str, *, zipped: bool, x_label: str | None) -> Path:
    """σ̄_sci per mode and the reduction against the first swept value, the seed range as a band; one curve per
    combination of the other swept values (or one curve for zipped axes)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    x_axis, others = axes[0], ([] if zipped else axes[1:])
    curves: dict = {}
    for d in summ:
        curves.setdefault(tuple(d["params"][a] for a in others), []).append(d)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for other, ds in curves.items():
        ds = sorted(ds, key=lambda d: d["params"][x_axis])
        xs = [d["params"][x_axis] for d in ds]
        tag = (" (" + ", ".join(f"{a.split('.')[-1]}={v}" for a, v in zip(others, other)) + ")") if others else ""
        for mode, style in (("single", "-o"), ("multi", "-s")):
            if all(mode in d for d in ds):
                ax1.plot(xs, [d[mode]["mean"] for d in ds], style, label=f"{mode}-star{tag}")
                ax1.fill_between(xs, [d[mode]["min"] for d in ds], [d[mode]["max"] for d in ds], alpha=0.2)
        if all("reduction_pct" in d for d in ds):
            ax2.plot(xs, [d["reduction_pct"]["mean"] for d in ds], "-o", label=f"reduction{tag}")
            ax2.fill_between(xs, [d["reduction_pct"]["min"] for d in ds], [d["reduction_pct"]["max"] for d in ds],
                             alpha=0.2)
    ax1.set_xlabel(x_label or x_axis)
    ax1.set_ylabel("σ̄_sci [arcsec]")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.set_xlabel(x_label or x_axis)
    ax2.set_ylabel("multi-star reduction of σ̄_sci [%]")
    ax2.grid(alpha=0.3)
    if ax2.lines:
        ax2.legend(fontsize=8)
    fig.suptitle((title or "fgs sweep") + " (band: min to max over seeds)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --- presets ------------------------------------------------------------------------------------

SUPERBIT_L_MM, GIGABIT_L_MM = 40.6, 150.0          # spec §2: FSC separation l
SUPERBIT_FIELD_MM, IMX811_FIELD_MM = (36.0, 24.0), (53.4, 40.0)   # spec §2 science fields (x, y)


def focal_plane_size(*, n: int = 8, scenarios_dir: Path | None = None) -> tuple[Path, list[Axis]]:
    """The study's question as a curve: on GigaBIT's optics (d, detectors, gain scale), the FSC separation
    l and the science field together from SuperBIT's scale (l = 40.6 mm, 36 x 24 mm) to GigaBIT's
    (l = 150 mm, the IMX811's 53.4 x 40 mm), in ``n`` zipped steps; FSC1 at +l/2, FSC2 at -l/2."""
    from .study import SCENARIOS
    base = (scenarios_dir or SCENARIOS) / "gigabit_multi.yaml"
    u = [i / (n - 1) for i in range(n)]
    half = tuple(round(0.5 * (SUPERBIT_L_MM + f * (GIGABIT_L_MM - SUPERBIT_L_MM)), 6) for f in u)
    fx = tuple(round(SUPERBIT_FIELD_MM[0] + f * (IMX811_FIELD_MM[0] - SUPERBIT_FIELD_MM[0]), 6) for f in u)
    fy = tuple(round(SUPERBIT_FIELD_MM[1] + f * (IMX811_FIELD_MM[1] - SUPERBIT_FIELD_MM[1]), 6) for f in u)
    return base, [Axis("fsc1.position_y_mm", half), Axis("fsc2.position_y_mm", tuple(-h for h in half)),
                  Axis("optics_plant.science_extent_x_mm", fx), Axis("optics_plant.science_extent_y_mm", fy)]


# --- the guide-star trade (issue 16) --------------------------------------------------------------

TRADE_SCENARIOS = ("superbit_multi_photometric.yaml", "gigabit_multi_photometric.yaml")
"""The two apertures of the trade: SuperBIT's 0.5 m and GigaBIT's 1.2 m (assumed; see the files)."""
TRADE_RATES_HZ = (10.0, 20.0, 40.0, 80.0)
"""[Hz] update rates of the trade (our choice: around the study's 8 and 20 Hz, up to below the 100 Hz loop)."""
TRADE_MAGS = (8.0, 18.0)
"""[mag] guide-star magnitude range of the trade (V, the photometric scenarios' band)."""
TRADE_USABLE_MARGIN = 0.10
"""[-] a guide star is usable while σ̄_sci stays within this fraction above the best of its curve (our choice)."""
TRADE_MIN_SNR = 10.0
"""[-] and while every guide camera's SNR per frame is at least this (our choice: the Cramér-Rao centroid noise
assumes a star that is found and fitted, which a frame near SNR 1 does not give; 10 leaves margin above the 5 to 7
a detection threshold usually takes)."""
TRADE_AXES = ("fsc2.guide_star_mag", "fsc2.rate_hz", "fsc2.aperture_diameter_m")
"""The swept values a trade row is summarised by (both cameras share them)."""


def guide_star_trade(*, n: int = 11, rates_hz: Iterable[float] = TRADE_RATES_HZ, mags: tuple[float, float] = TRADE_MAGS,
                     seeds: Iterable[int] | None = None, modes: Iterable[str] = ("single", "multi"),
                     duration_s: float | None = None, scenarios_dir: Path | None = None) -> list[Point]:
    """The designer's trade as points: guide-star magnitude against update rate, for both apertures.

    For each photometric scenario (:data:`TRADE_SCENARIOS`) and each update rate ``f``, both guide cameras
    run synchronously at ``f`` (``rate_sigma_hz`` 0, so every frame interval is ``1/f``) with the longest
    exposure the rate allows, ``exposure_s = 1/f − t_read`` (``t_read`` the camera's ROI readout,
    :func:`fgs_nodes.core.photometry.readout_time_s`), and both guide stars take ``n`` magnitudes from
    ``mags[0]`` to ``mags[1]``; everything else is the scenario's. Each point's params hold every value set
    (magnitudes, rate, jitter, exposure and the aperture, per camera).

    Raises
    ------
    SweepError
        A rate whose readout leaves no exposure, or a point the scenario loader refuses.
    """
    from .core.photometry import readout_time_s
    from .study import SCENARIOS
    if n < 2:
        raise SweepError(f"--points {n}: the guide-star trade needs at least 2 magnitudes")
    vs = tuple(round(mags[0] + (mags[1] - mags[0]) * i / (n - 1), 6) for i in range(n))
    out: list[Point] = []
    for name in TRADE_SCENARIOS:
        sc = load_scenario((scenarios_dir or SCENARIOS) / name)
        cams = [c for c in sc.cameras if sc.nodes[c]["noise_model"] == "photometric"]
        for f in rates_hz:
            axes = []
            for c in cams:
                p = sc.nodes[c]
                t_read = readout_time_s(p["roi_width_px"], p["roi_height_px"], p["pixel_rate_px_per_s"],
                                        p["readout_overhead_s"])
                exposure = 1.0 / f - t_read
                if not exposure > 0:
                    raise SweepError(f"guide-star trade: {name} {c} at {f:g} Hz: the ROI readout ({t_read:g} s) "
                                     "leaves no exposure")
                axes += [Axis(f"{c}.guide_star_mag", vs), Axis(f"{c}.rate_hz", (float(f),) * n),
                         Axis(f"{c}.rate_sigma_hz", (0.0,) * n), Axis(f"{c}.exposure_s", (exposure,) * n),
                         Axis(f"{c}.aperture_diameter_m", (p["aperture_diameter_m"],) * n)]
            out += plan(sc, axes, seeds=seeds, modes=modes, duration_s=duration_s, zip_axes=True)
    return out


def latency_figures(c, dt_s: float) -> dict[str, float]:
    """A camera's latency as the loop sees it: ``latency_s`` (end of exposure to publication: ROI readout plus
    processing, :attr:`~fgs_nodes.core.camera.CameraParams.latency_s`), ``delay_s`` (the whole steps of
    ``dt_s`` that takes: a frame is published at the first step at or after stamp + latency) and
    ``age_at_publication_s`` (the exposure's middle to publication: ``exposure_s / 2 + delay_s``) [s]."""
    from .core.camera import delay_steps
    delay = delay_steps(c, dt_s) * dt_s
    return {"latency_s": c.latency_s, "delay_s": delay, "age_at_publication_s": 0.5 * c.exposure_s + delay}


def trade_table(rows: list[dict], *, margin: float = TRADE_USABLE_MARGIN, min_snr: float = TRADE_MIN_SNR) -> list[dict]:
    """The trade per aperture and update rate: each magnitude's photometric budget and σ̄_sci, and the faintest
    usable guide star.

    Each row's budget comes from its own scenario (:attr:`fgs_nodes.core.camera.CameraParams.budget`, no run
    needed): per camera the star's electrons, SNR, centroid noise [px] and [arcsec] (× the camera's
    ``pixel_scale_arcsec_per_px``), whether it saturates, and its latency (:func:`latency_figures`). Per mode, counted from the brightest unsaturated
    magnitude towards fainter ones while every magnitude on the way qualifies:

    * ``faintest_by_sigma_sci_mag``: unsaturated, σ̄_sci (seed mean) at most ``(1 + margin)`` times the best
      σ̄_sci of the curve's unsaturated points;
    * ``faintest_usable_mag``: that, and every camera's SNR at least ``min_snr``.

    None when no magnitude qualifies. A saturated point's σ̄_sci is the loop's without any valid frame (the
    controller holds: open loop), not a guided one.
    """
    from .core.model import camera_params
    curves: dict = {}
    for r in rows:
        sc = from_document(parse_yaml(r["scenario_yaml"]))
        cams = {c.name: c for c in camera_params(sc) if c.budget is not None}
        ref = cams[sorted(cams)[-1]]
        key = (ref.aperture_diameter_m, ref.rate_hz)
        pt = curves.setdefault(key, {}).setdefault(ref.guide_star_mag, {"mag": ref.guide_star_mag, "sigma_sci": {}})
        pt["cameras"] = {n: {"star_e": c.budget.star_e, "snr": c.budget.snr, "exposure_s": c.exposure_s,
                             **latency_figures(c, sc.dt_s),
                             "centroid_sigma_px": c.budget.centroid_sigma_px,
                             "centroid_sigma_arcsec": c.budget.centroid_sigma_px * c.pixel_scale_arcsec_per_px,
                             "peak_e": c.budget.peak_e, "saturated": c.budget.saturated} for n, c in cams.items()}
        pt["saturated"] = any(c.budget.saturated for c in cams.values())
        pt["min_snr"] = min(c.budget.snr for c in cams.values())
        pt["sigma_sci"].setdefault(r["mode"], []).append(r["sigma_sci_arcsec"])
    out = []
    for (d, f), by_mag in sorted(curves.items()):
        pts = [by_mag[m] for m in sorted(by_mag)]
        for p in pts:
            p["sigma_sci_arcsec"] = {mode: sum(v) / len(v) for mode, v in p.pop("sigma_sci").items()}
        usable = {}
        for mode in sorted({m for p in pts for m in p["sigma_sci_arcsec"]}):
            ok = [p for p in pts if not p["saturated"] and mode in p["sigma_sci_arcsec"]]
            if not ok:
                usable[mode] = {"best_sigma_sci_arcsec": None, "faintest_by_sigma_sci_mag": None,
                                "faintest_usable_mag": None}
                continue
            best = min(p["sigma_sci_arcsec"][mode] for p in ok)
            found = {"faintest_by_sigma_sci_mag": None, "faintest_usable_mag": None}
            for name, snr_floor in (("faintest_by_sigma_sci_mag", -math.inf), ("faintest_usable_mag", min_snr)):
                for p in pts[pts.index(ok[0]):]:
                    if (p["saturated"] or p["sigma_sci_arcsec"].get(mode, math.inf) > (1 + margin) * best
                            or p["min_snr"] < snr_floor):
                        break
                    found[name] = p["mag"]
            usable[mode] = {"best_sigma_sci_arcsec": best, **found}
        out.append({"aperture_diameter_m": d, "rate_hz": f, "margin": margin, "min_snr": min_snr, "usable": usable,
                    "points": pts})
    return out


def write_trade(rows: list[dict], out: str | Path, *, margin: float = TRADE_USABLE_MARGIN,
                min_snr: float = TRADE_MIN_SNR) -> dict[str, Path]:
    """``trade.json`` (:func:`trade_table`) and ``trade.png`` in ``out``: per aperture, against the guide-star
    magnitude, each camera's centroid noise [arcsec] and SNR per frame, and σ̄_sci, one curve per update rate
    (crosses: saturated frames, left off the curves; triangles: the faintest usable star, multi-star)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out)
    table = trade_table(rows, margin=margin, min_snr=min_snr)
    (out / "trade.json").write_text(json.dumps({"margin": margin, "min_snr": min_snr, "curves": table}, indent=1)
                                    + "\n")
    apertures = sorted({c["aperture_diameter_m"] for c in table})
    rates = sorted({c["rate_hz"] for c in table})
    colours = {f: plt.cm.viridis(0.9 * i / max(len(rates) - 1, 1)) for i, f in enumerate(rates)}
    fig, axs = plt.subplots(3, len(apertures), figsize=(5.8 * len(apertures), 11.0), squeeze=False, sharex=True)
    for j, d in enumerate(apertures):
        ax_n, ax_r, ax_s = axs[0][j], axs[1][j], axs[2][j]
        for c in (c for c in table if c["aperture_diameter_m"] == d):
            col, pts, f = colours[c["rate_hz"]], c["points"], c["rate_hz"]
            mags = [p["mag"] for p in pts]
            for cam, style in zip(sorted(pts[0]["cameras"]), ("--", "-")):
                ax_n.plot(mags, [p["cameras"][cam]["centroid_sigma_arcsec"] for p in pts], style, color=col,
                          label=f"{cam}, {f:g} Hz")
                ax_r.plot(mags, [p["cameras"][cam]["snr"] for p in pts], style, color=col, label=f"{cam}, {f:g} Hz")
            guided = [p for p in pts if not p["saturated"]]
            age = max(q["age_at_publication_s"] for q in pts[0]["cameras"].values())   # exposure mid -> loop
            for mode, style in (("multi", "-o"), ("single", ":s")):
                if guided and all(mode in p["sigma_sci_arcsec"] for p in guided):
                    ax_s.plot([p["mag"] for p in guided], [p["sigma_sci_arcsec"][mode] for p in guided], style,
                              color=col, ms=3, label=f"{mode}-star, {f:g} Hz, centroid age {age * 1e3:.0f} ms")
            u = c["usable"].get("multi", {}).get("faintest_usable_mag")
            if u is not None:
                pu = next(p for p in pts if p["mag"] == u)
                ax_s.plot([u], [pu["sigma_sci_arcsec"]["multi"]], "v", color=col, ms=10)
                ax_r.plot([u], [pu["min_snr"]], "v", color=col, ms=10)
            sat = [p for p in pts if p["saturated"]]
            for ax, ys in ((ax_n, [min(q["centroid_sigma_arcsec"] for q in p["cameras"].values()) for p in sat]),
                           (ax_r, [p["min_snr"] for p in sat])):
                ax.plot([p["mag"] for p in sat], ys, "x", color="red", ms=7)
        ax_r.axhline(min_snr, color="grey", lw=0.8)
        for ax in (ax_n, ax_r, ax_s):
            ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=6, ncol=2)
        ax_n.set_title(f"aperture {d:g} m: centroid noise per frame (Cramér-Rao; x: saturated)", fontsize=9)
        ax_n.set_ylabel("centroid noise per axis [arcsec]")
        ax_r.set_title(f"aperture {d:g} m: SNR per frame (line: {min_snr:g}; ▼ faintest usable, multi-star)",
                       fontsize=9)
        ax_r.set_ylabel("SNR per frame")
        ax_s.set_title(f"aperture {d:g} m: σ̄_sci, guided points; centroid age = exposure middle → published",
                       fontsize=9)
        ax_s.set_ylabel("σ̄_sci [arcsec]")
        ax_s.set_xlabel("guide-star magnitude [V]")
    fig.suptitle(f"guide-star trade: exposure = 1/rate − ROI readout, both FSCs synchronous; usable: unsaturated, "
                 f"SNR ≥ {min_snr:g}, σ̄_sci within {100 * margin:g} % of the curve's best", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "trade.png", dpi=110)
    plt.close(fig)
    return {"trade": out / "trade.json", "trade_figure": out / "trade.png"}
