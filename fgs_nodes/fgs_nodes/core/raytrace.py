"""The plant's truth over many steps or many plants at once: the engines' and the plant node's traces.

Both work elementwise (no matrix products), so a value does not depend on the shape of the block it is
computed in: one plant over a run (the scalar engine, the plant node's blocks) and a batch of plants
(:mod:`fgs_nodes.core.batch_engine`, a leading batch axis ``B``) give the same bits.

* :class:`CameraStepTrace` — the focal-plane cameras' truth: the arithmetic of
  :meth:`~fgs_nodes.core.optics.OpticsPlant.displacement_fast_mm` (the per-step path of the engine's loop
  and of the plant node), operation for operation on arrays. The attitude's part (the rotated input rays,
  :meth:`CameraStepTrace.rays`) can be computed for a block of steps ahead; :meth:`CameraStepTrace.step`
  adds the FSM's part.
* :class:`FieldTrace` — every point of the focal plane (the science stars), for the metrics. The geometry
  of :meth:`~fgs_nodes.core.optics.OpticsPlant.displacement_mm` rearranged so that no large coordinate
  cancels: every chief ray passes through the FSM centre ``p_0 = 0``, so with ``w = p_b − C p_b`` the ray
  meets the mirror at ``w − (w·n / r·n) r`` and each star needs only the four dot products of its nominal
  input ray ``r_0`` with ``Cᵀ v``, ``v ∈ {n, n_fp, e_x, e_y}``. About half the arithmetic of
  ``displacement_mm`` and a rounding error some 30 times smaller (that trace subtracts focal-plane
  coordinates of ~10³ mm: 3e-11 mm on a 0.03 mm displacement, GigaBIT); the two agree to that rounding.

Array code uses only the numpy API, through the module ``xp`` passed in.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np



def _stack(xp, values, dtype=float):
    return xp.asarray(np.asarray(values, dtype=dtype))


class CameraStepTrace:
    """The traced cameras' truth of ``B`` plants, step by step, bit for bit the scalar fast path.

    Parameters
    ----------
    plants : sequence of fgs_nodes.core.model.PlantModel, length B
        One per point, with the same traced cameras.
    xp : module
        The array module (numpy API).
    """

    def __init__(self, plants: Sequence, xp=np):
        self.xp = xp
        f = [p.camera_optics._f for p in plants]   # the fast path's plain-float constants, per point
        self.n = len(plants[0].traced)
        self.exact = [p.camera_optics.params.projection == "exact" for p in plants]
        if len(set(self.exact)) > 1:
            raise ValueError("batch: every point of a batch needs the same optics_plant.projection")
        self.exact = self.exact[0]
        # (3, B, Ct) input-ray directions and origins relative to p_b; (3, B, 1) p_b
        self.r_in0 = _stack(xp, [[[r[j] for r in fi[0]] for fi in f] for j in range(3)])
        self.p_rel = _stack(xp, [[[q[j] for q in fi[1]] for fi in f] for j in range(3)])
        self.pb = _stack(xp, [[[fi[2][j]] for fi in f] for j in range(3)])
        self.cbm = [[_stack(xp, [fi[3][i][j] for fi in f]) for j in range(3)] for i in range(3)]   # (B,) each
        self.cbm3 = xp.stack([xp.stack(row) for row in self.cbm])                                    # (3, 3, B)
        self.nfp = _stack(xp, [[[fi[4][j]] for fi in f] for j in range(3)])                           # (3, B, 1)
        self.pfp = _stack(xp, [[[fi[5][j]] for fi in f] for j in range(3)])
        self.axes = [[_stack(xp, [[fi[6][i][j]] for fi in f]) for j in range(3)] for i in range(2)]  # (B, 1)
        self.nominal = [_stack(xp, [[nm[i] for nm in fi[7]] for fi in f]) for i in range(2)]         # (B, Ct)
        self.jac = [[_stack(xp, [fi[8][i][j] for fi in f])[:, None] for j in range(2)] for i in range(2)]
        self.g = _stack(xp, [[p.camera_optics.params.empirical_gain] for p in plants])               # (B, 1)
        self.axes2 = [xp.stack([self.axes[0][j], self.axes[1][j]]) for j in range(3)]              # (2, B, 1) each
        self.nominal2 = xp.stack(self.nominal)                                                     # (2, B, Ct)
        self.jac2 = [xp.stack([self.jac[0][j], self.jac[1][j]]) for j in range(2)]                 # (2, B, 1)
        # one step's constants (step_now): C_bm's columns (3, B, 1), the axes (3, 2, B, 1), the FSM at rest
        self.cb_col = [xp.reshape(self.cbm3[:, j], (3, len(plants), 1)) for j in range(3)]
        self.ax3 = xp.stack(self.axes2)
        self.rest = xp.zeros((len(plants), 2))

    def rays(self, att):
        """The attitude's part over a block of steps: ``att`` (T, B, 3) [rad] to the rotated input rays and
        origins, ``rp`` (2, 3, T, B, Ct): ``rp[0]`` the directions, ``rp[1]`` the origins (the fast path's
        Rodrigues series and sums, in its order)."""
        xp = self.xp
        c = [[v[..., None] for v in row] for row in rotation(xp, att)]
        r0, r1, r2 = self.r_in0[0], self.r_in0[1], self.r_in0[2]
        q0, q1, q2 = self.p_rel[0], self.p_rel[1], self.p_rel[2]
        r = [c[i][0] * r0 + c[i][1] * r1 + c[i][2] * r2 for i in range(3)]
        p = [self.pb[i] + c[i][0] * q0 + c[i][1] * q1 + c[i][2] * q2 for i in range(3)]
        return xp.stack([xp.stack(r), xp.stack(p)])

    def step_now(self, rp, u):
        """:meth:`step` at one step in fewer and cheaper array operations (the same arithmetic in the same order, so
        the same bits; the three-term sums written out, as small reductions cost several additions): ``rp``
        (2, 3, B, Ct) from :meth:`rays`, ``u`` (B, 2) the applied FSM angles (tip, tilt) [rad]; returns the
        displacement (B, Ct, 2) [mm]."""
        xp = self.xp
        a = u if self.exact else self.rest
        cu, su = xp.cos(a), xp.sin(a)
        ct, cp, st, sp = cu[:, 0:1], cu[:, 1:2], su[:, 0:1], su[:, 1:2]                   # (B, 1)
        cb = self.cb_col   # n = (c0 m0 + c1 m1) + c2 m2 with m2 = -st cp: (...) - c2 (st cp), the same bits
        n = (cb[0] * (ct * cp) + cb[1] * (ct * sp)) - cb[2] * (st * cp)                     # (3, B, 1)
        r, p = rp[0], rp[1]
        a3 = rp * n                                                                         # (2, 3, B, Ct)
        rn = (a3[0, 0] + a3[0, 1]) + a3[0, 2]
        s = -((a3[1, 0] + a3[1, 1]) + a3[1, 2]) / rn
        sp_ = p + s * r
        q = r - (2.0 * rn) * n
        num, den = (self.pfp - sp_) * self.nfp, q * self.nfp
        t = ((num[0] + num[1]) + num[2]) / ((den[0] + den[1]) + den[2])
        d = (sp_ + t * q) - self.pfp
        dd = d[:, None] * self.ax3                                                          # (3, 2, B, Ct)
        xy = self.g * (((dd[0] + dd[1]) + dd[2]) - self.nominal2)                           # (2, B, Ct)
        if not self.exact:
            xy = xy + (self.jac2[0] * u[None, :, 0:1] + self.jac2[1] * u[None, :, 1:2])
        return xy.transpose(1, 2, 0)

    def step(self, r, p, tip, tilt):
        """The traced cameras' displacement at one step: ``r``, ``p`` (3, B, Ct) from :meth:`rays`, the applied
        FSM angles ``tip``, ``tilt`` (B,) [rad]; returns the displacement (B, Ct, 2) [mm]. Any leading shape of the
        angles with the rays' matching ((T, B): a block of steps)."""
        xp = self.xp
        if self.exact:
            ct, st, cp, sp = xp.cos(tip), xp.sin(tip), xp.cos(tilt), xp.sin(tilt)
        else:
            z = xp.zeros_like(tip)
            ct, st, cp, sp = xp.cos(z), xp.sin(z), xp.cos(z), xp.sin(z)
        m = xp.stack([ct * cp, ct * sp, -st * cp])                                       # (3, ..., B)
        cb = xp.reshape(self.cbm3, (3, 3) + (1,) * (m.ndim - 2) + self.cbm3.shape[2:])
        n = (cb * m[None]).sum(axis=1)[..., None]          # ((c0 m0 + c1 m1) + c2 m2) per row: (3, ..., B, 1)
        lead = (3,) + (1,) * (r.ndim - 3) + self.pfp.shape[1:]     # a block's step axis, if any
        pfp, nfp = xp.reshape(self.pfp, lead), xp.reshape(self.nfp, lead)
        rn = (r * n).sum(axis=0)
        s = -((p * n).sum(axis=0)) / rn
        sp_ = p + s * r
        q = r - (2.0 * rn) * n
        t = ((pfp - sp_) * nfp).sum(axis=0) / (q * nfp).sum(axis=0)
        d = (sp_ + t * q) - pfp
        if r.ndim == 3:
            ax, nom, jac = self.axes2, self.nominal2, self.jac2
        else:
            to = lambda a: xp.reshape(a, a.shape[:1] + (1,) * (r.ndim - 3) + a.shape[1:])   # noqa: E731
            ax, nom, jac = [to(a) for a in self.axes2], to(self.nominal2), [to(a) for a in self.jac2]
        xy = self.g * (d[0] * ax[0] + d[1] * ax[1] + d[2] * ax[2] - nom)                   # (2, ..., B, Ct)
        if not self.exact:
            xy = xy + (jac[0] * tip[..., None] + jac[1] * tilt[..., None])
        return xp.moveaxis(xy, 0, -1)


