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


def _point_groups(keys, xp):
    """Points grouped by equal ``keys`` (one hashable per point): ``(cols, of)``, the first point of each group
    (host int64) and each point's group (``xp`` int64), or None when every point is its own group."""
    first: dict = {}
    cols, of = [], []
    for b, key in enumerate(keys):
        if key not in first:
            first[key] = len(cols)
            cols.append(b)
        of.append(first[key])
    if len(cols) == len(of):
        return None
    return np.array(cols, dtype=np.int64), xp.asarray(np.array(of, dtype=np.int64))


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
        # a block's constants (rays, step), laid out (..., Ct, T, B)
        B_ = len(plants)
        blk = lambda a: xp.asarray(np.ascontiguousarray(np.moveaxis(np.asarray(a), 1, -1))[:, :, None, :])  # noqa
        self.r_blk, self.p_blk = list(blk(self.r_in0)), list(blk(self.p_rel))              # (Ct, 1, B) each
        self.pb_blk = [xp.reshape(self.pb[i], (1, 1, B_)) for i in range(3)]
        self.pfp_b = [xp.reshape(self.pfp[i], (B_,)) for i in range(3)]
        self.nfp_b = [xp.reshape(self.nfp[i], (B_,)) for i in range(3)]
        self.ax_blk = [xp.reshape(self.axes2[j], (2, 1, 1, B_)) for j in range(3)]
        self.nom_blk = xp.asarray(np.ascontiguousarray(np.moveaxis(np.asarray(self.nominal2), 1, -1))[:, :, None, :])
        self.g_b = xp.reshape(self.g, (B_,))
        self.jac_blk = [xp.reshape(self.jac2[j], (2, 1, 1, B_)) for j in range(2)]
        # one step's constants (step_now): C_bm's columns (3, B, 1), the axes (3, 2, B, 1), the FSM at rest
        self.cb_col = [xp.reshape(self.cbm3[:, j], (3, len(plants), 1)) for j in range(3)]
        self.ax3 = xp.stack(self.axes2)
        self.rest = xp.zeros((len(plants), 2))
        full = lambda a, shape: xp.asarray(np.ascontiguousarray(np.broadcast_to(np.asarray(a), shape)))  # noqa: E731
        ct_shape = (len(plants), self.n)
        self.pfp_f, self.nfp_f = full(self.pfp, (3,) + ct_shape), full(self.nfp, (3,) + ct_shape)   # (3, B, Ct)
        self.g_f = full(self.g, (2,) + ct_shape)                                                   # (2, B, Ct)
        # step_now's: the rays flattened (..., N), N = B × Ct; the normal's m_j = X_j Y_j gathered from (cos, sin)
        # of (tip, tilt) at (j, i, ray), the terms c_ij m_j with m_2 = -(st cp): (-c_i2) (st cp), the same bits
        B_, Ct_ = ct_shape
        N_ = B_ * Ct_
        self.xy_shape = (2,) + ct_shape
        ray_b = np.repeat(np.arange(B_), Ct_)
        rows = np.array([[0, 0, 2], [1, 3, 1]])                                        # X = ct ct st, Y = cp sp cp
        self.m_idx = xp.asarray(np.ascontiguousarray(np.broadcast_to(rows[:, :, None, None] * B_ + ray_b,
                                                                      (2, 3, 3, N_))))
        cb = np.repeat(np.transpose(np.asarray(self.cbm3), (1, 0, 2)), Ct_, axis=-1)      # (3j, 3i, N)
        cb[2] = -cb[2]
        self.cb_t = xp.asarray(cb)
        self.pfp_n, self.nfp_n = (xp.reshape(v, (3, N_)) for v in (self.pfp_f, self.nfp_f))
        self.ax_n = xp.asarray(np.ascontiguousarray(np.broadcast_to(np.asarray(self.ax3), (3, 2) + ct_shape))
                               .reshape(3, 2, N_))
        self.nom_n = xp.reshape(self.nominal2, (2, N_))
        self.g_n = xp.reshape(self.g_f, (2, N_))

    def shared(self, att_of):
        """Points whose rotation is the same (``att_of``: each point's attitude, equal where equal) and whose cameras'
        input rays and origins are the same numbers have the same rotated rays: ``(cols, of)``, one point of each
        such group and each point's group, for :meth:`rays`; None when every point is its own."""
        host = [np.asarray(a) for a in (self.r_in0, self.p_rel, self.pb)]                 # (3, B, ...) each
        return _point_groups([(int(att_of[b]),) + tuple(a[:, b].tobytes() for a in host) for b in range(len(att_of))],
                             self.xp)

    def rays(self, att, c=None, shared=None):
        """The attitude's part over a block of steps: ``att`` (T, B, 3) [rad] to the rotated input rays and
        origins, ``rp`` (2, 3, Ct, T, B): ``rp[0]`` the directions, ``rp[1]`` the origins (the fast path's
        Rodrigues series and sums, in its order); ``c`` the attitude's :func:`rotation` if made already, ``shared``
        from :meth:`shared` (each group's rays made once, the same bits). The plants' axis is inside (long loops);
        :meth:`step_rays` gives one step's for :meth:`step_now`."""
        xp = self.xp
        c = rotation(xp, att) if c is None else c
        (r0, r1, r2), (q0, q1, q2), pb = self.r_blk, self.p_blk, self.pb_blk
        if shared is not None:
            cols = shared[0]
            g = lambda v: xp.take(v, cols, axis=-1)   # noqa: E731  (each group's point, in C order)
            c = [[g(v) for v in row] for row in c]
            r0, r1, r2, q0, q1, q2 = (g(v) for v in (r0, r1, r2, q0, q1, q2))
            pb = [g(v) for v in pb]
        r = [c[i][0] * r0 + c[i][1] * r1 + c[i][2] * r2 for i in range(3)]
        p = [pb[i] + c[i][0] * q0 + c[i][1] * q1 + c[i][2] * q2 for i in range(3)]
        out = xp.stack([xp.stack(r), xp.stack(p)])
        return out if shared is None else xp.take(out, shared[1], axis=-1)    # C order (an index array's is not)

    def step_rays(self, rp):
        """:meth:`rays`' block laid out for :meth:`step_now`, N = B × Ct rays: the directions and origins by component
        ``(T, 3, 2, N)`` (the dot products' terms) and each alone, ``(T, 3, N)``."""
        xp = self.xp
        t = xp.ascontiguousarray(xp.transpose(rp, (3, 1, 0, 4, 2)))                      # (T, 3, 2, B, Ct)
        t = xp.reshape(t, t.shape[:3] + (-1,))
        return t, xp.ascontiguousarray(t[:, :, 0]), xp.ascontiguousarray(t[:, :, 1])

    def step_now(self, rays, k, u):
        """:meth:`step` at step ``k`` of a block in fewer and cheaper array operations (the same arithmetic in the same
        order, so the same bits: every three-term sum as rows of contiguous arrays added in order, the per-point
        constants laid out at the rays' shape): ``rays`` from :meth:`step_rays`, ``u`` (B, 2) the applied FSM
        angles (tip, tilt) [rad]; returns the displacement (B, Ct, 2) [mm]."""
        xp = self.xp
        at = (u if self.exact else self.rest).T                                            # (2, B): tip, tilt
        trig = xp.concatenate((xp.cos(at), xp.sin(at))).reshape(-1)                       # ct, cp, st, sp (4B,)
        xyg = trig[self.m_idx]                                                             # (2, 3j, 3i, N)
        pm = self.cb_t * (xyg[0] * xyg[1])                                                 # c_ij m_j (3j, 3i, N)
        n = (pm[0] + pm[1]) + pm[2]                                                        # the mirror normal (3, N)
        a3 = rays[0][k] * n[:, None]                                                       # (3, 2, N)
        rnp = (a3[0] + a3[1]) + a3[2]                                                      # r·n, p·n (2, N)
        r, rn = rays[1][k], rnp[0]
        sp_ = rays[2][k] - (rnp[1] / rn) * r     # p + s r, s = -(p·n) / (r·n): p - ((p·n) / (r·n)) r, the same bits
        q = r - (rn + rn) * n                    # 2 (r·n) n: doubling is exact
        nfp = self.nfp_n
        num, den = (self.pfp_n - sp_) * nfp, q * nfp
        t = ((num[0] + num[1]) + num[2]) / ((den[0] + den[1]) + den[2])
        dd = ((sp_ + t * q) - self.pfp_n)[:, None] * self.ax_n                             # (3, 2, N)
        xy = (self.g_n * (((dd[0] + dd[1]) + dd[2]) - self.nom_n)).reshape(self.xy_shape)  # (2, B, Ct)
        if not self.exact:
            xy = xy + (self.jac2[0] * u[None, :, 0:1] + self.jac2[1] * u[None, :, 1:2])
        return xy.transpose(1, 2, 0)

    def step(self, r, p, tip, tilt):
        """The traced cameras' displacement over a block of steps: ``r``, ``p`` (3, Ct, T, B) from :meth:`rays`,
        the applied FSM angles ``tip``, ``tilt`` (T, B) [rad]; returns the displacement (T, B, Ct, 2) [mm]."""
        xp = self.xp
        if self.exact:
            ct, st, cp, sp = xp.cos(tip), xp.sin(tip), xp.cos(tilt), xp.sin(tilt)
        else:
            z = xp.zeros_like(tip)
            ct, st, cp, sp = xp.cos(z), xp.sin(z), xp.cos(z), xp.sin(z)
        m0, m1, m2 = ct * cp, ct * sp, -st * cp                                             # (T, B)
        cb = self.cbm
        n = [(cb[i][0] * m0 + cb[i][1] * m1) + cb[i][2] * m2 for i in range(3)]             # (T, B)
        rn = (r[0] * n[0] + r[1] * n[1]) + r[2] * n[2]                                      # (Ct, T, B)
        s = -((p[0] * n[0] + p[1] * n[1]) + p[2] * n[2]) / rn
        sp_ = p + s * r                                                                     # (3, Ct, T, B)
        tr = 2.0 * rn
        q = r - xp.stack([tr * n[0], tr * n[1], tr * n[2]])
        pfp, nfp = self.pfp_b, self.nfp_b                                                   # (B,) each
        t = (((pfp[0] - sp_[0]) * nfp[0] + (pfp[1] - sp_[1]) * nfp[1]) + (pfp[2] - sp_[2]) * nfp[2]) / (
            (q[0] * nfp[0] + q[1] * nfp[1]) + q[2] * nfp[2])
        d = [(sp_[i] + t * q[i]) - pfp[i] for i in range(3)]                                # (Ct, T, B)
        ax = self.ax_blk                                                                    # (2, 1, 1, B) each
        xy = self.g_b * ((((d[0] * ax[0] + d[1] * ax[1]) + d[2] * ax[2])) - self.nom_blk)  # (2, Ct, T, B)
        if not self.exact:
            xy = xy + (self.jac_blk[0] * tip + self.jac_blk[1] * tilt)
        return xp.transpose(xy, (2, 3, 1, 0))


