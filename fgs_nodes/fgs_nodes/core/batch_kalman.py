"""The ``kalman`` estimator over a batch of points: :class:`fgs_nodes.core.kalman.KalmanFilter`'s estimate for
every point of a batch at once, to the bit.

The scalar filter keeps a checkpoint and the time-ordered events after it (gyro samples, measurements at their
exposure's mid time), re-filters exactly when an event lands in the past and moves the checkpoint up behind the
newest step. Its state after any step is therefore the time-ordered run of its events from the checkpoint,
whatever order they arrived in. Here every event time of the batch is a *slot* (the gyro's sample times, shared
by the points, which share the gyro's rate; the measurements' mid times, half steps), and each point keeps, per
slot of a short window, its state after the slot ``(t_last, x, P)``: the time of its latest event, the state and
the covariance. A slot where a point has no event leaves its state as it is (a mask); where it has one, the point
is propagated from its own ``t_last`` (its own ``τ``) with the slot's gyro rate and then updated by its
measurements at the slot in their arrival order (rank 0, 1, ... per point, a mask each). So each point sees the
scalar filter's sequence of predictions and updates, and each step re-runs the window from the earliest slot any
point's new events touch (a new gyro sample: its interval; a frame: its mid time). The checkpoint of each point
(where a frame stamped before it is applied) and the window's pruning follow the scalar filter's rules.

The arithmetic is :func:`~fgs_nodes.core.kalman.predict_state`, :func:`~fgs_nodes.core.kalman.predict_covariance`
and :func:`~fgs_nodes.core.kalman.update_xp` on arrays over the batch (its axis last, below): every product
written out as elementwise sums in a fixed order, the same operations the scalar filter does on floats
(:func:`~fgs_nodes.core.kalman._predict_py`, :func:`~fgs_nodes.core.kalman._update_py`), so the batch's
estimates are the scalar filter's to the bit on every CPU (no BLAS, no LAPACK in either). Where every point's
``t_last`` is one time (after a gyro sample's slot, the usual case) the propagation's ``τ`` is one float and
``Q(τ)``'s blocks are kept while ``τ`` repeats (:func:`~fgs_nodes.core.kalman.process_noise_xp`); a rank of updates with a
single point runs :func:`~fgs_nodes.core.kalman._update_py` on that point's floats and puts them back (some 25 µs
against 65 µs for :func:`~fgs_nodes.core.kalman.update_xp` at 48 points, whose some 55 array operations cost
about the same on a few points as on all, which is also why updating only a rank's points, gathered and put
back, costs more than it saves at 48 and at 128 points). The bookkeeping (slots,
masks, checkpoints) is host numpy; the filter's arrays use the array module ``xp``, without in-place updates,
the batch axis last (``x`` (6, B), ``P`` (6, 6, B): numpy's inner loops run over the points, which makes the
outer products several times cheaper than with the batch axis first). The measured gyro rates of the whole run
are kept for every point (24 bytes a sample: 1.4 MB a point for 300 s at 200 Hz).
"""
from __future__ import annotations

import bisect

import numpy as np

from .gyro import sample_ns, samples_through_ns
from .kalman import (KalmanModel, _update_py, correction_error, fsm_part, gyro_drift, predict_covariance_q,
                     predict_state, process_noise_xp, update_xp)
from .timebase import ns_from_s


DRIFT_BLOCK = 1024   # gyro samples whose image rates are made at once


class _Slot:
    """One event time of the window: whether it is a gyro sample's, which points have an event there, and the
    measurement updates by rank (each ``[mask, z, h, r]`` host arrays over the batch)."""

    __slots__ = ("gyro", "act", "ranks", "count", "j")

    def __init__(self, gyro: bool, act, count, j: int):
        self.gyro = gyro
        self.act = act                             # (B,) bool, replaced, never written to
        self.ranks: list[list] = []
        self.count = count                         # measurements per point at this slot (B,), the same
        self.j = j                                 # the gyro sample whose interval holds the slot (uncapped)


