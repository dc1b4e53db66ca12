"""Statistics on the fly for a batch of runs: the metrics of :func:`fgs_nodes.core.metrics.compute_metrics`
from running sums over blocks of steps, not from the trajectories.

Means and spreads combine block by block (Chan et al.'s pairwise update of count, mean and sum of squared
deviations), so their rounding stays that of a two-pass standard deviation; min and max are exact. The
rotation centre keeps its three sums (Σω², Σω T_x, Σω T_y). Only the frame stamps are kept whole (the
frame-interval statistics are the scalar code's on them).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .metrics import RunInfo


class Moments:
    """Count, mean and sum of squared deviations over time of a (T, B, ...) series, with a (T, B) weight 0/1."""

    def __init__(self, xp=np):
        self.xp = xp
        self.n = self.mean = self.m2 = None

    def add(self, x, keep, all_kept: bool = False, axis: int = 0) -> None:
        """A block: ``x`` with time along ``axis`` (0: (T, B, ...)), ``keep`` broadcastable to it (0: (T, B)),
        ``all_kept`` when every step is kept."""
        xp = self.xp
        if all_kept:
            n = xp.full(x.shape[:axis] + x.shape[axis + 1:], float(x.shape[axis]))
            mean = x.sum(axis=axis) / n
            dev = x - xp.expand_dims(mean, axis)
            m2 = (dev * dev).sum(axis=axis)
        else:
            w = (xp.reshape(keep, keep.shape + (1,) * (x.ndim - 2)) if axis == 0 else keep).astype(float)
            n = xp.broadcast_to(w, x.shape).sum(axis=axis)
            safe = xp.where(n > 0, n, 1.0)
            mean = (w * x).sum(axis=axis) / safe
            m2 = (w * (x - xp.expand_dims(mean, axis)) ** 2).sum(axis=axis)
        if self.n is None:
            self.n, self.mean, self.m2 = n, mean, m2
            return
        tot = self.n + n
        safe_tot = xp.where(tot > 0, tot, 1.0)
        delta = mean - self.mean
        self.mean = self.mean + delta * (n / safe_tot)
        self.m2 = self.m2 + m2 + delta * delta * (self.n * n / safe_tot)
        self.n = tot

    def std(self):
        return self.xp.sqrt(self.m2 / self.xp.where(self.n > 0, self.n, 1.0))


class RunStats:
    """What the metrics need of ``B`` runs, accumulated block by block.

    Parameters
    ----------
    infos : sequence of RunInfo, length B
    science_mm : array, shape (B, S, 2)
        [mm] nominal science-star positions.
    """

    def __init__(self, infos: Sequence[RunInfo], science_mm, xp=np):
        self.xp = xp
        self.infos = infos
        self.settle = xp.asarray([i.settle_s - 1e-12 for i in infos])
        self.cam, self.sci, self.cmd = Moments(xp), Moments(xp), Moments(xp)
        self.cmd_sq = self.cmd_min = self.cmd_max = None
        p = xp.asarray(science_mm)
        pm = p - p.mean(axis=1, keepdims=True)
        self.perp = xp.stack([-pm[..., 1], pm[..., 0]], axis=-1)                 # (B, S, 2)
        self.perp2 = (self.perp * self.perp).sum(axis=(1, 2))                   # (B,)
        self.pbar = xp.stack([-p[..., 1].mean(axis=1), p[..., 0].mean(axis=1)], axis=-1)   # (B, 2)
        self.perp_f = xp.transpose(self.perp, (2, 1, 0))[:, None]                # (2, 1, S, B)
        self.pbar_f = xp.transpose(self.pbar)[:, None]                           # (2, 1, B)
        self.w2 = self.wtx = self.wty = 0.0

    def add(self, t_s, camera_mm, science_mm, command_rad) -> None:
        """One block: ``t_s`` (T,) [s], ``camera_mm`` (T, B, C, 2), ``science_mm`` (T, B, S, 2) [mm],
        ``command_rad`` (T, B, 2) [rad]."""
        self.add_steps(t_s, camera_mm, command_rad)
        self.add_field(t_s, self.xp.transpose(science_mm, (3, 0, 2, 1)))

    def add_steps(self, t_s, camera_mm, command_rad) -> None:
        """The cameras and the FSM command of a block: ``t_s`` (T,) [s], ``camera_mm`` (T, B, C, 2) [mm],
        ``command_rad`` (T, B, 2) [rad]."""
        xp = self.xp
        keep = xp.asarray(t_s)[:, None] >= self.settle[None, :]                 # (T, B)
        every = bool(keep.all())
        self.cam.add(camera_mm, keep, every)
        v = command_rad * 1e6
        self.cmd.add(v, keep, every)
        if every:
            sq, lo, hi = (v * v).sum(axis=0), v.min(axis=0), v.max(axis=0)
        else:
            k = keep[..., None]
            sq = xp.where(k, v * v, 0.0).sum(axis=0)
            lo = xp.where(k, v, np.inf).min(axis=0)
            hi = xp.where(k, v, -np.inf).max(axis=0)
        if self.cmd_sq is None:
            self.cmd_sq, self.cmd_min, self.cmd_max = sq, lo, hi
        else:
            self.cmd_sq, self.cmd_min, self.cmd_max = (self.cmd_sq + sq, xp.minimum(self.cmd_min, lo),
                                                       xp.maximum(self.cmd_max, hi))

    def add_field(self, t_s, science_mm) -> None:
        """The science stars of a block: ``t_s`` (T,) [s], ``science_mm`` (2, T, S, B) [mm] (x and y, step, star,
        point: :meth:`fgs_nodes.core.raytrace.FieldTrace.field_mm`'s layout)."""
        xp = self.xp
        d = science_mm
        keep = xp.asarray(t_s)[:, None] >= self.settle[None, :]                 # (T, B)
        every = bool(keep.all())
        self.sci.add(d, keep[None, :, None, :], every, axis=1)
        # ω from the rotational part (core.metrics.rotation_centre_mm); the positions are centred (Σ perp = 0), so
        # the displacements need not be: Σ (d - d̄)·perp = Σ d·perp up to rounding
        omega = (d * self.perp_f).sum(axis=(0, 2)) / self.perp2                 # (T, B)
        trans = d.mean(axis=2) - omega * self.pbar_f                            # (2, T, B)
        if not every:
            omega = xp.where(keep, omega, 0.0)
        self.w2 = self.w2 + (omega * omega).sum(axis=0)
        self.wtx = self.wtx + (omega * trans[0]).sum(axis=0)
        self.wty = self.wty + (omega * trans[1]).sum(axis=0)

    def metrics(self, b: int, plate_scale_arcsec_per_mm: float, frame_stamps: Mapping[str, np.ndarray]) -> dict:
        """Point ``b``'s metrics table, the layout of :func:`fgs_nodes.core.metrics.compute_metrics`."""
        run = self.infos[b]
        k = plate_scale_arcsec_per_mm
        cam_rms = np.asarray(self.cam.std()[b])
        fsc, rsc = {}, {}
        for i, name in enumerate(run.cameras):
            if run.roles.get(name) == "roll_sensor":
                px = float(cam_rms[i, 0] / (run.pixel_um[name] * 1e-3))
                rsc[name] = {"x_px": px, "roll_arcsec": px * run.rsc_arcsec_per_px}
                continue
            r = cam_rms[i] * k
            fsc[name] = {"x_arcsec": float(r[0]), "y_arcsec": float(r[1]), "total_arcsec": float(np.hypot(*r))}
        s = np.asarray(self.sci.std()[:, :, b]).T * k                          # (S, 2)
        n = float(np.asarray(self.cmd.n)[b][0])
        std, sq = np.asarray(self.cmd.std()[b]), np.asarray(self.cmd_sq[b])
        lo, hi = np.asarray(self.cmd_min[b]), np.asarray(self.cmd_max[b])
        fsm = {name: {"rms_urad": float(np.sqrt(sq[i] / n)), "std_urad": float(std[i]), "min_urad": float(lo[i]),
                      "max_urad": float(hi[i]), "range_urad": float(hi[i] - lo[i])}
               for i, name in enumerate(("tip", "tilt"))}
        w = float(np.asarray(self.w2)[b])
        centre = None if w == 0 else [-float(np.asarray(self.wty)[b]) / w, float(np.asarray(self.wtx)[b]) / w]
        rates = {}
        for name, stamps in frame_stamps.items():
            iv = np.diff(stamps)
            rates[name] = {"frames": int(len(stamps)),
                           "mean_rate_hz": float(1.0 / iv.mean()) if len(iv) else None,
                           "interval_mean_s": float(iv.mean()) if len(iv) else None,
                           "interval_std_s": float(iv.std()) if len(iv) else None}
        return {"scenario": run.name, "geometry": run.geometry, "estimator": run.estimator_mode,
                "projection": run.projection, "seed": run.seed, "duration_s": run.duration_s,
                "sigma_sci_arcsec": float(np.mean(np.hypot(s[:, 0], s[:, 1]))), "science_rms_arcsec": s.tolist(),
                "fsc_rms": fsc, "rsc_rms": rsc, "fsm_command": fsm, "rotation_centre_mm": centre,
                "camera_rates": rates}
