"""``fgs loop`` as a function: the model, its report and figure, and with ``measure`` the broadband run
(reference engine, or the node graph in lockstep) and the measured sensitivity over the predicted one."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.scenario import Scenario
from .analysis import report
from .figures import bode_figure
from .measure import BAND_HZ, NPERSEG, RMS_ARCSEC, broadband_scenario, estimate_s, summary
from .model import KERNEL_SIM_S, build_loop


def _json_ready(v):
    if isinstance(v, dict):
        return {k: _json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_ready(x) for x in v]
    if isinstance(v, float) and not np.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _json_ready(v.item())
    return v


def measured_run(scenario: Scenario, *, graph: bool = False, out_dir: Path | None = None, progress: bool = False):
    """Run ``scenario`` (a :func:`~.measure.broadband_scenario`) and return ``(attitude_rad, camera_truth_mm,
    camera names)``: on the reference engine, or with ``graph`` on the node graph in lockstep, read back
    from its bag (``out_dir/graph``)."""
    if not graph:
        from ..core.engine import run
        r = run(scenario)
        return r.attitude_rad, r.camera_truth_mm, list(r.cameras)
    from ..bag import read_bag
    from ..graph import run_scenario
    s = run_scenario(scenario, out_dir=Path(out_dir) / "graph", time_mode="lockstep", progress=progress)
    if not s.ok:
        raise RuntimeError(f"the graph run failed: {s.message} (see {Path(out_dir) / 'graph'})")
    b = read_bag(s.bag_path)
    return b.attitude_rad, b.camera_truth_mm, list(b.truth_camera_names)


def loop_report(scenario: Scenario, out_dir: str | Path, *, measure: bool = False, graph: bool = False,
                duration_s: float | None = None, rms_arcsec: float = RMS_ARCSEC,
                band_hz: tuple[float, float] = BAND_HZ, nperseg: int = NPERSEG,
                sim_s: float = KERNEL_SIM_S, progress: bool = False) -> dict:
    """Write ``loop.json`` and ``loop.png`` for ``scenario`` into ``out_dir``; return the report.

    With ``measure`` the scenario's disturbance is replaced by :func:`~.measure.broadband_scenario`
    (``measure_scenario.yaml`` holds it: ``fgs run`` takes it as it is), the run's sensitivity is
    estimated (:func:`~.measure.estimate_s`) and overlaid, and ``loop.json`` gets ``measured``
    (:func:`~.measure.summary`, the run: engine or graph, its length). The model is the broadband
    scenario's (the same loop: only the disturbance differs).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    measured = None
    if measure:
        scenario = broadband_scenario(scenario, rms_arcsec=rms_arcsec, band_hz=band_hz, duration_s=duration_s)
        (out / "measure_scenario.yaml").write_text(scenario.to_yaml())
    model = build_loop(scenario, sim_s=sim_s)
    rep = report(model)
    if measure:
        att, truth, names = measured_run(scenario, graph=graph, out_dir=out, progress=progress)
        measured = estimate_s(model, att, truth, names, nperseg=nperseg, band_hz=band_hz)
        rep["measured"] = {"runner": "graph (lockstep)" if graph else "reference engine",
                           "duration_s": scenario.duration_s, "rms_arcsec": rms_arcsec, "band_hz": list(band_hz),
                           "nperseg": nperseg, "coherence_min": measured["x"]["coherence_min"],
                           "axes": summary(measured)}
        for ax, m in measured.items():   # the figure shows the driven band only
            keep = (m["f_hz"] >= band_hz[0]) & (m["f_hz"] <= band_hz[1])
            measured[ax] = {**m, **{k: m[k][keep] for k in ("f_hz", "S", "S_pred", "good", "coherence", "diff_db")}}
    (out / "loop.json").write_text(json.dumps(_json_ready(rep), indent=2) + "\n")
    bode_figure(model, rep, out / "loop.png", measured=measured)
    return rep
