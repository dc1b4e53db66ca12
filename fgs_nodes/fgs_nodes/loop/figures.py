"""The figures of ``fgs loop`` (Bode: L, S, T per axis, the measured S over it) and ``fgs tune`` (the search)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .analysis import bode_data
from .model import AXES, LoopModel


def _db(v):
    return 20.0 * np.log10(np.maximum(np.abs(v), 1e-300))


def bode_figure(model: LoopModel, report: dict, path: str | Path, measured: dict | None = None) -> Path:
    """``loop.png``: per axis, the magnitude of L, S and T [dB] and the phase of L [deg] against frequency,
    the crossover and the −3 dB rejection bandwidth marked; with ``measured`` (:func:`.measure.estimate_s`
    results by axis) the measured |S| where its coherence exceeds the threshold, and the predicted one
    at the measured point."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    data = bode_data(model)
    fig, axs = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for j, ax in enumerate(AXES):
        d, m = data[ax], report["axes"][ax]
        top, bot = axs[0, j], axs[1, j]
        top.semilogx(d["f_hz"], _db(d["L"]), label="L (open loop)")
        top.semilogx(d["f_hz"], _db(d["S"]), label="S (sensitivity)")
        top.semilogx(d["f_hz"], _db(d["T"]), label="T (complementary)")
        if measured and ax in measured:
            me = measured[ax]
            good = me["good"]
            top.semilogx(me["f_hz"], _db(me["S_pred"]), "k--", lw=1, label="S predicted at the measured point")
            top.semilogx(me["f_hz"][good], _db(me["S"][good]), ".", color="tab:red", ms=3,
                         label=f"S measured (coherence > {me['coherence_min']:g})")
            top.semilogx(me["f_hz"][~good], _db(me["S"][~good]), ".", color="0.7", ms=2, label="S measured, below")
        for key, style in (("crossover_hz", ":"), ("rejection_bandwidth_hz", "-.")):
            if m.get(key):
                top.axvline(m[key], color="0.4", ls=style, lw=0.8)
        top.axhline(0, color="0.6", lw=0.5)
        top.axhline(-3.0103, color="0.6", lw=0.5, ls="--")
        gm = "n/a" if m["gain_margin_db"] is None else f"{m['gain_margin_db']:.1f} dB"
        pm = "n/a" if m["phase_margin_deg"] is None else f"{m['phase_margin_deg']:.1f}°"
        fc = "n/a" if m["crossover_hz"] is None else f"{m['crossover_hz']:.2f} Hz"
        bw = "n/a" if m["rejection_bandwidth_hz"] is None else f"{m['rejection_bandwidth_hz']:.2f} Hz"
        top.set_title(f"{ax} axis: GM {gm}, PM {pm}, crossover {fc}, −3 dB rejection {bw}", fontsize=9)
        top.set_ylabel("magnitude [dB]")
        top.set_ylim(-60, 40)
        top.grid(True, which="both", lw=0.3)
        top.legend(fontsize=7, loc="lower left")
        bot.semilogx(d["f_hz"], np.degrees(np.unwrap(np.angle(d["L"]))))
        bot.axhline(-180, color="0.6", lw=0.5)
        bot.set_ylabel("∠L [deg]")
        bot.set_xlabel("frequency [Hz]")
        bot.grid(True, which="both", lw=0.3)
    fig.suptitle(f"{report['scenario']} ({report['estimator']}-star, {report['projection']} projection): "
                 "the loop's linear model", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def search_figure(result: dict, path: str | Path) -> Path:
    """``tune.png``: σ̄_sci of every point the search ran against its gain factor, coloured by its gain
    margin, the start and the optimum marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pts = result["points"]
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    g = np.array([p["gain_factor"] for p in pts])
    r = np.array([p["ratio_factor"] for p in pts])
    s = np.array([p["sigma_sci_arcsec"] for p in pts])
    gm = np.array([p["gain_margin_db"] for p in pts])
    sc = axs[0].scatter(g, s, c=gm, cmap="viridis", s=18)
    fig.colorbar(sc, ax=axs[0], label="gain margin [dB]")
    axs[0].set_xscale("log")
    axs[0].set_xlabel("gain factor g (κp and κi times g)")
    axs[0].set_ylabel("σ̄_sci [arcsec]")
    sc2 = axs[1].scatter(g, r, c=s, cmap="magma_r", s=18)
    fig.colorbar(sc2, ax=axs[1], label="σ̄_sci [arcsec]")
    axs[1].set_xscale("log")
    axs[1].set_yscale("log")
    axs[1].set_xlabel("gain factor g")
    axs[1].set_ylabel("integral ratio factor r (κi times r)")
    for a in axs:
        a.grid(True, which="both", lw=0.3)
    st, be = result["start"], result["best"]
    axs[0].plot([st["gain_factor"]], [st["sigma_sci_arcsec"]], "s", mfc="none", mec="tab:blue", ms=10, label="start")
    axs[0].plot([be["gain_factor"]], [be["sigma_sci_arcsec"]], "*", color="tab:red", ms=12, label="tuned")
    axs[1].plot([st["gain_factor"]], [st["ratio_factor"]], "s", mfc="none", mec="tab:blue", ms=10)
    axs[1].plot([be["gain_factor"]], [be["ratio_factor"]], "*", color="tab:red", ms=12)
    axs[0].legend(fontsize=8)
    fig.suptitle(f"fgs tune {result['scenario']}: GM ≥ {result['min_gain_margin_db']:g} dB, "
                 f"PM ≥ {result['min_phase_margin_deg']:g}°", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
