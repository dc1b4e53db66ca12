"""Optics plant: rigid-body disturbance of the ray bundle, reflection off the
fast steering mirror (FSM) and intersection with the focal plane (spec §3).

Frames
------
Body frame (``gondola``), millimetres, origin at the FSM centre ``p_0``:
+z along the incoming boresight chief ray, +x normal to the plane of incidence
of the fold, +y completing the right-handed frame. With the nominal 45° fold the
reflected chief ray travels along +y to the focal plane at distance ``d``.

Focal-plane frame (``focal_plane``), millimetres, origin at the boresight image:
``e_x`` = body +x (out of the plane of incidence), normal ``n_fp`` along the
reflected chief ray (pointing from the FSM to the detectors), ``e_y = n_fp × e_x``
(in the plane of incidence). Tip θ moves the image along y (in-plane), tilt φ
along x (out-of-plane).

Mirror frame: the undeflected normal is ``x_m``; the FSM normal is
``n_m(θ, φ) = [cosθ cosφ, cosθ sinφ, −sinθ cosφ]`` and the body-frame normal
is ``n_b = C_bm(α, β) n_m``. ``C_bm(α, β) = R_x(α) R_y(β) C_ref`` where
``C_ref`` maps ``x_m → −z_b`` (facing the beam), ``y_m → +x_b``, ``z_m → −y_b``.
With α = 45°, β = 0 this is the 45° fold.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

import math

from .params import PROJECTIONS, check_fields, resolve, schema_fields
from .rotations import expm_so3, rot_x, rot_y

_C_REF = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class OpticsParams:
    """Frozen parameters of the optics plant.

    Attributes
    ----------
    fsm_to_focal_plane_mm : float
        Distance ``d`` from the FSM centre to the focal plane along the chief ray [mm].
    fold_alpha_deg, mount_beta_deg : float
        FSM mounting angles α (about body x) and β (about body y) [deg].
    empirical_gain : float
        Empirical FSC gain [-] multiplying every simulated focal-plane displacement.
    projection : {"exact", "uniform"}
        ``exact``: the FSM enters the full ray trace (field-dependent projection).
        ``uniform``: the disturbance is ray-traced with the FSM at rest and the FSM
        adds the same translation (the boresight Jacobian) at every field point.
    boresight_ref_mm : tuple of 3 float
        Boresight reference point ``p_b`` about which the bundle rotates, body frame [mm].
    input_ray_length_mm : float
        Distance upstream of the FSM at which nominal input rays start [mm]; it
        matters only when ``p_b`` is off the FSM centre.
    """

    fsm_to_focal_plane_mm: float
    fold_alpha_deg: float
    mount_beta_deg: float
    empirical_gain: float
    projection: str
    boresight_ref_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    input_ray_length_mm: float = 1000.0

    def __post_init__(self) -> None:
        check_fields(self, "optics_plant")  # ranges and choices from the schema

    @classmethod
    def from_params(cls, p: dict) -> "OpticsParams":
        """From an ``optics_plant`` block (missing keys take the schema's defaults)."""
        return cls(**resolve("optics_plant", p, keys=schema_fields(cls, "optics_plant")))


def mirror_normal_m(tip_rad, tilt_rad) -> NDArray[np.float64]:
    """FSM normal in the mirror frame, ``n_m(θ, φ)`` (spec §3), shape (3, ...) for angles of shape (...)."""
    ct, st = np.cos(tip_rad), np.sin(tip_rad)
    cp, sp = np.cos(tilt_rad), np.sin(tilt_rad)
    return np.array([ct * cp, ct * sp, -st * cp])


def mount_matrix(alpha_rad: float, beta_rad: float) -> NDArray[np.float64]:
    """``C_bm(α, β)``: mirror frame to body frame, shape (3, 3)."""
    return rot_x(alpha_rad) @ rot_y(beta_rad) @ _C_REF


def reflect(r: NDArray[np.float64], n: NDArray[np.float64]) -> NDArray[np.float64]:
    """Reflect directions ``r`` (..., 3) off a plane of unit normal ``n`` (3,)."""
    return r - 2.0 * (r @ n)[..., None] * n


def intersect_plane(p: NDArray[np.float64], r: NDArray[np.float64],
                    p_plane: NDArray[np.float64], n: NDArray[np.float64]) -> NDArray[np.float64]:
    """Intersection of rays ``p + s r`` (..., 3) with the plane through ``p_plane`` of normal ``n``."""
    s = ((p_plane - p) @ n) / (r @ n)
    return p + s[..., None] * r


class OpticsPlant:
    """Ray trace from disturbed input rays through the FSM to the focal plane.

    Parameters
    ----------
    params : OpticsParams
    points_mm : array_like, shape (N, 2)
        Nominal focal-plane positions of the traced stars (guide stars at the
        camera centres, science stars), focal-plane frame [mm].

    Notes
    -----
    Nominal rays are built by tracing backward from each focal-plane point
    through the FSM centre (every chief ray passes through the FSM centre).
    """

    def __init__(self, params: OpticsParams, points_mm: ArrayLike) -> None:
        self.params = params
        pts = np.atleast_2d(np.asarray(points_mm, dtype=float))
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points_mm must have shape (N, 2), got {pts.shape}")
        self.points_mm = pts
        d = params.fsm_to_focal_plane_mm
        self._c_bm = mount_matrix(np.radians(params.fold_alpha_deg), np.radians(params.mount_beta_deg))
        self._p0 = np.zeros(3)
        self._pb = np.asarray(params.boresight_ref_mm, dtype=float)
        n0 = self._c_bm @ mirror_normal_m(0.0, 0.0)
        self._n_fp = reflect(np.array([0.0, 0.0, 1.0]), n0)
        self._p_fp = self._p0 + d * self._n_fp
        e_x = np.array([1.0, 0.0, 0.0])
        e_x = e_x - (e_x @ self._n_fp) * self._n_fp
        e_x /= np.linalg.norm(e_x)
        self._axes = np.stack([e_x, np.cross(self._n_fp, e_x)])  # (2, 3) rows e_x, e_y
        self._r_in0, self._p_in0 = self._input_rays(pts)
        self._p_in0_rel = self._p_in0 - self._pb
        self._nominal = self._trace_raw(np.zeros(3), 0.0, 0.0)
        self.boresight_jacobian_mm_per_rad = self._jacobian_raw(np.zeros((1, 2)))[0] * params.empirical_gain
        # Plain-float copies for the single-step scalar path (displacement_fast_mm).
        self._f = (tuple(map(tuple, self._r_in0.tolist())), tuple(map(tuple, (self._p_in0 - self._pb).tolist())),
                   tuple(self._pb.tolist()), tuple(map(tuple, self._c_bm.tolist())), tuple(self._n_fp.tolist()),
                   tuple(self._p_fp.tolist()), tuple(map(tuple, self._axes.tolist())),
                   tuple(map(tuple, self._nominal.tolist())), tuple(map(tuple, self.boresight_jacobian_mm_per_rad.tolist())))

    # -- ray trace ---------------------------------------------------------
    def _input_rays(self, points_mm: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Backward trace, focal-plane point -> FSM centre -> nominal input ray: directions and origins (N, 3)."""
        r_out = self._p_fp + points_mm @ self._axes - self._p0
        r_out /= np.linalg.norm(r_out, axis=1, keepdims=True)
        r_in0 = reflect(r_out, self._c_bm @ mirror_normal_m(0.0, 0.0))
        return r_in0, self._p0 - self.params.input_ray_length_mm * r_in0

    def _trace_raw(self, attitude_rad: NDArray[np.float64], tip_rad, tilt_rad,
                   r_in0: NDArray[np.float64] | None = None,
                   p_in0: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Trace every point; leading dims of ``attitude_rad`` (..., 3) and the angles (...) broadcast.

        Returns focal-plane coordinates (..., N, 2) [mm], no gain.
        """
        r_in0 = self._r_in0 if r_in0 is None else r_in0
        p_rel = self._p_in0_rel if p_in0 is None else p_in0 - self._pb
        c_d = expm_so3(attitude_rad)                                    # (..., 3, 3)
        # (..., 3, 3) x (N, 3) -> (..., N, 3): one GEMM over all leading dims (np.tensordot's own reshape and
        # dot, without its argument handling: a block of a few steps is traced per lockstep callback)
        lead = c_d.shape[:-1] + (len(r_in0),)
        c_2d = c_d.reshape(-1, 3)
        r = np.swapaxes(np.dot(c_2d, r_in0.T).reshape(lead), -1, -2)
        p = self._pb + np.swapaxes(np.dot(c_2d, p_rel.T).reshape(lead), -1, -2)
        n_b = np.moveaxis(mirror_normal_m(tip_rad, tilt_rad), 0, -1) @ self._c_bm.T  # (..., 3)
        n_b = n_b[..., None, :]                                          # (..., 1, 3)
        r_dot_n = np.sum(r * n_b, axis=-1)
        p_s = p + (np.sum((self._p0 - p) * n_b, axis=-1) / r_dot_n)[..., None] * r
        r_r = r - 2.0 * r_dot_n[..., None] * n_b
        s = ((self._p_fp - p_s) @ self._n_fp) / (r_r @ self._n_fp)
        q = p_s + s[..., None] * r_r
        return (q - self._p_fp) @ self._axes.T

    def _jacobian_raw(self, points_mm: NDArray[np.float64], h_rad: float = 1e-6) -> NDArray[np.float64]:
        """Geometric d(x, y)/d(tip, tilt) at ``points_mm`` (M, 2), central differences: (M, 2, 2)."""
        r_in0, p_in0 = self._input_rays(points_mm)
        z = np.zeros(3)
        cols = []
        for dtip, dtilt in ((h_rad, 0.0), (0.0, h_rad)):
            plus = self._trace_raw(z, dtip, dtilt, r_in0, p_in0)
            minus = self._trace_raw(z, -dtip, -dtilt, r_in0, p_in0)
            cols.append((plus - minus) / (2.0 * h_rad))
        return np.stack(cols, axis=-1)

    def jacobian_mm_per_rad(self, points_mm: ArrayLike | None = None) -> NDArray[np.float64]:
        """Focal-plane sensitivity to the FSM, including the empirical gain.

        Parameters
        ----------
        points_mm : array_like, shape (M, 2), optional
            Field points [mm]; default: the plant's own points.

        Returns
        -------
        ndarray, shape (M, 2, 2)
            ``J[m] = [[dx/dtip, dx/dtilt], [dy/dtip, dy/dtilt]]`` [mm/rad], from a
            numerical (central-difference) derivative of the ray trace.
        """
        pts = self.points_mm if points_mm is None else np.atleast_2d(np.asarray(points_mm, float))
        return self._jacobian_raw(pts) * self.params.empirical_gain

    def displacement_mm(self, attitude_rad: ArrayLike, tip_rad, tilt_rad) -> NDArray[np.float64]:
        """Displacement of every point from its nominal position.

        Parameters
        ----------
        attitude_rad : array_like, shape (3,) or (T, 3)
            Disturbance rotation vector [pitch, cross-pitch, roll] [rad].
        tip_rad, tilt_rad : float or array_like, shape () or (T,)
            Applied FSM angles [rad].

        Returns
        -------
        ndarray, shape (N, 2) or (T, N, 2)
            Focal-plane (x, y) displacement [mm], empirical gain included.
        """
        att = np.asarray(attitude_rad, dtype=float)
        g = self.params.empirical_gain
        if self.params.projection == "exact":
            return g * (self._trace_raw(att, tip_rad, tilt_rad) - self._nominal)
        zero = np.zeros(np.shape(tip_rad))
        disturbed = g * (self._trace_raw(att, zero, zero) - self._nominal)
        u = np.stack(np.broadcast_arrays(np.asarray(tip_rad, float), np.asarray(tilt_rad, float)), -1)
        return disturbed + (u @ self.boresight_jacobian_mm_per_rad.T)[..., None, :]

    def displacement_fast_mm(self, attitude_rad, tip_rad: float, tilt_rad: float) -> list[tuple[float, float]]:
        """:meth:`displacement_mm` for one step in plain Python floats (the engine's per-step path).

        Same equations, evaluated point by point with :mod:`math`; agrees with
        the vectorised trace to rounding (tests hold it to 1e-12 mm).
        """
        r_in0, p_rel, pb, cbm, nfp, pfp, axes, nominal, jac = self._f
        g = self.params.empirical_gain
        ax, ay, az = (float(v) for v in attitude_rad)
        exact = self.params.projection == "exact"
        tip, tilt = (tip_rad, tilt_rad) if exact else (0.0, 0.0)
        # C_d = exp([a]x), Rodrigues with the same small-angle series as expm_so3.
        a2 = ax * ax + ay * ay + az * az
        if a2 < 1e-8:
            sa = 1.0 - a2 / 6.0 + a2 * a2 / 120.0
            ca = 0.5 - a2 / 24.0 + a2 * a2 / 720.0
        else:
            a = math.sqrt(a2)
            sa = math.sin(a) / a
            ca = (1.0 - math.cos(a)) / a2
        c00 = 1.0 - ca * (ay * ay + az * az); c11 = 1.0 - ca * (ax * ax + az * az); c22 = 1.0 - ca * (ax * ax + ay * ay)
        c01 = -sa * az + ca * ax * ay; c10 = sa * az + ca * ax * ay
        c02 = sa * ay + ca * ax * az; c20 = -sa * ay + ca * ax * az
        c12 = -sa * ax + ca * ay * az; c21 = sa * ax + ca * ay * az
        ct, st, cp, sp = math.cos(tip), math.sin(tip), math.cos(tilt), math.sin(tilt)
        m0, m1, m2 = ct * cp, ct * sp, -st * cp
        n0 = cbm[0][0] * m0 + cbm[0][1] * m1 + cbm[0][2] * m2
        n1 = cbm[1][0] * m0 + cbm[1][1] * m1 + cbm[1][2] * m2
        n2 = cbm[2][0] * m0 + cbm[2][1] * m1 + cbm[2][2] * m2
        out = []
        for (rx, ry, rz), (qx, qy, qz), (nx0, ny0) in zip(r_in0, p_rel, nominal):
            r0 = c00 * rx + c01 * ry + c02 * rz
            r1 = c10 * rx + c11 * ry + c12 * rz
            r2 = c20 * rx + c21 * ry + c22 * rz
            p0 = pb[0] + c00 * qx + c01 * qy + c02 * qz
            p1 = pb[1] + c10 * qx + c11 * qy + c12 * qz
            p2 = pb[2] + c20 * qx + c21 * qy + c22 * qz
            rn = r0 * n0 + r1 * n1 + r2 * n2
            s = -(p0 * n0 + p1 * n1 + p2 * n2) / rn  # FSM plane through the origin (FSM centre)
            s0, s1, s2 = p0 + s * r0, p1 + s * r1, p2 + s * r2
            q0, q1, q2 = r0 - 2.0 * rn * n0, r1 - 2.0 * rn * n1, r2 - 2.0 * rn * n2
            t = ((pfp[0] - s0) * nfp[0] + (pfp[1] - s1) * nfp[1] + (pfp[2] - s2) * nfp[2]) / (
                q0 * nfp[0] + q1 * nfp[1] + q2 * nfp[2])
            d0, d1, d2 = s0 + t * q0 - pfp[0], s1 + t * q1 - pfp[1], s2 + t * q2 - pfp[2]
            x = g * (d0 * axes[0][0] + d1 * axes[0][1] + d2 * axes[0][2] - nx0)
            y = g * (d0 * axes[1][0] + d1 * axes[1][1] + d2 * axes[1][2] - ny0)
            if not exact:
                x += jac[0][0] * tip_rad + jac[0][1] * tilt_rad
                y += jac[1][0] * tip_rad + jac[1][1] * tilt_rad
            out.append((x, y))
        return out

    def displacement_series_mm(self, attitude_rad: ArrayLike, tip_rad: ArrayLike,
                               tilt_rad: ArrayLike, *, chunk: int = 1024) -> NDArray[np.float64]:
        """:meth:`displacement_mm` over a time series: inputs (T, 3), (T,), (T,); returns (T, N, 2) [mm].

        Works in chunks of ``chunk`` steps so the temporaries stay small (cache-resident).
        """
        att = np.asarray(attitude_rad, float)
        tip = np.asarray(tip_rad, float)
        tilt = np.asarray(tilt_rad, float)
        out = np.empty((len(att), len(self.points_mm), 2))
        for i in range(0, len(att), chunk):
            sl = slice(i, i + chunk)
            out[sl] = self.displacement_mm(att[sl], tip[sl], tilt[sl])
        return out


def science_layout_mm(layout: str, extent_x_mm: float, extent_y_mm: float,
                      custom_x_mm=(), custom_y_mm=()) -> NDArray[np.float64]:
    """Science-star positions on the science detector, shape (S, 2) [mm].

    ``border5x5``: the 16 border points of a 5 × 5 grid spanning the detector
    (corners included); ``grid4x4``: a 4 × 4 grid spanning the detector (corners
    included); ``custom``: the given lists. Rows are ordered by y then x.
    """
    if layout == "custom":
        return np.column_stack([custom_x_mm, custom_y_mm]).astype(float)
    n = {"border5x5": 5, "grid4x4": 4}[layout]
    xs = np.linspace(-extent_x_mm / 2, extent_x_mm / 2, n)
    ys = np.linspace(-extent_y_mm / 2, extent_y_mm / 2, n)
    pts = [(x, y) for y in ys for x in xs]
    if layout == "border5x5":
        pts = [(x, y) for (x, y) in pts if x in (xs[0], xs[-1]) or y in (ys[0], ys[-1])]
    return np.array(pts, dtype=float)
