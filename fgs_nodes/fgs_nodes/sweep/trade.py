"""The preset ``guide-star-trade``: guide-star magnitude against update rate for both apertures; its table, figure."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Iterable

from ..core.scenario import from_document, load_scenario, parse_yaml
from .plan import Point, plan
from .spec import Axis, SweepError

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
    from ..core.photometry import readout_time_s
    from ..study import SCENARIOS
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
    from ..core.camera import delay_steps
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
    from ..core.model import camera_params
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
