"""Running a sweep's points on Dask: on the reference engine or the node graph, each row appended as it arrives.

A restarted sweep skips the points already in ``points.jsonl``.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import yaml

from ..cluster import JobQueue, map_as_completed
from ..core.scenario import Scenario, from_document, parse_yaml
from .plan import Point, point_key
from .spec import SweepError

RESULTS = "points.jsonl"
RUNS = "runs"   # with --graph: one run folder (bag, logs, summary.json) per point, <out>/runs/<key>-<mode>


METRIC_KEYS = ("sigma_sci_arcsec",)
ENGINES = ("batch", "scalar")   # the reference engine over batches of points, or one point at a time


def run_point(scenario_yaml: str) -> dict:
    """Run one point's scenario on the reference engine; its metrics (JSON-ready, finite or None).

    A function of the scenario text alone, so a Dask worker anywhere gives the same numbers (in this process,
    the Scenario parsed from that text may stand in for it)."""
    from ..core.engine import run
    sc = _scenario(scenario_yaml)
    t0 = time.perf_counter()
    m = run(sc).metrics()
    return point_metrics(m, sc, time.perf_counter() - t0)


def _scenario(text: str | Scenario) -> Scenario:
    """A point's scenario from its text (a Dask task's), or as it is (a run in this process)."""
    return text if isinstance(text, Scenario) else from_document(parse_yaml(text, written=True))


def run_points(task: tuple) -> list[dict]:
    """One Dask task of a batched sweep: ``("batch", [scenario_yaml, ...])``, points of one structure run together
    on the batched engine (:func:`fgs_nodes.core.batch_engine.run_batch`), or ``("scalar", [scenario_yaml])``, a
    point the batch does not run (:func:`fgs_nodes.core.batch_engine.unsupported`) on the scalar engine. Each
    point's metrics (:func:`run_point`'s; ``wall_s`` the batch's wall time over its points)."""
    kind, texts = task
    if kind == "scalar":
        return [run_point(t) for t in texts]
    from ..core.batch_engine import run_batch
    scs = [_scenario(t) for t in texts]
    t0 = time.perf_counter()
    res = run_batch(scs)
    wall = (time.perf_counter() - t0) / len(scs)
    return [point_metrics(m, sc, wall) for m, sc in zip(res.metrics, scs)]


def batches(points: list[Point], workers: int | None = None, scenarios: list[Scenario] | None = None,
            why: list | None = None) -> list[tuple[str, list[int]]]:
    """The points grouped for :func:`run_points` (:func:`fgs_nodes.core.batch_engine.plan_batches`: by structure,
    split over ``workers``; a point the batch does not run alone, on the scalar engine); ``scenarios``: the points'
    scenarios if already parsed, ``why`` their :func:`~fgs_nodes.core.batch_engine.unsupported` if found."""
    from ..core.batch_engine import plan_batches
    return plan_batches(scenarios or [_scenario(p.scenario_yaml) for p in points], workers, why=why)


def point_metrics(metrics: dict, sc: Scenario, wall_s: float) -> dict:
    """A sweep row's metrics from a run's metrics table (the engine's, or a graph bag's evaluation: one
    layout): σ̄_sci and each FSC's total rms [arcsec], the run's wall time [s], and with a roll actuator its
    figures (``roll_actuator``, :func:`fgs_nodes.core.roll.roll_metrics`).

    Raises
    ------
    ValueError
        σ̄_sci is not a finite number.
    """
    out = {"sigma_sci_arcsec": metrics.get("sigma_sci_arcsec"),
           "fsc_rms_arcsec": {c: v["total_arcsec"] for c, v in metrics.get("fsc_rms", {}).items()},
           "wall_s": wall_s}
    if "roll_actuator" in metrics:   # a roll loop: its travel, rate and translation-only residual (core.roll)
        out["roll_actuator"] = metrics["roll_actuator"]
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
        from ..graph.run import run_and_evaluate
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
              runner: Callable[[str], dict] = run_point, limit: int | None = None, engine: str = "batch",
              log: Callable[[str], None] | None = lambda s: print(s, file=sys.stderr, flush=True)) -> list[dict]:
    """Run the points not yet in ``out`` on Dask; returns every row of the sweep, in plan order.

    Parameters
    ----------
    points : list of Point
        From :func:`~.plan.plan`.
    out : path
        The sweep folder (``points.jsonl``; :func:`~.outputs.write_outputs` adds the tables and the figure; with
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
    engine : {"batch", "scalar"}
        With the default ``runner``: ``batch`` groups the points by structure into batches of the batched engine
        (:func:`batches`, :func:`run_points`; Dask runs batches, progress per batch; on the local cluster, work too
        small to repay the cluster's start, :func:`fgs_nodes.core.batch_engine.pays_no_cluster` with ``workers``
        not given, or a single batch, runs in this process); ``scalar`` runs each point alone (:func:`run_point`).
        The metrics agree to 1e-12 relative (``core.batch_engine``).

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
            def write(p: Point, result: dict, sync: bool = True) -> None:
                row = {"key": p.key, "params": p.params, "seed": p.seed, "mode": p.mode, **result,
                       "runner": kind, "scenario_yaml": p.scenario_yaml}
                f.write(json.dumps(row) + "\n")
                if sync:
                    flush()
                done[p.key] = row

            def flush() -> None:
                f.flush()
                os.fsync(f.fileno())

            if engine == "batch" and not graph and runner is run_point:
                from ..core.batch_engine import pays_no_cluster, unsupported
                local = scheduler is None and jobqueue is None
                scs = [_scenario(p.scenario_yaml) for p in todo]
                why = [unsupported(sc) for sc in scs]
                here = local and workers is None and pays_no_cluster(scs, why)   # no cluster: one process, sooner
                tasks = batches(todo, 1 if here else (workers or os.cpu_count()) if local else None, scs, why)
                here = here or (local and len(tasks) == 1)
                if log:
                    log(f"sweep: {len(todo)} points in {len(tasks)} batch{'es' if len(tasks) != 1 else ''} "
                        f"({sum(t[0] == 'scalar' for t in tasks)} on the scalar engine)"
                        + (", in this process" if here else ""))
                for i, results in map_as_completed(run_points, [(k, [scs[j] if here else todo[j].scenario_yaml
                                                                     for j in idx]) for k, idx in tasks],
                                                   keys=[f"fgs-batch-{todo[idx[0]].key}-{len(idx)}" for _, idx in tasks],
                                                   scheduler=scheduler, workers=workers, jobqueue=jobqueue,
                                                   what="sweep points" if all(k == "scalar" for k, _ in tasks)
                                                   else "sweep batches", log=log, in_process=here):
                    for j, result in zip(tasks[i][1], results):   # a batch's rows on disk together
                        write(todo[j], result, sync=False)
                    flush()
            else:
                for i, result in map_as_completed(runner, [p.scenario_yaml for p in todo],
                                                  keys=[f"fgs-point-{p.key}" for p in todo], scheduler=scheduler,
                                                  workers=workers, jobqueue=jobqueue, what="sweep points", log=log):
                    write(todo[i], result)
    return [done[p.key] for p in points if p.key in done]