def rotation(xp, att):
    """``C = exp([δθ]×)`` entries ``c[i][j]``, each of shape ``att.shape[:-1]``: the Rodrigues formula of
    :meth:`~fgs_nodes.core.optics.OpticsPlant.displacement_fast_mm`, in its order of operations (its series
    below ``|δθ|² = 1e-8``)."""
    ax, ay, az = xp.ascontiguousarray(xp.moveaxis(att, -1, 0))      # contiguous components (cheaper loops)
    a2 = ax * ax + ay * ay + az * az
    small = a2 < 1e-8
    sa_s, ca_s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0, 0.5 - a2 / 24.0 + a2 * a2 / 720.0
    if bool(xp.all(small)):   # every angle small (the usual case): the series alone, the same values
        sa, ca = sa_s, ca_s
    else:
        a = xp.sqrt(xp.where(small, 1.0, a2))
        sa = xp.where(small, sa_s, xp.sin(a) / a)
        ca = xp.where(small, ca_s, (1.0 - xp.cos(a)) / xp.where(small, 1.0, a2))
    return [[1.0 - ca * (ay * ay + az * az), -sa * az + ca * ax * ay, sa * ay + ca * ax * az],
            [sa * az + ca * ax * ay, 1.0 - ca * (ax * ax + az * az), -sa * ax + ca * ay * az],
            [-sa * ay + ca * ax * az, sa * ax + ca * ay * az, 1.0 - ca * (ax * ax + ay * ay)]]


