"""The preset ``roll-actuator-bandwidth``: σ̄_sci against the roll actuator's bandwidth, for both architectures."""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

from ..core.scenario import load_scenario
from .plan import Point, plan
from .spec import Axis, SweepError

ROLL_SCENARIOS = ("gigabit_derotator.yaml", "gigabit_roll_feedback.yaml")
"""The two architectures: a science-camera derotator and fine feedback to the gondola's roll stage."""
ROLL_BANDWIDTHS_HZ = (0.1, 100.0)
"""[Hz] the bandwidth range of the curve, log-spaced (our choice: a slow coarse stage to a fast derotator)."""
ROLL_AXES = ("roll_actuator.bandwidth_hz", "roll_actuator.architecture")
"""The swept values a row is summarised by."""
REQUIREMENT_ARCSEC = 0.020
"""[arcsec] GigaBIT's image-stability requirement (1 sigma over 300 s), the line the curve is read against."""


def roll_actuator_bandwidth(*, n: int = 8, seeds: Iterable[int] | None = None, modes: Iterable[str] = ("rigid",),
                            duration_s: float | None = None, scenarios_dir: Path | None = None) -> list[Point]:
    """Points for each architecture (:data:`ROLL_SCENARIOS`) at ``n`` bandwidths log-spaced over
    :data:`ROLL_BANDWIDTHS_HZ`; everything else is the scenario's (each its own roll gains).

    Raises
    ------
    SweepError
        Fewer than 2 points, or a point the scenario loader refuses (``kalman`` with the roll stage).
    """
    from ..study import SCENARIOS
    if n < 2:
        raise SweepError(f"--points {n}: the roll-actuator bandwidth curve needs at least 2 bandwidths")
    lo, hi = ROLL_BANDWIDTHS_HZ
    bws = tuple(round(lo * (hi / lo) ** (i / (n - 1)), 6) for i in range(n))
    out: list[Point] = []
    for name in ROLL_SCENARIOS:
        sc = load_scenario((scenarios_dir or SCENARIOS) / name)
        arch = sc.nodes["roll_actuator"]["architecture"]
        axes = [Axis(ROLL_AXES[0], bws), Axis(ROLL_AXES[1], (arch,) * n)]
        out += plan(sc, axes, seeds=seeds, modes=modes, duration_s=duration_s, zip_axes=True)
    return out


def roll_table(rows: list[dict], *, requirement_arcsec: float = REQUIREMENT_ARCSEC) -> list[dict]:
    """Per architecture and mode: each bandwidth's σ̄_sci (seed mean, min, max) [arcsec], the actuator's largest
    travel [rad] and rate [rad/s] over the seeds, the translation-only σ̄_sci (mean) [arcsec], and
    ``smallest_bandwidth_hz``: the smallest bandwidth whose every seed meets ``requirement_arcsec`` (None: none does)."""
    import numpy as np
    groups: dict = {}
    for r in rows:
        p = r["params"]
        key = (p[ROLL_AXES[1]], r["mode"])
        groups.setdefault(key, {}).setdefault(p[ROLL_AXES[0]], []).append(r)
    out = []
    for (arch, mode), by_bw in sorted(groups.items()):
        pts = []
        for bw in sorted(by_bw):
            rs = by_bw[bw]
            s = np.array([r["sigma_sci_arcsec"] for r in rs])
            ra = [r.get("roll_actuator", {}) for r in rs]
            pts.append({"bandwidth_hz": bw, "seeds": sorted(r["seed"] for r in rs),
                        "sigma_sci_arcsec": {"mean": float(s.mean()), "min": float(s.min()), "max": float(s.max())},
                        "travel_rad": max((a.get("travel_rad", float("nan")) for a in ra), default=float("nan")),
                        "rate_max_rad_per_s": max((a.get("rate_max_rad_per_s", float("nan")) for a in ra),
                                                  default=float("nan")),
                        "sigma_sci_translation_only_arcsec": float(np.mean(
                            [a.get("sigma_sci_translation_only_arcsec", float("nan")) for a in ra]))})
        meets = [p for p in pts if p["sigma_sci_arcsec"]["max"] <= requirement_arcsec]
        out.append({"architecture": arch, "mode": mode, "requirement_arcsec": requirement_arcsec, "points": pts,
                    "smallest_bandwidth_hz": meets[0]["bandwidth_hz"] if meets else None})
    return out


def write_roll(rows: list[dict], out: str | Path, *, requirement_arcsec: float = REQUIREMENT_ARCSEC) -> dict[str, Path]:
    """``roll.json`` (:func:`roll_table`) and ``roll.png`` in ``out``: σ̄_sci against the bandwidth (log axis), one
    curve per architecture and mode (band: min to max over the seeds), its translation-only part dashed, and the
    requirement's line."""
    import json

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out)
    table = roll_table(rows, requirement_arcsec=requirement_arcsec)
    (out / "roll.json").write_text(json.dumps({"curves": table}, indent=1) + "\n")
    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    for i, c in enumerate(table):
        col = plt.cm.tab10(i)
        bw = [p["bandwidth_hz"] for p in c["points"]]
        ax.plot(bw, [p["sigma_sci_arcsec"]["mean"] for p in c["points"]], "-o", color=col, ms=3,
                label=f"{c['architecture']}, {c['mode']}")
        ax.fill_between(bw, [p["sigma_sci_arcsec"]["min"] for p in c["points"]],
                        [p["sigma_sci_arcsec"]["max"] for p in c["points"]], color=col, alpha=0.2)
        ax.plot(bw, [p["sigma_sci_translation_only_arcsec"] for p in c["points"]], "--", color=col, lw=0.8,
                label=f"{c['architecture']}: translation only")
    ax.axhline(requirement_arcsec, color="red", lw=1.0, label=f'requirement {requirement_arcsec:g}"')
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("roll actuator bandwidth [Hz]")
    ax.set_ylabel("σ̄_sci [arcsec]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "roll.png", dpi=120)
    plt.close(fig)
    return {"roll table": out / "roll.json", "roll figure": out / "roll.png"}
