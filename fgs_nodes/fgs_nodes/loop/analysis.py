"""Margins, crossover and rejection bandwidth of a :class:`~.model.LoopModel`, and ``loop.json``.

Every figure comes from the exact frequency response on the unit circle (``LoopModel.response``): a
dense logarithmic grid from ``F_MIN_HZ`` to just below the Nyquist frequency, each crossing then
refined by root finding (``scipy.optimize.brentq``) on the response itself.
"""
from __future__ import annotations

import math

import numpy as np

from .model import AXES, SIGN, LoopModel

F_MIN_HZ = 1e-3        # [Hz] low end of the frequency grid
N_GRID = 6000          # points of the grid


def grid_hz(model: LoopModel, n: int = N_GRID) -> np.ndarray:
    """The analysis grid [Hz]: ``F_MIN_HZ`` to 0.999 of the Nyquist frequency, logarithmic."""
    return np.geomspace(F_MIN_HZ, 0.999 * 0.5 / model.dt_s, n)


def _refine(fun, lo: float, hi: float) -> float:
    from scipy.optimize import brentq
    try:
        return float(brentq(fun, lo, hi, xtol=1e-12, rtol=1e-12))
    except ValueError:
        return 0.5 * (lo + hi)


def margins(model: LoopModel, axis: str) -> dict:
    """The stability margins of one axis.

    Returns
    -------
    dict
        ``gain_margin_db`` (the smallest over the phase crossovers of −20 log10 |L|; None when the phase
        never reaches −180°), ``phase_crossover_hz``, ``phase_margin_deg`` (the smallest over the gain
        crossovers of 180° + ∠L, the phase unwrapped from the low end), ``crossover_hz`` (the gain
        crossover it is at), ``rejection_bandwidth_hz`` (the lowest frequency where |S| rises through
        −3 dB), ``peak_sensitivity_db`` and its frequency, ``stable`` (every closed-loop pole inside the
        unit circle) and ``max_pole_radius``.
    """
    f = grid_hz(model)
    r = model.response(axis, f)
    L, S = r["L"], r["S"]
    mag = np.abs(L)
    ph = np.unwrap(np.angle(L))

    def L_at(x):
        return model.response(axis, np.array([x]))["L"][0]

    def phase_at(x, i):          # continuous from the grid point i
        return ph[i] + float(np.angle(L_at(x) / L[i]))

    out = {"axis": axis}
    # gain crossovers
    lm = np.log(mag)
    pm_best, fc_best = None, None
    for i in np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]:
        fc = _refine(lambda x: math.log(abs(L_at(x))), f[i], f[i + 1])
        pm = 180.0 + math.degrees(phase_at(fc, i))
        if pm_best is None or pm < pm_best:
            pm_best, fc_best = pm, fc
    out["phase_margin_deg"] = pm_best
    out["crossover_hz"] = fc_best
    # phase crossovers: ∠L = −180° − k 360°
    u = (ph + math.pi) / (2 * math.pi)
    gm_best, fp_best = None, None
    for i in np.nonzero(np.floor(u[:-1]) != np.floor(u[1:]))[0]:
        target = math.floor(max(u[i], u[i + 1])) * 2 * math.pi - math.pi
        fp = _refine(lambda x: phase_at(x, i) - target, f[i], f[i + 1])
        gm = -20.0 * math.log10(abs(L_at(fp)))
        if gm_best is None or gm < gm_best:
            gm_best, fp_best = gm, fp
    out["gain_margin_db"] = gm_best
    out["phase_crossover_hz"] = fp_best
    # -3 dB rejection bandwidth
    sm = 20 * np.log10(np.abs(S)) + 3.0103
    up = np.nonzero((sm[:-1] < 0) & (sm[1:] >= 0))[0]
    out["rejection_bandwidth_hz"] = _refine(
        lambda x: 20 * math.log10(abs(model.response(axis, np.array([x]))["S"][0])) + 3.0103,
        f[up[0]], f[up[0] + 1]) if len(up) else None
    j = int(np.argmax(np.abs(S)))
    out["peak_sensitivity_db"] = float(20 * np.log10(np.abs(S[j])))
    out["peak_sensitivity_hz"] = float(f[j])
    poles = model.closed_loop_poles(axis)
    out["max_pole_radius"] = float(np.max(np.abs(poles)))
    out["stable"] = bool(out["max_pole_radius"] < 1.0)
    return out


SAMPLED_STEPS = 12000                              # steps of the schedule the sampled-data margin is taken over
SAMPLED_FACTORS = np.geomspace(0.05, 50.0, 121)     # loop-gain factors it tries


