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
        xy_px = mean / self.pix2 + z3[..., :2] * self.sigma2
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
        valid = self.clear & (xp.abs(xy_px) <= self.half).all(axis=-1)
        if self.lost_start is not None:
            lost = ((self.lost_start <= t_s) & (t_s < self.lost_end)).any(axis=-1)
            frame = due & ~(lost & self.no_frames)
            valid = valid & ~lost
        out = {"frame": frame, "valid": valid, "xy_px": xy_px, "xy_mm": xy_px * self.pix2, "seq": self.frame_seq}
        self.next_readout = xp.where(due, self.next_readout + 1.0 / f, self.next_readout)
        self.frame_seq = xp.where(frame, self.frame_seq + 1.0, self.frame_seq)
        if not self.instantaneous:
            self.sum = xp.where(due[..., None], 0.0, self.sum)
            self.n_samples = xp.where(due, 0.0, self.n_samples)
            self.exposure_start = xp.where(due, np.nan, self.exposure_start)
        return out


def unsupported(params: CameraParams) -> str | None:
    """Why the batch cannot run this camera as the scalar engine does (None: it can)."""
    if params.dropout_probability > 0.0:
        return "dropout_probability > 0 (its uniform draws interleave the normals)"
    if params.guiding.guiding_modes:
        return "guiding_modes"
    if params.flux_events:
        return "flux_events"
    return None