class FieldTrace:
    """Every traced point of ``B`` plants over a block of steps (module docstring): elementwise only, so a
    point's values do not depend on the block's shape (one plant over a run, or a batch of plants).

    What depends on the step alone (the rotation, the mirror normal ``n``, the vectors ``Cᵀ v``, the products
    ``2 n·v``) is made for a block of steps at once (:meth:`coefficients`); :meth:`field_mm` then takes any slice
    of those steps to every point, in the layout (x/y, step, point, plant) whose long axes are inside. On the
    boresight (``p_b = 0``, every shipped scenario) the ray meets the mirror at the origin and the terms in ``w``
    (zeros) are left out; ``(2 r·n) v·n`` is ``(r·n)(2 v·n)`` to the bit (doubling is exact).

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
        self.r0_nb = [xp.asarray(np.ascontiguousarray(np.asarray(r).T)) for r in self.r0]  # (N, B)
        self.pb = [col(lambda o, j=j: o._pb[j])[:, None] for j in range(3)]                # (B, 1)
        self.on_axis = not any(np.any(o._pb) for o in ops)   # p_b = 0: w = 0 (the terms in w add zeros)
        self.cbm = [[col(lambda o, i=i, j=j: o._c_bm[i, j]) for j in range(3)] for i in range(3)]   # (B,)
        self.nfp = [col(lambda o, j=j: o._n_fp[j]) for j in range(3)]                      # (B,)
        self.ex = [col(lambda o, j=j: o._axes[0, j]) for j in range(3)]
        self.ey = [col(lambda o, j=j: o._axes[1, j]) for j in range(3)]
        pfp = [col(lambda o, j=j: o._p_fp[j]) for j in range(3)]
        self.d = (pfp[0] * self.nfp[0] + pfp[1] * self.nfp[1] + pfp[2] * self.nfp[2])[:, None]
        self.pfp_e = [(pfp[0] * e[0] + pfp[1] * e[1] + pfp[2] * e[2])[:, None] for e in (self.ex, self.ey)]
        pe = np.stack([np.asarray(v)[:, 0] for v in self.pfp_e])                            # (2, B)
        # x - (+0.0) is x to the bit: the focal plane's centre on its normal (every shipped optics) subtracts nothing
        self.pe_f = None if not np.any(pe) and not np.any(np.signbit(pe)) else xp.asarray(pe[:, None, None, :])
        self.d_f = xp.asarray(np.asarray(self.d)[:, 0])                                     # (B,)
        self.g = col(lambda o: o.params.empirical_gain)[:, None]                            # (B, 1)
        self.g_f = xp.asarray(np.asarray(self.g)[:, 0])                                     # (B,)
        self.jac = [[col(lambda o, i=i, j=j: o.boresight_jacobian_mm_per_rad[i, j]) for j in range(2)]
                    for i in range(2)]
        z = xp.zeros((1, len(ops)))
        self.nominal = None
        at_rest = self.coefficients(xp.zeros((1, len(ops), 3)), z, z)
        self.nominal = self._raw(at_rest)                                                  # (2, 1, N, B), no gain

    def shared(self, att_of):
        """Points whose rotation is the same (``att_of``: each point's attitude, equal where equal) and whose stars,
        ``n_fp``, ``e_x``, ``e_y`` are the same numbers have the same ``r·(Cᵀ v)`` for those three ``v``: ``(cols,
        of)``, one point of each such group and each point's group, for :meth:`coefficients`; None when every
        point is its own."""
        host = [np.asarray(a) for a in (*self.r0, *self.nfp, *self.ex, *self.ey)]        # (B, ...) each
        return _point_groups([(int(att_of[b]),) + tuple(a[b].tobytes() for a in host) for b in range(len(att_of))],
                             self.xp)

    def coefficients(self, att, tip, tilt, c=None, shared=None):
        """What a block of steps' points need of each step: ``att`` (T, B, 3) [rad], ``tip``, ``tilt`` (T, B) [rad]
        the applied FSM angles, ``c`` the attitude's :func:`rotation` if made already, ``shared`` from
        :meth:`shared` (the products with ``n_fp``, ``e_x``, ``e_y`` made once per group of points, the same bits).
        For :meth:`field_mm`, which may take any slice of the steps."""
        xp = self.xp
        if c is None:
            c = rotation(xp, att)                                                           # (T, B) each
        shift = None
        if not self.exact:   # the uniform projection: the field at rest, shifted by the boresight's Jacobian
            j = self.jac
            shift = xp.stack([j[0][0] * tip + j[0][1] * tilt, j[1][0] * tip + j[1][1] * tilt])[:, :, None, :]
            tip = tilt = xp.zeros_like(tip)                                                # shift (2, T, 1, B)
        ct, st, cp, sp = xp.cos(tip), xp.sin(tip), xp.cos(tilt), xp.sin(tilt)
        m = (ct * cp, ct * sp, -st * cp)
        cb = self.cbm
        n = [cb[i][0] * m[0] + cb[i][1] * m[1] + cb[i][2] * m[2] for i in range(3)]          # (T, B)
        vecs = (n, self.nfp, self.ex, self.ey)
        grouped = None
        if shared is None:   # Cᵀ v per component j: (4, T, 1, B), v = n, n_fp, e_x, e_y
            u = [xp.stack([c[0][j] * v[0] + c[1][j] * v[1] + c[2][j] * v[2] for v in vecs])[:, :, None, :]
                 for j in range(3)]
        else:   # Cᵀ n per point (1, T, 1, B); Cᵀ v, v = n_fp, e_x, e_y, per group (3, T, 1, G), its stars (N, G)
            cols, of = shared
            u = [(c[0][j] * n[0] + c[1][j] * n[1] + c[2][j] * n[2])[None, :, None, :] for j in range(3)]
            g = lambda v: xp.take(v, cols, axis=-1)   # noqa: E731  (each group's point, in C order)
            cg = [[g(c[i][j]) for j in range(3)] for i in range(3)]
            ug = [xp.stack([cg[0][j] * g(v[0]) + cg[1][j] * g(v[1]) + cg[2][j] * g(v[2])
                            for v in vecs[1:]])[:, :, None, :] for j in range(3)]
            grouped = (ug, [g(r) for r in self.r0_nb], of)
        nv2 = xp.stack([2.0 * (n[0] * v[0] + n[1] * v[1] + n[2] * v[2]) for v in vecs[1:]])[:, :, None, :]
        w = None
        if not self.on_axis:
            w = [self.pb[i][:, 0] - (c[i][0] * self.pb[0][:, 0] + c[i][1] * self.pb[1][:, 0]
                                     + c[i][2] * self.pb[2][:, 0]) for i in range(3)]   # (T, B)
            w = xp.stack([w[0] * v[0] + w[1] * v[1] + w[2] * v[2] for v in vecs])[:, :, None, :]   # (4, T, 1, B)
        return u, nv2, w, shift, grouped

    def _raw(self, coef, lo: int = 0, hi: int | None = None):
        """(2, T, N, B) focal-plane coordinates less the nominal ones, no gain."""
        u, nv2, w, _, grouped = coef
        r0, r1, r2 = self.r0_nb
        dots = (u[0][:, lo:hi] * r0 + u[1][:, lo:hi] * r1) + u[2][:, lo:hi] * r2         # (4, T, N, B): r·v
        if grouped is None:
            rn, rf, re = dots[0], dots[1], dots[2:]
        else:   # r·n per point; r·v, v = n_fp, e_x, e_y, per group, each point its group's
            ug, (g0, g1, g2), of = grouped
            dg = self.xp.take((ug[0][:, lo:hi] * g0 + ug[1][:, lo:hi] * g1) + ug[2][:, lo:hi] * g2, of, axis=-1)
            rn, rf, re = dots[0], dg[0], dg[1:]
        nv2 = nv2[:, lo:hi]                                                               # 2 n·v, v = n_fp, e_x, e_y
        q = re - rn * nv2[1:]                                                             # r·e - (2 r·n) n·e
        if w is None:
            out = (self.d_f / (rf - rn * nv2[0])) * q
        else:
            wv = w[:, lo:hi]
            alpha = wv[0] / rn
            t = (self.d_f - wv[1] + alpha * rf) / (rf - rn * nv2[0])
            out = (wv[2:] - alpha * re) + t * q
        if self.pe_f is not None:
            out = out - self.pe_f
        return out if self.nominal is None else out - self.nominal

    def field_mm(self, coef, lo: int = 0, hi: int | None = None):
        """Every point's displacement [mm], gain included, at steps ``lo:hi`` of a block's :meth:`coefficients`,
        laid out (2, T, N, B): x and y, step, point, plant."""
        out = self.g_f * self._raw(coef, lo, hi)
        shift = coef[3]
        return out if shift is None else out + shift[:, lo:hi]

    def displacement_mm(self, att, tip, tilt, c=None):
        """Every point's displacement [mm], gain included: ``att`` (T, B, 3) [rad], ``tip``, ``tilt`` (T, B)
        [rad] the applied FSM angles; returns (T, B, N, 2), C-contiguous (the metrics' sums run in memory order)."""
        xp = self.xp
        return xp.ascontiguousarray(xp.transpose(self.field_mm(self.coefficients(att, tip, tilt, c)), (1, 3, 2, 0)))