def rotation(xp, att):
    """``C = exp([δθ]×)`` entries ``c[i][j]``, each of shape ``att.shape[:-1]``: the Rodrigues formula of
    :meth:`~fgs_nodes.core.optics.OpticsPlant.displacement_fast_mm`, in its order of operations (its series
    below ``|δθ|² = 1e-8``)."""
    ax, ay, az = att[..., 0], att[..., 1], att[..., 2]
    a2 = ax * ax + ay * ay + az * az
    small = a2 < 1e-8
    a = xp.sqrt(xp.where(small, 1.0, a2))
    sa = xp.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, xp.sin(a) / a)
    ca = xp.where(small, 0.5 - a2 / 24.0 + a2 * a2 / 720.0, (1.0 - xp.cos(a)) / xp.where(small, 1.0, a2))
    return [[1.0 - ca * (ay * ay + az * az), -sa * az + ca * ax * ay, sa * ay + ca * ax * az],
            [sa * az + ca * ax * ay, 1.0 - ca * (ax * ax + az * az), -sa * ax + ca * ay * az],
            [-sa * ay + ca * ax * az, sa * ax + ca * ay * az, 1.0 - ca * (ax * ax + ay * ay)]]


class FieldTrace:
    """Every traced point of ``B`` plants over a block of steps (module docstring): elementwise only, so a
    point's values do not depend on the block's shape (one plant over a run, or a batch of plants).

    Parameters
    ----------
    optics : sequence of OpticsPlant, length B
        With the same number of points.
    xp : module
    first : int
        Trace the points from this one on (the science stars follow the cameras in a plant's optics).
    """

    def __init__(self, optics, xp=np, first: int = 0):
        self.xp = xp
        ops = list(optics)
        self.exact = ops[0].params.projection == "exact"
        col = lambda f: _stack(xp, [f(o) for o in ops])   # noqa: E731
        self.r0 = [col(lambda o, j=j: o._r_in0[first:, j]) for j in range(3)]             # (B, N) each
        self.pb = [col(lambda o, j=j: o._pb[j])[:, None] for j in range(3)]                # (B, 1)
        self.on_axis = not any(np.any(o._pb) for o in ops)   # p_b = 0: w = 0 (the terms in w add zeros)
        self.cbm = [[col(lambda o, i=i, j=j: o._c_bm[i, j]) for j in range(3)] for i in range(3)]   # (B,)
        self.nfp = [col(lambda o, j=j: o._n_fp[j]) for j in range(3)]                      # (B,)
        self.ex = [col(lambda o, j=j: o._axes[0, j]) for j in range(3)]
        self.ey = [col(lambda o, j=j: o._axes[1, j]) for j in range(3)]
        pfp = [col(lambda o, j=j: o._p_fp[j]) for j in range(3)]
        self.d = (pfp[0] * self.nfp[0] + pfp[1] * self.nfp[1] + pfp[2] * self.nfp[2])[:, None]
        self.pfp_e = [(pfp[0] * e[0] + pfp[1] * e[1] + pfp[2] * e[2])[:, None] for e in (self.ex, self.ey)]
        self.g = col(lambda o: o.params.empirical_gain)[:, None]                            # (B, 1)
        self.jac = [[col(lambda o, i=i, j=j: o.boresight_jacobian_mm_per_rad[i, j]) for j in range(2)]
                    for i in range(2)]
        z = xp.zeros((1, len(ops)))
        self.nominal = None
        self.nominal = self._raw(xp.zeros((1, len(ops), 3)), z, z)[0]                      # (B, N, 2), no gain

    def _raw(self, att, tip, tilt):
        """(T, B, N, 2) focal-plane coordinates less the nominal ones, no gain."""
        xp = self.xp
        c = rotation(xp, att)                                                               # (T, B) each
        ct, st, cp, sp = xp.cos(tip), xp.sin(tip), xp.cos(tilt), xp.sin(tilt)
        m = (ct * cp, ct * sp, -st * cp)
        cb = self.cbm
        n = [cb[i][0] * m[0] + cb[i][1] * m[1] + cb[i][2] * m[2] for i in range(3)]          # (T, B)
        vecs = (n, self.nfp, self.ex, self.ey)

        def dot_c(v):   # r·v = r_0·(Cᵀ v) for every point: (T, B, N)
            u = [(c[0][j] * v[0] + c[1][j] * v[1] + c[2][j] * v[2])[..., None] for j in range(3)]
            return u[0] * self.r0[0] + u[1] * self.r0[1] + u[2] * self.r0[2]

        rn, rf, rex, rey = (dot_c(v) for v in vecs)
        nv = [(n[0] * v[0] + n[1] * v[1] + n[2] * v[2])[..., None] for v in vecs]
        tr = 2.0 * rn
        out = []
        if self.on_axis:   # the general case's arithmetic with w = 0, whose terms add (signed) zeros: the same bits
            t = self.d / (rf - tr * nv[1])
            for e, ne, pe in ((rex, nv[2], self.pfp_e[0]), (rey, nv[3], self.pfp_e[1])):
                out.append(t * (e - tr * ne) - pe)
        else:
            w = [self.pb[i][:, 0] - (c[i][0] * self.pb[0][:, 0] + c[i][1] * self.pb[1][:, 0]
                                     + c[i][2] * self.pb[2][:, 0]) for i in range(3)]   # (T, B)
            wv = [(w[0] * v[0] + w[1] * v[1] + w[2] * v[2])[..., None] for v in vecs]
            alpha = wv[0] / rn
            t = (self.d - wv[1] + alpha * rf) / (rf - tr * nv[1])
            for e, we, ne, pe in ((rex, wv[2], nv[2], self.pfp_e[0]), (rey, wv[3], nv[3], self.pfp_e[1])):
                out.append((we - alpha * e) + t * (e - tr * ne) - pe)
        raw = xp.stack(out, axis=-1)
        return raw if self.nominal is None else raw - self.nominal

    def displacement_mm(self, att, tip, tilt):
        """Every point's displacement [mm], gain included: ``att`` (T, B, 3) [rad], ``tip``, ``tilt`` (T, B)
        [rad] the applied FSM angles; returns (T, B, N, 2)."""
        xp = self.xp
        if self.exact:
            return self.g[..., None] * self._raw(att, tip, tilt)
        z = xp.zeros_like(tip)
        j = self.jac
        fx = j[0][0] * tip + j[0][1] * tilt
        fy = j[1][0] * tip + j[1][1] * tilt
        return self.g[..., None] * self._raw(att, z, z) + xp.stack([fx, fy], axis=-1)[..., None, :]