class KalmanBatch:
    """The filters of ``B`` points (their :class:`~fgs_nodes.core.kalman.KalmanModel`, one gyro rate shared).

    Per step call :meth:`step` with the step's applied FSM angles and the valid input frames published at the
    step, in :func:`~fgs_nodes.core.kalman.frame_order` per point; it returns the estimate at ``t_k``.

    Parameters
    ----------
    models : sequence of KalmanModel
    gyro_rates : ndarray, shape (J, B, 3), or None
        [rad/s] every point's measured gyro rates (sample ``j`` at index ``j - 1``); None without a gyro.
    dt_s : float
    xp : module
        The array module (numpy API).
    """

    def __init__(self, models, gyro_rates, dt_s: float, xp):
        self.xp = xp
        B = self.B = len(models)
        self.dt = float(dt_s)
        self.gyro = models[0].gyro
        st = lambda f: np.stack([np.asarray(f(m), dtype=float) for m in models])   # noqa: E731
        last = lambda f: np.ascontiguousarray(np.moveaxis(st(f), 0, -1))          # noqa: E731  the batch axis last
        self.mg = last(lambda m: m.image_per_body)                     # (3, 3, B) host
        self.qc, self.qg = xp.asarray(last(lambda m: m.q_c)), xp.asarray(last(lambda m: m.q_gyro))
        self.h, self.fsm, self.r = st(lambda m: m.h), st(lambda m: m.fsm), st(lambda m: m.r_mm2)   # (B, I, ...) host
        self.h_t = np.ascontiguousarray(np.moveaxis(self.h, (0, 1), (-2, -1)))       # (2, 3, B, I)
        self.fsm_t = np.ascontiguousarray(np.moveaxis(self.fsm, (0, 1), (-2, -1)))   # (2, 2, B, I)
        self.h0 = np.ascontiguousarray(self.h_t[..., 0])                           # (2, 3, B): a placeholder H
        self.hc, self.fc = xp.asarray(last(lambda m: m.h_c)), xp.asarray(last(lambda m: m.fsm_c))
        self.horizon = np.array([m.horizon_ns for m in models], dtype=np.int64)
        self.horizon_ns = int(self.horizon[0]) if (self.horizon == self.horizon[0]).all() else None   # one for all
        self.max_exp = np.array([m.max_exposure_steps for m in models], dtype=np.int64)
        self.max_exp_min = int(self.max_exp.min())
        self.span = int(self.max_exp.max()) + 2                        # FSM steps kept
        self.rates = gyro_rates
        self.drift: dict[int, object] = {}                             # M_g ω̃ (3, B) per kept sample
        self.drift_blk = (0, np.zeros((3, 0, B)))                      # (first sample, M_g ω̃ (3, n, B))
        self.zero3 = xp.zeros((3, B))
        self.last_j = 0
        self.slots: list[int] = []
        self.ev: dict[int, _Slot] = {}
        self.post: dict[int, tuple] = {}
        self.base = (np.zeros(B, dtype=np.int64), xp.zeros((6, B)), xp.asarray(last(lambda m: m.p0)))
        self.cp_t = np.zeros(B, dtype=np.int64)                        # each point's checkpoint time [ns]
        self.n_updates = np.zeros(B, dtype=np.int64)
        self.u_of: dict[int, np.ndarray] = {}                         # FSM angles (B, 2) of the last span steps
        self.all_b = np.arange(B)
        self.q_last = (None, None)                                     # the last float τ [s] and Q(τ)'s blocks
        const = lambda a: (a.setflags(write=False), a)[1]             # noqa: E731  shared by the slots
        self.ones_b, self.zeros_b = const(np.ones(B, dtype=bool)), const(np.zeros(B, dtype=bool))
        self.zero_count = const(np.zeros(B, dtype=np.int64))

    # ------------------------------------------------------------------ the step

    def step(self, k: int, u_k, fb, fi, xy_mm, ks, kr, tm_ns):
        """Step ``k``: the gyro samples taken by ``t_k``, the FSM angles ``u_k`` (B, 2), the step's frames (``fb``
        point, ``fi`` input index, ``xy_mm`` (n, 2) centroid, ``ks``/``kr`` first and readout step of the exposure,
        ``tm_ns`` its mid time), then the estimate.

        Returns
        -------
        e : array (B, 2)
            [mm] the image error at the correction point, FSM included (``KalmanFilter.output``).
        roll : array (B,)
            [rad] the image roll state.
        any_update : ndarray of bool (B,)
            Whether the point's filter has applied a frame (``n_updates > 0``).
        """
        xp = self.xp
        t_now = ns_from_s(k * self.dt)
        g0 = None                                          # re-run the slots at or after this time
        g = self.gyro
        if g is not None:
            for j in range(self.last_j + 1, samples_through_ns(g, t_now) + 1):
                t_j = sample_ns(g, j)
                self.drift[j] = self._drift_of(j)
                if t_j not in self.ev:
                    self._new_slot(t_j, True, j)
                else:
                    s = self.ev[t_j]
                    s.gyro, s.act = True, self.ones_b
                start = sample_ns(g, j - 1) + 1           # every event after the interval's start
                g0 = start if g0 is None else min(g0, start)
                self.last_j = j
        self.u_of[k] = np.asarray(u_k)
        self.u_of.pop(k - self.span, None)
        if len(fb):
            g0 = self._add_frames(k, np.asarray(fb, dtype=np.int64), np.asarray(fi, dtype=np.int64),
                                  np.asarray(xy_mm, dtype=float), np.asarray(ks, dtype=np.int64),
                                  np.asarray(kr, dtype=np.int64), np.asarray(tm_ns, dtype=np.int64), g0)
        if g0 is not None:
            self._rerun(g0)
        self._prune(t_now)
        t_last, x, _ = self.post[self.slots[-1]] if self.slots else self.base
        later = t_now > t_last
        if later.any():
            tau = xp.asarray((t_now - t_last) * 1e-9)
            x = xp.where(xp.asarray(later), predict_state(xp, x, tau, self._drift_at(t_now)), x)
        return xp.swapaxes(correction_error(self.hc, self.fc, x, xp.swapaxes(u_k, 0, 1)), 0, 1), x[2], self.n_updates > 0

    # ------------------------------------------------------------------ internals

    def _drift_of(self, j: int):
        """``M_g ω̃`` (3, B) of sample ``j``, made for a block of samples at a time (:func:`gyro_drift`)."""
        if not self.drift_blk[0] <= j < self.drift_blk[0] + self.drift_blk[1].shape[1]:
            w = np.moveaxis(self.rates[j - 1:j - 1 + DRIFT_BLOCK], -1, 0)           # (3, n, B)
            self.drift_blk = (j, self.xp.asarray(gyro_drift(self.mg[:, :, None], w)))
        return self.drift_blk[1][:, j - self.drift_blk[0]]

    def _new_slot(self, t: int, gyro: bool, j: int | None = None) -> _Slot:
        if j is None:   # the gyro sample whose interval holds t
            j = samples_through_ns(self.gyro, t - 1) + 1 if self.gyro is not None else 0
        s = self.ev[t] = _Slot(gyro, self.ones_b if gyro else self.zeros_b, self.zero_count, j)
        bisect.insort(self.slots, t)
        return s

    def _drift_at(self, t: int):
        """``M_g ω̃`` (B, 3) of the sample whose interval ends at or after ``t`` (the last one's beyond; zero before
        any; None without a gyro): ``KalmanFilter._rate_at``."""
        if self.gyro is None:
            return None
        if not self.last_j:
            return self.zero3
        return self.drift[min(samples_through_ns(self.gyro, t - 1) + 1, self.last_j)]

    def _add_frames(self, k, fb, fi, xy_mm, ks, kr, tm_ns, g0):
        """``KalmanFilter.add_frames`` of every point: the mean FSM angles over each exposure (summed in step order),
        the measurement, its time (never before the point's checkpoint) and its rank among the point's
        measurements at that time."""
        B, n = self.B, len(fb)
        k0, k1 = int(ks.min()), int(kr.max())
        kept = None if k0 >= k - self.max_exp_min - 1 else k - self.max_exp[fb] - 1   # None: every step kept
        acc = np.zeros((n, 2))                                        # (KalmanFilter.set_fsm keeps steps from kept)
        for s in range(k0, k1 + 1):
            u_s = self.u_of.get(s)                                    # None: before the run, or no longer kept
            val = (np.zeros((n, 2)) if u_s is None else u_s[fb] if kept is None
                   else np.where((s >= kept)[:, None], u_s[fb], 0.0))
            acc = acc + val if k0 == k1 else np.where(((s >= ks) & (s <= kr))[:, None], acc + val, acc)
        u = acc if k0 == k1 else acc / (kr + 1 - ks).astype(float)[:, None]   # every exposure one step: / 1
        z = (xy_mm.T - fsm_part(self.fsm_t[:, :, fb, fi], u.T))                  # (2, n)
        t = np.maximum(tm_ns, self.cp_t[fb])
        h, r = self.h_t[:, :, fb, fi], self.r[fb, fi]                            # (2, 3, n), (n,)
        per_all = np.bincount(fb, minlength=B)
        self.n_updates = self.n_updates + per_all
        times = [int(t[0])] if (t == t[0]).all() else np.unique(t).tolist()
        for tv in times:
            one = len(times) == 1
            sel = np.arange(n) if one else np.flatnonzero(t == tv)
            s = self.ev.get(tv) or self._new_slot(tv, False)
            bs = fb if one else fb[sel]
            per = per_all if one else np.bincount(bs, minlength=B)
            rank = s.count[bs]
            if per.max() > 1:   # a point's second frame at this time: the next rank
                occ, seen = [], {}
                for b in bs.tolist():
                    o = seen.get(b, 0)
                    occ.append(o)
                    seen[b] = o + 1
                rank = rank + np.array(occ, dtype=np.int64)
            lo, hi = int(rank.min()), int(rank.max())
            for m in range(lo, hi + 1):
                pick = sel if lo == hi else sel[rank == m]
                if not len(pick):
                    continue
                b_m = bs if lo == hi else fb[pick]
                # mask, z (2, B), H (2, 3, B), r (B,) on the host; the same for xp
                while len(s.ranks) < m:   # none in practice: a point's frame of rank m follows its lower ranks
                    s.ranks.append([np.zeros(B, dtype=bool), np.zeros((2, B)), self.h0.copy(), np.ones(B), None])
                if len(s.ranks) == m:    # new arrays: written to here only
                    s.ranks.append(None)
                    mask, zz, hh, rr = np.zeros(B, dtype=bool), np.zeros((2, B)), self.h0.copy(), np.ones(B)
                else:                    # copies: the old ones may be the update's arrays (xp.asarray)
                    mask, zz, hh, rr = (a.copy() for a in s.ranks[m][:4])
                every = lo == hi and one   # every frame of the step
                mask[b_m] = True
                zz[:, b_m] = z if every else z[:, pick]
                hh[:, :, b_m] = h if every else h[:, :, pick]
                rr[b_m] = r if every else r[pick]
                s.ranks[m] = [mask, zz, hh, rr, None]
            s.count = s.count + per
            if not s.gyro:   # a gyro slot's points are all active
                s.act = s.act | (per > 0)
            g0 = tv if g0 is None else min(g0, tv)
        return g0

    def _rerun(self, g0: int) -> None:
        """Re-apply every slot at or after ``g0`` from each point's state before it."""
        xp = self.xp
        i = bisect.bisect_left(self.slots, g0)
        t_last, x, p = self.post[self.slots[i - 1]] if i > 0 else self.base
        t_one = int(t_last[0]) if (t_last == t_last[0]).all() else None   # every point's t_last when one, else None
        for t in self.slots[i:]:
            s = self.ev[t]
            if s.gyro and t_one is not None:   # every point propagated, or none
                every = some = t > t_one
            else:
                prop = s.act & (t > t_last)
                every = bool(prop.all())
                some = every or bool(prop.any())
            if some:
                drift = None
                if self.gyro is not None:
                    drift = self.zero3 if not self.last_j else self.drift[min(s.j, self.last_j)]
                if t_one is not None:   # one τ: a float, Q(τ)'s blocks kept for the next slot of that τ
                    tau = (t - t_one) * 1e-9
                    if self.q_last[0] != tau:
                        self.q_last = (tau, process_noise_xp(self.qc, self.qg, tau))
                    q = self.q_last[1]
                else:
                    tau = xp.asarray((t - t_last) * 1e-9)
                    q = process_noise_xp(self.qc, self.qg, tau)
                x1 = predict_state(xp, x, tau, drift)
                p1 = predict_covariance_q(xp, p, tau, q)
                if every:
                    x, p = x1, p1
                else:
                    m = xp.asarray(prop)
                    x, p = xp.where(m, x1, x), xp.where(m, p1, p)
            if s.gyro:
                t_last, t_one = np.full(self.B, t), t
            else:
                t_last = np.where(s.act, t, t_last)
                t_one = t if s.act.all() else None
            for rank in s.ranks:
                if rank[4] is None:   # the update's arrays (made once per change)
                    rank[4] = self._update_args(rank)
                b, z, h, r, m = rank[4]
                if b is None:
                    x1, p1 = update_xp(xp, x, p, z, h, r)
                    x, p = (x1, p1) if m is None else (xp.where(m, x1, x), xp.where(m, p1, p))
                else:   # one point: the scalar filter's update on its floats (the same operations), put back
                    x1, p1 = _update_py(x[:, b].tolist(), p[:, :, b].tolist(), z, h, r)
                    x, p = xp.where(m, xp.asarray(x1)[:, None], x), xp.where(m, xp.asarray(p1)[:, :, None], p)
            self.post[t] = (t_last, x, p)

    def _update_args(self, rank):
        """A rank's update: ``(None, z, H, r, mask)`` as xp arrays over the batch (mask None: every point), or
        ``(b, z, H, r, mask)`` with point ``b``'s ``z``, ``H`` as lists and ``r`` a float when ``b`` is its one
        point."""
        xp = self.xp
        mask, z, h, r = rank[:4]
        if mask.all():
            return None, xp.asarray(z), xp.asarray(h), xp.asarray(r), None
        on = np.flatnonzero(mask)
        if len(on) == 1:
            b = int(on[0])
            return b, z[:, b].tolist(), h[:, :, b].tolist(), float(r[b]), xp.asarray(mask)
        return None, xp.asarray(z), xp.asarray(h), xp.asarray(r), xp.asarray(mask)

    def _prune(self, now_ns: int) -> None:
        """``KalmanFilter._prune`` per point: the checkpoint moves to the point's latest event at or before
        ``now - horizon`` (and not after the last gyro sample). A slot leaves the window (into its base) once it is
        at or before the checkpoint of every point with an event there: no point's later event lands before it (a
        frame stamped before a point's checkpoint is applied at the checkpoint: a new slot there, whose update
        starts from the point's state after its old events, as the scalar filter's)."""
        if self.horizon_ns is None:
            limit = now_ns - self.horizon
            if self.gyro is not None:
                limit = np.minimum(limit, sample_ns(self.gyro, self.last_j))
            top = int(np.max(limit))
        else:   # one horizon: an int
            top = limit = now_ns - self.horizon_ns
            if self.gyro is not None:
                top = limit = min(limit, sample_ns(self.gyro, self.last_j))
        cp = self.cp_t
        for t in self.slots[bisect.bisect_right(self.slots, int(cp.min())):]:   # older slots move no checkpoint
            if t > top:
                break
            ev = self.ev[t]
            if self.horizon_ns is not None and ev.gyro:   # every point
                cp = np.maximum(cp, t)
                continue
            on = ev.act if self.horizon_ns is not None else ev.act & (t <= limit)
            cp = np.where(on, np.maximum(cp, t), cp)
        self.cp_t = cp
        cp_min = int(cp.min())
        while self.slots:
            t, ev = self.slots[0], self.ev[self.slots[0]]
            if t > cp_min if ev.gyro else (ev.act & (t > cp)).any():   # a gyro slot: every point's
                break
            self.slots.pop(0)
            self.base = self.post.pop(t)
            del self.ev[t]
        if self.gyro is not None and len(self.drift) > 64:
            keep = samples_through_ns(self.gyro, cp_min - 1) + 1   # the sample whose interval holds it
            for j in [j for j in self.drift if j < keep and j != self.last_j]:
                del self.drift[j]
