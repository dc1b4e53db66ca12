"""The fine-guidance loop's linear model, built from a scenario (python-control, discrete time at ``dt_s``).

Per focal-plane axis (x: the FSM's tilt, y: its tip) the loop is, at the plant's step Δt:

* **plant**: camera ``i`` sees ``p_i = d_i + B_i u`` [mm], ``B_i`` the ray trace's sensitivity to the FSM
  angle [mm/rad] at the camera's centre, empirical gain included (``OpticsPlant.jacobian_mm_per_rad``;
  the boresight's with ``projection: uniform``);
* **cameras and estimator**: the estimate is ``ĉ_k = Σ_i Σ_m h_i[m] p_i[k − m]``, the time average of the
  estimator's actual kernel: each frame the mean of the samples of its exposure, published
  ``delay_steps`` after its readout, held (zero-order hold) until the camera's next frame, weighted
  by the estimator (single-star: 1 on the active camera; multi-star: ``w~_i exp(−τ_i/τ_d)``
  normalised). ``h_i`` is measured on a seeded simulation of the cameras' own frame schedule
  (:func:`camera_timing`: jittered intervals, readout on the step grid, exposure, latency, the ages
  and weights at every step), so it holds the mean age of every camera and the share each camera has
  of the estimate; ``H_i(z) = Σ_m h_i[m] z^{−m}`` is a FIR;
* **PI**: ``C(z) = κp + κi Δt z/(z − 1)`` (the integral includes the current estimate), sign ``s`` of
  the spec's law (+1 tip/y, −1 tilt/x), gains times ``gain_scale``;
* **FSM**: ``F(z) = a / (z − (1 − a))``, ``a = 1 − exp(−Δt/τ)``: the exact step of the first-order
  actuator, one step from command to applied angle.

Open loop ``L = −s C F Σ_i B_i H_i``, sensitivity ``S = 1/(1 + L)``, complementary ``T = L/(1 + L)``.
What the model leaves out (the frame-to-frame variation of the hold, the multirate aliasing, the
clipping, invalid frames, the cross-axis terms) is in ``docs/loop.md``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..core import camera as cam
from ..core.model import camera_params, controller_params, estimator_params, scenario_plant_model
from ..core.rng import stream
from ..core.scenario import Scenario

AXES = ("x", "y")
ACTUATOR = {"x": "tilt", "y": "tip"}       # which FSM angle drives which focal-plane axis (spec §6)
SIGN = {"x": -1.0, "y": 1.0}               # the PI law's sign: θ = +κ ĉ_y, φ = −κ ĉ_x
MODES = ("single", "multi")                # estimator modes the linear model covers
KERNEL_SIM_S = 400.0                       # [s] simulated camera schedule the kernels are averaged over
KERNEL_BURN_S = 3.0                        # [s] left out at the start (before every camera has frames)
KERNEL_TOL = 1e-7                          # kernel taps after the last one above this are cut


class LoopError(ValueError):
    """The scenario has no linear model here (an estimator mode it does not cover, an open loop, ...)."""


@dataclass(frozen=True)
class CameraKernel:
    """One estimator input's part of the estimate, time-averaged (:func:`camera_timing`).

    Attributes
    ----------
    name : str
    taps : ndarray, shape (M,)
        ``h[m]``: the mean weight of the plant sample ``m`` steps ago in the estimate [-].
    weight : float
        ``Σ h``: the camera's mean share of the estimate [-].
    mean_age_s : float
        Mean age of its held frame at the estimator, weighted by its weight [s] (end of exposure to use).
    mean_delay_s : float
        ``Σ m h[m] Δt / Σ h``: its effective delay, exposure centre to use [s].
    frame_interval_s : float
        Mean interval between its frames [s].
    exposure_samples : float
        Mean plant samples averaged per frame [-].
    latency_steps : int
        Steps from readout to publication.
    """

    name: str
    taps: NDArray[np.float64]
    weight: float
    mean_age_s: float
    mean_delay_s: float
    frame_interval_s: float
    exposure_samples: float
    latency_steps: int


@dataclass(frozen=True)
class Timing:
    """The cameras' and the estimator's timing, from a simulated frame schedule (:func:`camera_timing`).

    Attributes
    ----------
    kernels : tuple of CameraKernel
        The time-averaged kernel of each input (the LTI model's estimator).
    steps : list of list of (int, float, int, int)
        At every simulated step after the burn-in, the estimate as it is made: for each input with a
        weight, ``(input index, weight / samples, first lag, last lag)``: the estimate at step ``k`` is
        ``Σ weight/samples · p_i[k − m]`` over ``m`` from the first to the last lag (the frame's exposure).
    """

    kernels: tuple[CameraKernel, ...]
    steps: list


def camera_timing(scenario: Scenario, *, sim_s: float = KERNEL_SIM_S, seed: int | None = None) -> Timing:
    """The estimator's timing from a simulation of the cameras' frame schedule: per step and time-averaged.

    The cameras' schedules are stepped as the engine steps them (:func:`fgs_nodes.core.camera.is_exposing`,
    :func:`~fgs_nodes.core.camera.readout_due`, :func:`~fgs_nodes.core.camera.draw_interval_s`,
    :func:`~fgs_nodes.core.camera.delay_steps`), on a stream of their own (``loop/kernel/<camera>``), so
    the kernel is the schedule's statistics, not one run's frames. Frames are taken as valid (no dropouts
    or lost stars).

    Parameters
    ----------
    scenario : Scenario
        ``estimator.mode`` single or multi.
    sim_s : float
        Simulated length [s] (the kernels' statistical error falls as its square root).
    seed : int, optional
        Default: the scenario's.

    Returns
    -------
    Timing
        The kernels, one per estimator input in ``inputs`` order, and the per-step estimate.
    """
    ep = estimator_params(scenario)
    if ep.mode not in MODES:
        raise LoopError(f"estimator.mode {ep.mode!r}: the linear model covers {', '.join(MODES)}")
    dt = scenario.dt_s
    cams = {c.name: c for c in camera_params(scenario)}
    seed = scenario.seed if seed is None else seed
    n_steps = int(round(sim_s / dt))
    burn = int(round(KERNEL_BURN_S / dt))
    inputs = list(ep.inputs)
    held = []    # per camera: the held frame at every step, (readout step, first exposure step, samples)
    stats = []
    for name in inputs:
        c = cams[name]
        rng = stream(seed, f"loop/kernel/{name}")
        st = cam.initial_state(c)
        lat = cam.delay_steps(c, dt)
        start, n, pending = None, 0, []
        frames = []
        row = [None] * n_steps
        cur = None
        for k in range(n_steps):
            t = k * dt
            if cam.is_exposing(c, st, t):
                start = k if n == 0 else start
                n += 1
            if cam.readout_due(st, t):
                pending.append((k, start, n, k + lat))
                frames.append((k, n))
                st = cam.CameraState(next_readout_s=st.next_readout_s + cam.draw_interval_s(c, rng))
                start, n = None, 0
            while pending and pending[0][3] <= k:
                cur = pending.pop(0)
            row[k] = cur
        held.append(row)
        ks = np.array([f[0] for f in frames], float)
        stats.append((float(np.mean(np.diff(ks))) * dt if len(ks) > 1 else math.inf,
                      float(np.mean([f[1] for f in frames])) if frames else 0.0, lat))
    max_m = int(math.ceil(ep.max_age_s / dt)) + max(int(s[1]) for s in stats) + max(s[2] for s in stats) + 2
    taps = np.zeros((len(inputs), max_m + 1))
    age_sum = np.zeros(len(inputs))
    used = 0
    active = inputs.index(ep.active_camera) if ep.mode == "single" else -1
    steps = []
    for k in range(burn, n_steps):
        t = k * dt
        w = np.zeros(len(inputs))
        ages = np.zeros(len(inputs))
        for i in range(len(inputs)):
            f = held[i][k]
            if f is None:
                continue
            ages[i] = t - f[0] * dt
            if ep.mode == "single":
                w[i] = 1.0 if i == active else 0.0
            elif ages[i] <= ep.max_age_s:
                w[i] = ep.weights[i] * math.exp(-max(ages[i], 0.0) / ep.decay_s)
        if w.sum() <= 0.0:
            steps.append([])
            continue
        w /= w.sum()
        used += 1
        row = []
        for i in range(len(inputs)):
            if w[i] > 0.0:
                kr, k0, n = held[i][k][:3]
                m_hi, m_lo = k - k0, k - kr     # samples k0..kr, m = k - j
                taps[i, m_lo:m_hi + 1] += w[i] / n
                age_sum[i] += w[i] * ages[i]
                row.append((i, float(w[i] / n), m_lo, m_hi))
        steps.append(row)
    if used == 0:
        raise LoopError("no estimate in the simulated schedule (no input camera delivers a frame)")
    taps /= used
    out = []
    for i, name in enumerate(inputs):
        h = taps[i]
        nz = np.nonzero(h > KERNEL_TOL)[0]
        h = h[:nz[-1] + 1] if len(nz) else h[:1] * 0.0
        wt = float(h.sum())
        m = np.arange(len(h))
        out.append(CameraKernel(name, h, wt, float(age_sum[i] / used / wt) if wt > 0 else math.nan,
                                float((m * h).sum() / wt * dt) if wt > 0 else math.nan,
                                stats[i][0], stats[i][1], stats[i][2]))
    return Timing(tuple(out), steps)


@dataclass(frozen=True)
class AxisModel:
    """One axis's loop, as numbers (the transfer functions are :meth:`LoopModel.open_loop` and co.).

    Attributes
    ----------
    axis : {"x", "y"}
    plant_mm_per_rad : tuple of float
        ``B_i`` of every estimator input [mm/rad] (0 for a roll sensor: not moved by the FSM).
    disturbance_mm_per_rad : tuple of float
        ``D_i``: each input's displacement per radian of the attitude axis that moves it most [mm/rad].
    attitude_axis : int
        That attitude axis (0 pitch, 1 cross-pitch).
    kp_rad_per_mm, ki_rad_per_mm_s : float
        The PI gains of this axis (``gain_scale`` applied).
    """

    axis: str
    plant_mm_per_rad: tuple[float, ...]
    disturbance_mm_per_rad: tuple[float, ...]
    attitude_axis: int
    kp_rad_per_mm: float
    ki_rad_per_mm_s: float


@dataclass(frozen=True)
class LoopModel:
    """The linear model of a scenario's loop (:func:`build_loop`)."""

    scenario: Scenario
    dt_s: float
    tau_s: float
    timing: Timing
    axes: dict[str, AxisModel] = field(default_factory=dict)

    @property
    def kernels(self) -> tuple[CameraKernel, ...]:
        return self.timing.kernels

    # -- polynomials in z^-1 / z, evaluated exactly on the unit circle ---------------------------------
    def response(self, axis: str, f_hz: NDArray[np.float64]) -> dict[str, NDArray[np.complex128]]:
        """Frequency responses at ``f_hz`` [Hz]: ``L``, ``S``, ``T``, and ``S_point`` (the residual at the
        estimator's mean-weighted point per open-loop displacement there, for a disturbance that moves the
        inputs by ``D_i``: equal to ``S`` when every input has the same ``B_i`` and ``D_i``), the parts
        ``C``, ``F``, ``H`` (``Σ_i B_i H_i / Σ_i w_i B_i``, the estimator's mean response)."""
        a = self.axes[axis]
        z = np.exp(1j * 2.0 * np.pi * np.asarray(f_hz, float) * self.dt_s)
        C = a.kp_rad_per_mm + a.ki_rad_per_mm_s * self.dt_s * z / (z - 1.0)
        al = 1.0 - math.exp(-self.dt_s / self.tau_s)
        F = al / (z - (1.0 - al))
        Hs = [np.polyval(k.taps[::-1], 1.0 / z) for k in self.kernels]
        BH = sum(b * h for b, h in zip(a.plant_mm_per_rad, Hs))
        DH = sum(d * h for d, h in zip(a.disturbance_mm_per_rad, Hs))
        w = np.array([k.weight for k in self.kernels])
        Bbar = float(np.dot(w, a.plant_mm_per_rad))
        Dbar = float(np.dot(w, a.disturbance_mm_per_rad))
        s = SIGN[axis]
        L = -s * C * F * BH
        S = 1.0 / (1.0 + L)
        S_point = 1.0 + Bbar * s * C * F * DH / ((1.0 + L) * Dbar) if Dbar != 0 else S
        return {"L": L, "S": S, "T": L * S, "S_point": S_point, "C": C, "F": F,
                "H": BH / Bbar if Bbar != 0 else BH}

    def transfer_functions(self, axis: str) -> dict:
        """``L``, ``S``, ``T`` as ``control.TransferFunction`` objects (discrete, ``dt = dt_s``)."""
        import control as ct
        a = self.axes[axis]
        dt = self.dt_s
        al = 1.0 - math.exp(-dt / self.tau_s)
        z = ct.TransferFunction([1.0, 0.0], [1.0], dt)
        C = a.kp_rad_per_mm + a.ki_rad_per_mm_s * dt * z / (z - 1)
        F = ct.TransferFunction([al], [1.0, -(1.0 - al)], dt)
        M = max(len(k.taps) for k in self.kernels)
        num = np.zeros(M)
        for b, k in zip(a.plant_mm_per_rad, self.kernels):
            num[:len(k.taps)] += b * k.taps           # Σ_m h[m] z^-m = (Σ_m h[m] z^(M-1-m)) / z^(M-1)
        den = np.zeros(M)
        den[0] = 1.0
        BH = ct.TransferFunction(num, den, dt)
        L = ct.minreal(-SIGN[axis] * C * F * BH, verbose=False) if M < 40 else -SIGN[axis] * C * F * BH
        return {"L": L, "S": ct.feedback(1, L), "T": ct.feedback(L, 1)}

    def closed_loop_poles(self, axis: str) -> NDArray[np.complex128]:
        """Roots of ``1 + L`` (the closed loop's poles, z-plane): stable when all lie inside the unit circle."""
        a = self.axes[axis]
        dt = self.dt_s
        al = 1.0 - math.exp(-dt / self.tau_s)
        M = max(len(k.taps) for k in self.kernels)
        bh = np.zeros(M)
        for b, k in zip(a.plant_mm_per_rad, self.kernels):
            bh[:len(k.taps)] += b * k.taps
        # L = -s * [(kp + ki dt) z - kp] / (z - 1) * al / (z - (1 - al)) * (Σ bh_m z^(M-1-m)) / z^(M-1)
        c_num = np.array([a.kp_rad_per_mm + a.ki_rad_per_mm_s * dt, -a.kp_rad_per_mm])
        num = -SIGN[axis] * al * np.polymul(c_num, bh)
        den = np.polymul(np.polymul([1.0, -1.0], [1.0, -(1.0 - al)]), np.r_[1.0, np.zeros(M - 1)])
        n = np.zeros(len(den))
        n[len(den) - len(num):] = num
        return np.roots(den + n)


def build_loop(scenario: Scenario, *, sim_s: float = KERNEL_SIM_S, timing: Timing | None = None) -> LoopModel:
    """The linear model of ``scenario``'s loop.

    Parameters
    ----------
    scenario : Scenario
    sim_s : float
        Simulated schedule the kernels are averaged over [s] (:func:`camera_timing`).
    timing : Timing, optional
        The timing of a scenario with the same cameras and estimator (only the gains differ): reused,
        not simulated again.

    Raises
    ------
    LoopError
        The estimator mode is not single or multi, or the loop is open (``scenario.loop_closed: false``).
    """
    if not scenario.settings.get("loop_closed", True):
        raise LoopError("scenario.loop_closed is false: there is no loop to model")
    timing = camera_timing(scenario, sim_s=sim_s) if timing is None else timing
    kernels = timing.kernels
    plant = scenario_plant_model(scenario)
    cp = controller_params(scenario)
    names = list(plant.camera_names)
    J = np.zeros((len(names), 2, 2))
    if plant.traced:
        J[list(plant.traced)] = plant.camera_optics.jacobian_mm_per_rad() if plant.camera_optics.params.projection == "exact" \
            else plant.optics.boresight_jacobian_mm_per_rad
    h = 1e-7
    D = np.zeros((len(names), 2, 3))
    for q in range(3):
        e = np.zeros(3)
        e[q] = h
        D[:, :, q] = (plant.camera_truth_mm(e, 0.0, 0.0) - plant.camera_truth_mm(-e, 0.0, 0.0)) / (2 * h)
    idx = [names.index(k.name) for k in kernels]
    axes = {}
    for ai, ax in enumerate(AXES):
        col = 1 if ACTUATOR[ax] == "tilt" else 0
        w = np.array([k.weight for k in kernels])
        q = int(np.argmax([abs(np.dot(w, D[idx, ai, q])) for q in (0, 1)]))
        kp = cp.kp_x_rad_per_mm if ax == "x" else cp.kp_y_rad_per_mm
        ki = cp.ki_x_rad_per_mm_s if ax == "x" else cp.ki_y_rad_per_mm_s
        axes[ax] = AxisModel(ax, tuple(float(J[i, ai, col]) for i in idx), tuple(float(D[i, ai, q]) for i in idx),
                             q, kp, ki)
    return LoopModel(scenario, scenario.dt_s, cp.tau_s, timing, axes)
