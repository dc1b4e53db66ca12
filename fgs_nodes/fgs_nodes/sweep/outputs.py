"""A sweep's outputs: the tidy table (``points.csv``, ``points.parquet``), ``summary.json`` and ``sweep.png``."""
from __future__ import annotations

import json
from pathlib import Path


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
    values: dict = {}
    for r in rows:
        v = tuple(r["params"].get(a) for a in axes)
        k = json.dumps(v)   # a swept value may be a list (disturbance.roll_amplitudes_arcsec=[[1, 4], ...])
        values.setdefault(k, v)
        groups.setdefault(k, {}).setdefault(r["mode"], {})[r["seed"]] = r["sigma_sci_arcsec"]
    out = []
    for k, by_mode in groups.items():
        d = {"params": dict(zip(axes, values[k]))}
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
                  x_label: str | None = None, figure: "FigureProcess | None" = None) -> dict[str, Path]:
    """``points.csv`` and ``points.parquet`` (the tidy table, same columns), ``summary.json`` and ``sweep.png`` in
    ``out`` (the figure: against the first axis; one curve per combination of the others, or a single curve when
    the axes were ``zipped``; drawn by ``figure`` if given, else, or if it fails, in this process)."""
    import csv
    out = Path(out)
    summ = summarise(rows, axes)
    args, kw = (summ, axes, out / "sweep.png", title), {"zipped": zipped, "x_label": x_label}
    drawing = figure is not None and bool(axes and summ) and figure.submit(*args, **kw)   # drawn beside the tables
    flat = tidy(rows)
    cols = list(dict.fromkeys(k for d in flat for k in d))
    with open(out / "points.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(flat)
    write_parquet(flat, cols, out / "points.parquet")
    (out / "summary.json").write_text(json.dumps({"axes": axes, "points": summ}, indent=1) + "\n")
    paths = {"csv": out / "points.csv", "parquet": out / "points.parquet", "summary": out / "summary.json"}
    if axes and summ:
        paths["figure"] = (figure.result() if drawing else None) or _figure(*args, **kw)
    return paths


class FigureProcess:
    """``sweep.png`` drawn in a forked process that imports matplotlib (about a second) while the sweep runs.

    Start it before the work (:meth:`submit` hands it the summary, :meth:`result` waits for the figure, :meth:`draw`
    does both; :meth:`close` ends it unused); where ``fork`` is not available, or the process fails, they return
    False or None and the caller draws the figure itself."""

    def __init__(self) -> None:
        import multiprocessing
        import sys
        self._conn = self._proc = None
        try:
            ctx = multiprocessing.get_context("fork")
        except ValueError:
            return
        sys.stdout.flush()
        sys.stderr.flush()   # nothing buffered is written twice
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_figure_server, args=(child, self._conn), daemon=True)
        self._proc.start()
        child.close()

    def submit(self, *args, **kw) -> bool:
        """Hand the process :func:`_figure`'s arguments; False if it cannot take them."""
        if self._conn is None:
            return False
        try:
            self._conn.send((args, kw))
            return True
        except OSError:
            self.close()
            return False

    def result(self) -> Path | None:
        """The submitted figure's path once drawn, or None if the process failed."""
        if self._conn is None:
            return None
        try:
            ok, out = self._conn.recv()
        except (EOFError, OSError):
            ok, out = False, None
        finally:
            self.close()
        return out if ok else None

    def draw(self, *args, **kw) -> Path | None:
        """:func:`_figure` of these arguments in the process: its path, or None if the process failed."""
        return self.result() if self.submit(*args, **kw) else None

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._proc.join(timeout=10)
            if self._proc.is_alive():
                self._proc.terminate()
            self._conn = None


def _figure_server(conn, parent_end) -> None:
    """The figure process: imports matplotlib, then draws the one figure it is sent (or ends when the pipe closes)."""
    parent_end.close()
    import io

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    # a first figure loads the fonts and fills the text and path caches: drawn now, not when the sweep is done
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1], "-o", label="σ̄_sci [%]")
    ax.fill_between([0, 1], [0, 0], [1, 1], alpha=0.2)
    ax.legend(fontsize=8)
    fig.suptitle("multi-star", fontsize=10)
    fig.tight_layout()
    fig.savefig(io.BytesIO(), format="png", dpi=110)
    plt.close(fig)
    try:
        args, kw = conn.recv()
    except EOFError:
        return
    try:
        conn.send((True, _figure(*args, **kw)))
    except Exception as exc:   # the parent draws it then, and sees the error itself
        conn.send((False, repr(exc)))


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
    """σ̄_sci per estimator mode and the reduction against the first swept value, the seed range as a band; one
    curve per combination of the other swept values (or one curve for zipped axes)."""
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
        for mode, style, name in (("single", "-o", "single-star"), ("multi", "-s", "multi-star"),
                                  ("rigid", "-^", "rigid"), ("kalman", "-d", "kalman")):
            if all(mode in d for d in ds):
                ax1.plot(xs, [d[mode]["mean"] for d in ds], style, label=f"{name}{tag}")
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
