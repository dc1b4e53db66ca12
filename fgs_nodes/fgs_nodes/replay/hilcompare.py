"""``fgs hil``'s comparison of the new FsmCommand with the recorded one: exact per step (lockstep), statistical
(realtime: rms, lag by cross-correlation, σ̄_sci through the plant model)."""
from __future__ import annotations

import numpy as np

from .. import bag as B


def compare(recorded: np.ndarray, new: np.ndarray, dt_s: float, tolerance_rad: float = 0.0) -> dict:
    """Per axis (tip, tilt): rms and max |new - recorded| [rad], first step/time where it exceeds the tolerance."""
    n = min(len(recorded), len(new))
    d = new[:n] - recorded[:n]
    out = {'steps_compared': n, 'steps_recorded': len(recorded), 'steps_new': len(new),
           'tolerance_rad': tolerance_rad, 'axes': {}}
    first_any = None
    for j, ax in enumerate(('tip', 'tilt')):
        a = np.abs(d[:, j])
        bad = np.flatnonzero(a > tolerance_rad)
        first = int(bad[0]) if bad.size else None
        out['axes'][ax] = {'rms_diff_rad': float(np.sqrt(np.mean(d[:, j] ** 2))) if n else 0.0,
                           'max_abs_diff_rad': float(a.max()) if n else 0.0,
                           'first_divergence_step': first,
                           'first_divergence_s': first * dt_s if first is not None else None}
        if first is not None:
            first_any = first if first_any is None else min(first_any, first)
    out['first_divergence_step'] = first_any
    out['first_divergence_s'] = first_any * dt_s if first_any is not None else None
    out['identical'] = bool(n == len(recorded) and np.array_equal(new[:n], recorded[:n]))
    return out


def _lag_stats(lags_s) -> dict:
    from ..evaluate.timing import lag_stats
    return lag_stats(lags_s)


def realtime_comparison(p, new_cmd: np.ndarray, new_fsm: np.ndarray, *, max_lag_steps: int = 50) -> dict:
    """How the realtime run's commands compare with the recorded ones (steps present in both).

    Parameters
    ----------
    p : dict
        :func:`~.hilplan.plan`'s result (recorded commands, the recorded bag, the scenario).
    new_cmd, new_fsm : ndarray, shape (K', 2)
        The new FsmCommand [tip, tilt] and FsmState angles per step [rad] (NaN where a step is missing).
    max_lag_steps : int
        Keyword only: the cross-correlation looks for the lag within ± this many steps.

    Returns
    -------
    dict
        ``axes``: ``{tip|tilt: {rms_diff_rad, recorded_rms_rad, lag_steps, lag_s, correlation}}``
        (``lag_steps`` > 0: the new commands trail the recorded ones); ``sigma_sci_arcsec``: the new
        FSM angles with the recorded attitude through the plant model; ``recorded_sigma_sci_arcsec``:
        the recorded run's, the same way; ``steps_compared``.
    """
    from ..core.metrics import sigma_sci
    from ..core.model import scenario_plant_model
    rec = p['recorded_cmd']
    n = min(len(rec), len(new_cmd))
    ok = np.all(np.isfinite(new_cmd[:n]), axis=1)
    out = {'steps_compared': int(ok.sum()), 'steps_recorded': len(rec), 'axes': {}}
    for j, ax in enumerate(('tip', 'tilt')):
        a, b = rec[:n, j][ok], new_cmd[:n, j][ok]
        d = b - a
        a0, b0 = a - a.mean(), b - b.mean()
        best, corr = 0, -np.inf
        for lag in range(-max_lag_steps, max_lag_steps + 1):
            x, y = (a0[:len(a0) - lag], b0[lag:]) if lag >= 0 else (a0[-lag:], b0[:len(b0) + lag])
            den = np.sqrt((x ** 2).sum() * (y ** 2).sum())
            c = float((x * y).sum() / den) if den > 0 else 0.0
            if c > corr:
                best, corr = lag, c
        out['axes'][ax] = {'rms_diff_rad': float(np.sqrt(np.mean(d ** 2))) if d.size else 0.0,
                           'recorded_rms_rad': float(np.sqrt(np.mean(a0 ** 2))) if a.size else 0.0,
                           'lag_steps': int(best), 'lag_s': best * p['scenario'].dt_s, 'correlation': corr}
    data = B.read_bag(p['bag'].path)
    plant = scenario_plant_model(p['scenario'])
    att = data.attitude_rad[:n]
    okf = np.all(np.isfinite(new_fsm[:n]), axis=1) & np.isfinite(att).all(axis=1)

    def sig(fsm):
        disp = plant.science_truth_mm(att[okf], fsm[okf, 0], fsm[okf, 1])
        return float(sigma_sci(disp, plant.plate_scale_arcsec_per_mm))
    out['sigma_sci_arcsec'] = sig(new_fsm[:n])
    out['recorded_sigma_sci_arcsec'] = sig(data.truth_fsm_rad[:n])
    return out
