"""The cameras of a batch of scenario points: every frame's schedule, draws and budget ahead of the loop, and the
guider as a masked state machine on arrays (B, C).

What :func:`fgs_nodes.core.camera.read_out` does to a frame but add the truth does not depend on the loop: the
readout times (the last plus an interval drawn from the camera's stream), the noise draws, the flux events'
budgets, star losses, the guider's SNR and flux draws. :meth:`CameraBatch.frames` makes all of them for the
whole run as one table (:class:`FrameTable`), in the scalar code's order of operations, so the loop only
adds each frame's mean truth, checks it is on the detector and runs the guider
(:meth:`CameraBatch._guide`), and each point's frames are the scalar engine's to the bit.

The random draws are each point's own named streams (``camera/<name>``, :func:`fgs_nodes.core.rng.stream`):
without dropouts a camera's stream is a sequence of standard normals (x noise, y noise, then the interval's
draws until one is above ``min_rate_hz``), and numpy's Generator gives the same normals whether drawn one at a
time or as an array, so a frame reads its draws from the stream drawn ahead at its own position in it. With
``dropout_probability > 0`` each frame's uniform dropout draw comes between its noise and its interval, so the
stream is walked frame by frame with the scalar camera's own draws (:func:`fgs_nodes.core.camera.frame_draws`),
and a frame that drops out is not valid (:attr:`FrameTable.ok`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from . import camera as cam
from .camera import CameraParams
from .rng import stream

DRAW_MARGIN = 64   # [draws] more of a stream than its frames could read


@dataclass
class FrameTable:
    """Every frame a batch's cameras read out in a run, but for the truth (which the loop adds): flat arrays of
    length F, ordered by readout step, then point, then camera.

    Attributes
    ----------
    b, c : ndarray of int64
        Point and camera of each frame.
    k_read : ndarray of int64
        The readout step (the frame's stamp is ``k_read * dt``).
    k_pub : ndarray of int64
        The step it is published at (the readout step plus the camera's latency; ``n_steps`` or more: never).
    k_open : ndarray of int64
        The first step of its exposure (the readout step with every exposure 0).
    noise_px : ndarray, shape (F, 2)
        The centroid noise (x, y) [px]: the stream's normals times the frame's sigma.
    ok : ndarray of bool
        Not dropped, not saturated and the star not lost (the frame is valid if its centroid is also on the
        detector).
    published : ndarray of bool
        A frame at all (False: lost with ``star_lost_mode: no_frames``; read out, its draws made, none sent).
    seq : ndarray of int64
        ``frame_seq`` (frames published before it).
    snr, flux_e : ndarray
        The reported SNR [-] and flux [e-] (measured with the guider's modes, else the budget's, 0 with fixed noise).
    """

    b: np.ndarray
    c: np.ndarray
    k_read: np.ndarray
    k_pub: np.ndarray
    k_open: np.ndarray
    noise_px: np.ndarray
    ok: np.ndarray
    published: np.ndarray
    seq: np.ndarray
    snr: np.ndarray
    flux_e: np.ndarray


def first_step_at(t_s: np.ndarray, dt_s: float) -> np.ndarray:
    """The first step ``k >= 0`` with ``k * dt_s >= t_s - TIME_EPS_S`` (the scalar loop's test), per element."""
    thr = t_s - cam.TIME_EPS_S
    k = np.maximum(np.ceil(thr / dt_s), 0.0)
    k = np.where(k * dt_s < thr, k + 1.0, k)
    k = np.where((k >= 1.0) & ((k - 1.0) * dt_s >= thr), k - 1.0, k)
    return k.astype(np.int64)


def _walk(z: np.ndarray, p: CameraParams, n_frames: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The stream positions of the first ``n_frames`` frames and their intervals [s] (x and y noise at ``pos`` and
    ``pos + 1``, then interval draws until one is at least ``min_rate_hz``), or None if ``z`` is too short."""
    f = p.rate_hz + p.rate_sigma_hz * z
    low = f < p.min_rate_hz
    n = min(n_frames, (len(z) - 2) // 3)
    if n == n_frames and not low[2:3 * n:3].any():     # no redraw (nearly always): three draws a frame
        pos = 3 * np.arange(n)
        return pos, 1.0 / f[pos + 2]
    pos, iv, q = [], [], 0
    for _ in range(n_frames):
        r = q + 2
        while r < len(z) and low[r]:
            r += 1
        if r >= len(z):
            return None
        pos.append(q)
        iv.append(1.0 / f[r])
        q = r + 1
    return np.array(pos, dtype=np.int64), np.array(iv)


def _steps(p: CameraParams, iv: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The scheduled readout times [s] of frames whose intervals [s] are ``iv`` (the last plus the interval, summed
    in the scalar camera's order from ``start_offset_s``) and their readout steps (one readout per step at most)."""
    nr = np.add.accumulate(np.concatenate([[p.start_offset_s], iv]))[:-1]
    kc = first_step_at(nr, dt_s)
    j = np.arange(len(kc))
    return nr, np.maximum.accumulate(kc - j) + j


def _schedule(seed: int, p: CameraParams, t_end: float, n_steps: int, dt_s: float):
    """A camera's frames in a run as the scalar camera draws them (its ``camera/<name>`` stream: x noise, y noise,
    the dropout draw when ``dropout_probability > 0``, then interval draws until one is at least ``min_rate_hz``):
    the frames' normals (n, 2) for the noise, their scheduled readout times [s], readout steps (one readout per step
    at most) and whether each drops out."""
    rng = stream(seed, f"camera/{p.name}")
    if p.dropout_probability > 0.0:   # uniform draws between the normals: the scalar camera's draws, frame by frame,
        draws, t_s = [], p.start_offset_s   # until one is read out past the run (the frames of the time left at
        while True:                         # the mean rate, and a few, at a time)
            draws += [cam.frame_draws(p, rng) for _ in range(max(int(math.ceil((t_end - t_s) * p.rate_hz)), 0) + 8)]
            nr, k = _steps(p, np.array([d[2] for d in draws]), dt_s)
            if k[-1] >= n_steps:
                break
            t_s = nr[-1]
        keep = k < n_steps
        n = int(keep.sum())   # k rises: the kept frames are the first n
        return (np.array([d[0] for d in draws[:n]]).reshape(n, 2), nr[:n], k[:n],
                np.array([d[1] for d in draws[:n]], dtype=bool))
    n_fr = max(int(math.ceil((t_end - p.start_offset_s) * (p.rate_hz + 4.0 * p.rate_sigma_hz))), 0) + 8
    z = rng.standard_normal(3 * n_fr + DRAW_MARGIN)
    while True:
        w = _walk(z, p, n_fr)
        if w is None:
            z = np.concatenate([z, rng.standard_normal(len(z))])
            continue
        pos, iv = w
        nr, k = _steps(p, iv, dt_s)
        if len(k) and k[-1] >= n_steps:
            break
        n_fr *= 2
    keep = k < n_steps
    pos, nr, k = pos[keep], nr[keep], k[keep]
    return np.stack([z[pos], z[pos + 1]], axis=-1), nr, k, np.zeros(len(k), dtype=bool)


class CameraBatch:
    """Per-(point, camera) constants of a batch, its frames (:meth:`frames`) and the guider's state.

    Parameters
    ----------
    params : sequence (length B) of sequences (length C) of CameraParams
    seeds : sequence of int, length B
    duration_s : float
    """

    def __init__(self, params: Sequence[Sequence[CameraParams]], seeds: Sequence[int], duration_s: float, xp=np):
        self.xp = xp
        self.params = params
        c0 = params[0]
        B, C = len(params), len(c0)
        self.B, self.C = B, C

        def grid(f, dtype=float):
            return xp.asarray(np.array([[f(c) for c in row] for row in params], dtype=dtype).reshape(B, C))

        self.pix = grid(lambda c: c.pixel_mm)
        self.rate = grid(lambda c: c.rate_hz)
        self.rate_sigma = grid(lambda c: c.rate_sigma_hz)
        self.min_rate = grid(lambda c: c.min_rate_hz)
        self.exposure = grid(lambda c: c.exposure_s)
        self.sigma_px = grid(lambda c: c.centroid_noise_px)
        self.half_w = grid(lambda c: 0.5 * c.detector_width_px)
        self.half_h = grid(lambda c: 0.5 * c.detector_height_px)
        self.saturated = grid(lambda c: c.saturated, bool)
        self.latency = grid(lambda c: c.latency_s)
        self.snr = grid(lambda c: c.budget.snr if c.budget is not None else 0.0)
        self.flux = grid(lambda c: c.budget.star_e if c.budget is not None else 0.0)
        self.no_frames = grid(lambda c: bool(c.star_lost_intervals_s) and c.star_lost_mode == "no_frames", bool)
        # flux events (core.camera.flux_factor): each event's budget, (B, C, E), padded with never-matching events
        n_ev = max([len(c.flux_events) // 3 for row in params for c in row] + [0])
        self.events = []
        for e in range(n_ev):
            def ev(c, j, e=e):
                if 3 * e + 2 >= len(c.flux_events):
                    return (np.inf, np.inf, 0.0, 0.0, 0.0, False)[j]
                b = c.budget_at(c.flux_events[3 * e + 2])
                return (c.flux_events[3 * e] - cam.TIME_EPS_S, c.flux_events[3 * e + 1] - cam.TIME_EPS_S,
                        b.centroid_sigma_px, b.snr, b.star_e, b.saturated)[j]
            self.events.append([grid(lambda c, j=j: ev(c, j), bool if j == 5 else float) for j in range(6)])
        g = [[c.guiding for c in row] for row in params]
        self.guiding = any(x.guiding_modes for row in g for x in row)
        if self.guiding:
            def gg(f, dtype=float):
                return xp.asarray(np.array([[f(x) for x in row] for row in g], dtype=dtype))
            self.g_on = gg(lambda x: x.guiding_modes, bool)
            self.g_frames = gg(lambda x: x.acquire_frames)
            self.g_acq_snr = gg(lambda x: x.acquire_snr_min)
            self.g_trk_snr = gg(lambda x: x.track_snr_min)
            self.g_flux = gg(lambda x: x.flux_change_max)
            self.g_gate = gg(lambda x: x.jump_gate_px)
            self.g_lost = gg(lambda x: x.lost_after_frames)
            # the guider's state (core.guiding.GuideState); mode codes 0 track, 1 acquire, 2 lost
            self.g_mode = xp.where(self.g_on, 1.0, 0.0)
            z = xp.zeros((B, C))
            self.g_n, self.g_snr_sum, self.g_flux_sum, self.g_ref, self.g_misses = z, z, z, z, z
            self.g_last = xp.zeros((B, C, 2))
            self.g_has = xp.zeros((B, C), dtype=bool)
        n_iv = max([len(c.star_lost_intervals_s) // 2 for row in params for c in row] + [0])
        self.lost_start = self.lost_end = None
        if n_iv:
            pad = [[list(c.star_lost_intervals_s[: 2 * (len(c.star_lost_intervals_s) // 2)])
                    + [np.inf] * (2 * n_iv - 2 * (len(c.star_lost_intervals_s) // 2)) for c in row] for row in params]
            iv = np.array(pad, dtype=float).reshape(B, C, n_iv, 2)
            self.lost_start = xp.asarray(iv[..., 0] - cam.TIME_EPS_S)
            self.lost_end = xp.asarray(iv[..., 1] - cam.TIME_EPS_S)
        self.seeds = list(seeds)
        self.duration_s = duration_s
        self.instantaneous = bool(np.all(np.asarray(self.exposure) == 0.0))   # every exposure 0: one sample
        self.pix2 = self.pix[..., None]
        self.half = xp.stack([self.half_w, self.half_h], axis=-1)

    def frames(self, n_steps: int, dt_s: float) -> FrameTable:
        """Every frame of the run (:class:`FrameTable`): the schedule, draws and budgets of
        :func:`fgs_nodes.core.camera.read_out` per (point, camera), which do not depend on the loop (the
        centroid's truth, its validity on the detector and the guider's mode do; the loop adds them).

        Each (point, camera) draws its own streams (``camera/<name>``, ``camera/<name>/guiding``) as the scalar
        camera does: x noise, y noise, the dropout draw when ``dropout_probability > 0``, then interval draws until
        one is at least ``min_rate_hz``; one guider draw per readout. The next readout is the last plus the interval
        (summed in the scalar code's order), read out at the first step at or after it (one readout per step),
        published at the first step at or after its stamp plus the latency. A frame that drops out is not valid.
        """
        B, C = self.B, self.C
        cols: dict[str, list] = {k: [] for k in ("b", "c", "k_read", "k_pub", "k_open", "noise_px", "ok",
                                                  "published", "seq", "snr", "flux_e")}
        host = lambda a: np.asarray(a)   # noqa: E731
        sig, snr0, flux0, clear0 = host(self.sigma_px), host(self.snr), host(self.flux), ~host(self.saturated)
        lat, expo, no_frames = host(self.latency), host(self.exposure), host(self.no_frames)
        events = [[host(e) for e in ev] for ev in self.events]
        lost_iv = (host(self.lost_start), host(self.lost_end)) if self.lost_start is not None else None
        g_on = host(self.g_on) if self.guiding else np.zeros((B, C), dtype=bool)
        t_end = (n_steps - 1) * dt_s
        schedules: dict = {}   # points of one seed, camera timing and dropouts (other geometry, mode) share one
        for bi in range(B):
            for ci in range(C):
                p = self.params[bi][ci]
                key = (self.seeds[bi], p.name, p.rate_hz, p.rate_sigma_hz, p.min_rate_hz, p.start_offset_s,
                       p.dropout_probability)
                if key not in schedules:
                    schedules[key] = _schedule(self.seeds[bi], p, t_end, n_steps, dt_s)
                z_xy, nr, k, dropped = schedules[key]
                n = len(k)
                t = k * dt_s
                s_, snr, fl, clear = (np.full(n, v) for v in (sig[bi, ci], snr0[bi, ci], flux0[bi, ci],
                                                                clear0[bi, ci]))
                for ev in reversed(events):   # the first event holding t: its budget
                    on = (ev[0][bi, ci] <= t) & (t < ev[1][bi, ci])
                    s_, snr, fl = np.where(on, ev[2][bi, ci], s_), np.where(on, ev[3][bi, ci], snr), \
                        np.where(on, ev[4][bi, ci], fl)
                    clear = np.where(on, ~ev[5][bi, ci], clear)
                lost = np.zeros(n, dtype=bool)
                if lost_iv is not None:
                    lost = ((lost_iv[0][bi, ci][None, :] <= t[:, None]) & (t[:, None] < lost_iv[1][bi, ci][None, :])
                            ).any(axis=-1)
                if g_on[bi, ci]:   # the measured SNR and flux the guider acts on (its own stream, one draw a frame)
                    gn = stream(self.seeds[bi], cam.guide_stream(p.name)).standard_normal(n)
                    snr, fl = np.where(lost, gn, snr + gn), np.where(lost, fl * gn / snr, fl * (1.0 + gn / snr))
                pub = ~(lost & no_frames[bi, ci])
                prev = np.concatenate([[-1], k[:-1]])
                if expo[bi, ci] > 0.0:
                    k_open = np.maximum(first_step_at(nr - expo[bi, ci], dt_s), prev + 1)
                else:
                    k_open = k
                k_pub = k
                if lat[bi, ci] > 0.0:
                    k_pub = np.maximum.accumulate(np.maximum(first_step_at(t + lat[bi, ci], dt_s), k))
                noise = z_xy * s_[:, None]
                for key, v in (("b", np.full(n, bi)), ("c", np.full(n, ci)), ("k_read", k), ("k_pub", k_pub),
                               ("k_open", k_open), ("noise_px", noise), ("ok", clear & ~lost & ~dropped),
                               ("published", pub),
                               ("seq", np.cumsum(pub) - pub), ("snr", snr), ("flux_e", fl)):
                    cols[key].append(v)
        out = {key: np.concatenate(v) if v else np.zeros(0) for key, v in cols.items()}
        order = np.argsort((out["k_read"] * B + out["b"]) * C + out["c"], kind="stable")   # by step, point, camera
        return FrameTable(**{key: v[order] for key, v in out.items()})

    def _guide(self, on, usable, snr, flux, xy_px):
        """:func:`fgs_nodes.core.guiding.update` of every (point, camera) where ``on`` (a frame of a camera with
        modes), as masked arrays; returns the frames' mode codes and validity, the state moved on where ``on``."""
        xp = self.xp
        mode0, n0, ref = self.g_mode, self.g_n, self.g_ref
        acq = mode0 != 0.0                       # ACQUIRE or LOST
        # ACQUIRE / LOST
        keep = (mode0 == 1.0) & (n0 > 0)
        mean = self.g_flux_sum / xp.where(keep, n0, 1.0)
        keep = keep & (mean > 0.0) & (xp.abs(flux / xp.where(keep & (mean > 0.0), mean, 1.0) - 1.0) <= self.g_flux)
        n = xp.where(keep, n0, 0.0) + 1.0
        snr_sum = xp.where(keep, self.g_snr_sum, 0.0) + snr
        flux_sum = xp.where(keep, self.g_flux_sum, 0.0) + flux
        short = n < self.g_frames
        found = ~short & (snr_sum / xp.sqrt(n) >= self.g_acq_snr)
        a_ok = acq & usable
        # TRACK
        jump = (self.g_gate > 0.0) & self.g_has & (xp.hypot(xy_px[..., 0] - self.g_last[..., 0],
                                                           xy_px[..., 1] - self.g_last[..., 1]) > self.g_gate)
        miss = (~usable | (snr < self.g_trk_snr)
                | ((ref > 0.0) & (xp.abs(flux / xp.where(ref > 0.0, ref, 1.0) - 1.0) > self.g_flux)) | jump)
        misses = self.g_misses + 1.0
        to_lost = ~acq & miss & (misses >= self.g_lost)
        # the frame's mode and validity
        new_mode = xp.where(acq, xp.where(a_ok & found, 0.0, 1.0), xp.where(to_lost, 2.0, 0.0))
        valid = xp.where(acq, a_ok & found, ~miss)
        # the next state, field by field (GuideState: a reset keeps only flux_ref_e)
        reset = (acq & ~(a_ok & short)) | to_lost          # fields back to their defaults (but the mode, flux_ref)
        tracked = (acq & a_ok & found) | (~acq & ~miss)
        upd = lambda new, old: xp.where(on, new, old)   # noqa: E731
        self.g_n = upd(xp.where(acq & a_ok & short, n, xp.where(acq | to_lost, 0.0, n0)), n0)
        self.g_snr_sum = upd(xp.where(acq & a_ok & short, snr_sum, xp.where(acq | to_lost, 0.0, self.g_snr_sum)),
                             self.g_snr_sum)
        self.g_flux_sum = upd(xp.where(acq & a_ok & short, flux_sum, xp.where(acq | to_lost, 0.0, self.g_flux_sum)),
                              self.g_flux_sum)
        self.g_ref = upd(xp.where(acq & a_ok & found, flux_sum / n, ref), ref)
        self.g_misses = upd(xp.where(acq | to_lost | ~miss, 0.0, misses), self.g_misses)
        self.g_last = xp.where(on[..., None], xp.where(tracked[..., None], xy_px,
                                                       xp.where(reset[..., None], 0.0, self.g_last)), self.g_last)
        self.g_has = upd(tracked | (~reset & ~acq & self.g_has), self.g_has)
        self.g_mode = upd(new_mode, mode0)
        return xp.where(on, new_mode, 0.0), xp.where(on, valid, usable)
