"""The cameras of a batch of scenario points: schedules, integration and readout as arrays (B, C).

The step functions of :mod:`fgs_nodes.core.camera` (:func:`~fgs_nodes.core.camera.integrate`,
:func:`~fgs_nodes.core.camera.readout_due`, :func:`~fgs_nodes.core.camera.read_out`), evaluated on
every (point, camera) pair at once and applied where a camera is due (``where``), in the scalar
code's order of operations, so each point's frames are the scalar engine's to the bit.

The random draws are each point's own named streams (``camera/<name>``, :func:`fgs_nodes.core.rng.stream`),
drawn ahead in blocks: without dropouts a camera's stream is a sequence of standard normals (x noise, y
noise, then the interval's draws until one is above ``min_rate_hz``), and numpy's Generator gives the
same normals whether drawn one at a time or as an array, so a frame reads its draws from the block at
the camera's own position in it.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from . import camera as cam
from .camera import CameraParams
from .rng import stream

BLOCK_MARGIN = 64   # [draws] a block is extended when a frame could read this close to its end


class DrawBlocks:
    """Each (point, camera) stream's standard normals, drawn ahead: ``z`` (B, C, L) and the next position.

    Parameters
    ----------
    seeds : sequence of int, length B
    names : sequence of str, length C
    first : int
        Draws per stream in the first block.
    suffix : str
        Stream name after ``camera/<name>`` (``""`` the camera's own, ``"/guiding"`` the guider's).
    """

    def __init__(self, seeds: Sequence[int], names: Sequence[str], first: int, xp=np, suffix: str = ""):
        self.xp = xp
        self.gens = [[stream(s, f"camera/{n}{suffix}") for n in names] for s in seeds]
        self.z = xp.asarray(np.stack([np.stack([g.standard_normal(first) for g in row]) for row in self.gens]))
        self.pos = xp.zeros((len(seeds), len(names)), dtype=np.int64)
        self.row = xp.reshape(xp.arange(len(seeds) * len(names)), (len(seeds), len(names)))
        self.flat = None

    def ensure(self, reach: int) -> None:
        """Extend every stream's block when some position plus ``reach`` is near its end."""
        xp = self.xp
        if int(self.pos.max()) + reach + BLOCK_MARGIN < self.z.shape[-1]:
            return
        more = max(self.z.shape[-1] // 2, reach + 2 * BLOCK_MARGIN)
        extra = np.stack([np.stack([g.standard_normal(more) for g in row]) for row in self.gens])
        self.z = xp.concatenate([self.z, xp.asarray(extra)], axis=-1)
        self.flat = None

    def at(self, offset):
        """The draw at ``pos + offset`` of every stream, (B, C)."""
        xp = self.xp
        if self.flat is None:
            self.flat = xp.reshape(self.z, (-1,))
        return xp.take(self.flat, self.row * self.z.shape[-1] + (self.pos + offset))


class CameraBatch:
    """Per-(point, camera) constants and state of a batch.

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
        frames = max(c.rate_hz + 4.0 * c.rate_sigma_hz for row in params for c in row) * duration_s
        self.draws = DrawBlocks(seeds, [c.name for c in c0], int(3.3 * frames) + 4 * BLOCK_MARGIN, xp)
        self.guide_draws = DrawBlocks(seeds, [c.name for c in c0], int(1.1 * frames) + 4 * BLOCK_MARGIN, xp,
                                      "/guiding") if self.guiding else None
        self.instantaneous = bool(np.all(np.asarray(self.exposure) == 0.0))   # every exposure 0: one sample
        self.pix2 = self.pix[..., None]
        self.sigma2 = self.sigma_px[..., None]
        self.half = xp.stack([self.half_w, self.half_h], axis=-1)
        self.clear = ~self.saturated
        # state, as core.camera.CameraState (sums (B, C, 2): x, y)
        self.next_readout = grid(lambda c: c.start_offset_s)
        self.frame_seq = xp.zeros((B, C))
        self.sum = xp.zeros((B, C, 2))
        self.n_samples = xp.zeros((B, C))
        self.exposure_start = xp.full((B, C), np.nan)

    def exposing(self, t_s: float):
        """:func:`fgs_nodes.core.camera.is_exposing` of every (point, camera), (B, C)."""
        return t_s >= self.next_readout - self.exposure - cam.TIME_EPS_S

    def due(self, t_s: float):
        """:func:`fgs_nodes.core.camera.readout_due` of every (point, camera), (B, C)."""
        return t_s >= self.next_readout - cam.TIME_EPS_S

    def integrate(self, on, t_s: float, xy_mm) -> None:
        """:func:`fgs_nodes.core.camera.integrate` where ``on`` (B, C); ``xy_mm`` (B, C, 2) the truth."""
        xp = self.xp
        self.exposure_start = xp.where(on & (self.n_samples == 0), t_s, self.exposure_start)
        self.sum = xp.where(on[..., None], self.sum + xy_mm, self.sum)
        self.n_samples = xp.where(on, self.n_samples + 1.0, self.n_samples)

    def read_out(self, due, t_s: float, xy_mm=None) -> dict:
        """:func:`fgs_nodes.core.camera.read_out` of every (point, camera) where ``due`` (B, C), which must hold
        an integrated sample; the state moves on there. With every exposure 0 (:attr:`instantaneous`) the one
        sample is ``xy_mm`` (B, C, 2) and nothing is integrated (``0.0 + x`` and ``x / 1`` are ``x``).
        Returns the frames' fields (meaningful where ``frame``): ``frame`` (B, C) (a frame is published: due and
        not a ``no_frames`` loss), ``valid`` (B, C), ``xy_px`` and ``xy_mm`` (B, C, 2), ``seq`` (B, C)."""
        xp = self.xp
        d = self.draws
        d.ensure(16)
        base = d.row * d.z.shape[-1] + d.pos
        if d.flat is None:
            d.flat = xp.reshape(d.z, (-1,))
        z3 = xp.take(d.flat, base[..., None] + xp.asarray([0, 1, 2]))          # (B, C, 3): x, y noise; interval
        if self.instantaneous:
            mean = xy_mm
        else:
            mean = self.sum / xp.where(due, self.n_samples, 1.0)[..., None]
        sigma, snr, star_e, clear = self.sigma_px, self.snr, self.flux, self.clear
        for ev in reversed(self.events):   # the first event holding t_s: its budget
            on = (ev[0] <= t_s) & (t_s < ev[1])
            sigma, snr, star_e = xp.where(on, ev[2], sigma), xp.where(on, ev[3], snr), xp.where(on, ev[4], star_e)
            clear = xp.where(on, ~ev[5], clear)
        xy_px = mean / self.pix2 + z3[..., :2] * sigma[..., None]
        f = self.rate + self.rate_sigma * z3[..., 2]
        low = due & (f < self.min_rate)
        off = 2
        if bool(low.any()):   # redrawn below min_rate_hz (rare)
            off = xp.full(due.shape, 2, dtype=np.int64)
            while bool(low.any()):
                off = xp.where(low, off + 1, off)
                d.ensure(int(off.max()) + 1)
                f = xp.where(low, self.rate + self.rate_sigma * d.at(off), f)
                low = due & (f < self.min_rate)
        d.pos = xp.where(due, d.pos + (off + 1), d.pos)
        frame = due
        valid = clear & (xp.abs(xy_px) <= self.half).all(axis=-1)
        lost = None
        if self.lost_start is not None:
            lost = ((self.lost_start <= t_s) & (t_s < self.lost_end)).any(axis=-1)
            frame = due & ~(lost & self.no_frames)
            valid = valid & ~lost
        mode = xp.zeros(due.shape)
        if self.guiding:   # the measured SNR and flux (the guider's stream), then core.guiding.update
            gd = self.guide_draws
            gd.ensure(4)
            n = gd.at(0)
            gd.pos = xp.where(due, gd.pos + 1, gd.pos)
            m_snr, m_flux = snr + n, star_e * (1.0 + n / snr)
            if lost is not None:
                m_snr, m_flux = xp.where(lost, n, m_snr), xp.where(lost, star_e * n / snr, m_flux)
            snr, star_e = xp.where(self.g_on, m_snr, snr), xp.where(self.g_on, m_flux, star_e)
            mode, valid = self._guide(frame & self.g_on, valid, snr, star_e, xy_px)
        out = {"frame": frame, "valid": valid, "xy_px": xy_px, "xy_mm": xy_px * self.pix2, "seq": self.frame_seq,
               "mode": mode, "snr": snr, "flux_e": star_e}
        self.next_readout = xp.where(due, self.next_readout + 1.0 / f, self.next_readout)
        self.frame_seq = xp.where(frame, self.frame_seq + 1.0, self.frame_seq)
        if not self.instantaneous:
            self.sum = xp.where(due[..., None], 0.0, self.sum)
            self.n_samples = xp.where(due, 0.0, self.n_samples)
            self.exposure_start = xp.where(due, np.nan, self.exposure_start)
        return out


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


def unsupported(params: CameraParams) -> str | None:
    """Why the batch cannot run this camera as the scalar engine does (None: it can)."""
    if params.dropout_probability > 0.0:
        return "dropout_probability > 0 (its uniform draws interleave the normals)"
    return None