def sampled_gain_margin(model: LoopModel, axis: str, factors=SAMPLED_FACTORS, n_steps: int = SAMPLED_STEPS):
    """The gain margin of the loop as it is sampled: the factor on the loop gain at which the linear,
    time-varying loop over the simulated frame schedule (``model.timing.steps``: each frame's own exposure,
    latency, hold until the next jittered frame and the multi-star weights at every step) grows, in dB.

    The LTI model averages the hold over the frames; the loop itself sees each frame's full value, held,
    so its stability is that of the sampled-data loop (a correction per frame), which the average misses.
    Every factor is run at once: the PI, the FSM and the history of the applied angle as arrays over the
    factors, renormalised every 50 steps; the growth rate per step is the mean log growth over the second
    half, and the margin is where it crosses zero (interpolated in log factor).

    Returns
    -------
    float or None
        [dB] ``20 log10`` of the factor (None: stable at every factor tried; ``-inf`` is never returned:
        a loop unstable at the smallest factor gives ``20 log10`` of it or less, interpolated).
    """
    a = model.axes[axis]
    steps = model.timing.steps[:n_steps]
    K = len(steps)
    g = np.asarray(factors, float)
    dt = model.dt_s
    al = 1.0 - math.exp(-dt / model.tau_s)
    sgn = SIGN[axis]
    B = a.plant_mm_per_rad
    lag = max((hi for row in steps for (_, _, _, hi) in row), default=0) + 1
    hist = np.zeros((K + 1, len(g)))
    u = np.ones(len(g))
    integ = np.zeros(len(g))
    kp, ki = a.kp_rad_per_mm * g, a.ki_rad_per_mm_s * g
    logs = np.zeros(len(g))
    half = K // 2
    for k in range(K):
        hist[k] = u
        c = 0.0
        for i, wn, lo, hi in steps[k]:
            c = c + (wn * B[i]) * hist[max(k - hi, 0):k - lo + 1].sum(axis=0)
        integ = integ + c * dt
        u = u + al * (sgn * (kp * c + ki * integ) - u)
        if k % 50 == 49:
            j0 = max(k - lag, 0)
            nrm = np.maximum(np.abs(hist[j0:k + 1]).max(axis=0), np.abs(u)) + 1e-300
            hist[j0:k + 1] /= nrm
            u, integ = u / nrm, integ / nrm
            if k >= half:
                logs += np.log(nrm)
    rate = logs / max(K - half, 1)
    up = np.nonzero(rate > 0)[0]
    if not len(up):
        return None
    j = up[0]
    if j == 0:
        return float(20 * math.log10(g[0]))
    x0, x1 = math.log(g[j - 1]), math.log(g[j])
    x = x0 + (x1 - x0) * (0 - rate[j - 1]) / (rate[j] - rate[j - 1])
    return float(20 * math.log10(math.exp(x)))


def report(model: LoopModel) -> dict:
    """``loop.json``: the scenario, the model's parts (plant gains, the cameras' kernels summarised, PI,
    FSM) and each axis's margins (:func:`margins`)."""
    sc = model.scenario
    est = sc.nodes["estimator"]
    out = {"scenario": sc.name, "estimator": est["mode"], "dt_s": model.dt_s, "fsm_tau_s": model.tau_s,
           "projection": sc.nodes["optics_plant"]["projection"],
           "cameras": [{"name": k.name, "weight": k.weight, "mean_age_s": k.mean_age_s,
                        "mean_delay_s": k.mean_delay_s, "frame_interval_s": k.frame_interval_s,
                        "exposure_samples": k.exposure_samples, "latency_steps": k.latency_steps,
                        "taps": len(k.taps)} for k in model.kernels],
           "axes": {}}
    w = np.array([k.weight for k in model.kernels])
    for ax in AXES:
        a = model.axes[ax]
        m = margins(model, ax)
        m["gain_margin_sampled_db"] = sampled_gain_margin(model, ax)
        m.update({"kp_rad_per_mm": a.kp_rad_per_mm, "ki_rad_per_mm_s": a.ki_rad_per_mm_s,
                  "plant_mm_per_rad": list(a.plant_mm_per_rad),
                  "loop_gain_proportional": float(-SIGN[ax] * a.kp_rad_per_mm * np.dot(w, a.plant_mm_per_rad)),
                  "loop_gain_integral_per_s": float(-SIGN[ax] * a.ki_rad_per_mm_s * np.dot(w, a.plant_mm_per_rad)),
                  "effective_delay_s": float(sum(k.weight * k.mean_delay_s for k in model.kernels if k.weight > 0)
                                             / w.sum())})
        out["axes"][ax] = m
    ok = [out["axes"][ax] for ax in AXES]
    out["gain_margin_db"] = min((m["gain_margin_db"] for m in ok if m["gain_margin_db"] is not None), default=None)
    out["gain_margin_sampled_db"] = min((m["gain_margin_sampled_db"] for m in ok
                                         if m["gain_margin_sampled_db"] is not None), default=None)
    out["phase_margin_deg"] = min((m["phase_margin_deg"] for m in ok if m["phase_margin_deg"] is not None),
                                  default=None)
    out["stable"] = all(m["stable"] for m in ok)
    return out


def bode_data(model: LoopModel, n: int = 800) -> dict:
    """``{axis: {"f_hz", "L", "S", "T"}}`` on a grid of ``n`` points (for the figure)."""
    f = grid_hz(model, n)
    return {ax: {"f_hz": f, **{k: v for k, v in model.response(ax, f).items() if k in ("L", "S", "T")}}
            for ax in AXES}

