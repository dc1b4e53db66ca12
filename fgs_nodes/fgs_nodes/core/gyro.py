"""Rate gyro on the gondola (issue 12): body rates from the disturbance attitude, white rate noise and a
bias random walk, sampled at its own rate.

Sign and frame. The disturbance ``δθ(t)`` rotates the incoming light in the gondola (body) frame,
``r_i = C_d r_i0`` with ``C_d = exp([δθ]×)`` (spec §3). Starlight is fixed in inertial space, so the
gondola's attitude (body to inertial) is ``R(t) = C_d(t)ᵀ``: it turns the other way. A strapdown
gyro measures the gondola's rotation in its own axes; over one sample interval ``(t_{j-1}, t_j]``
the body-frame rotation increment is

.. math:: \\exp([Δφ_j]×) = R_{j-1}^T R_j = C_d(t_{j-1}) \\, C_d(t_j)^T ,

and the sample is its mean rate ``ω_j = Δφ_j / T`` (``T = 1/rate_hz``), what an integrating
(delta-angle) fibre-optic gyro reports. To first order ``Δφ_j ≈ −(δθ_j − δθ_{j−1})``: the gyro reads
minus the rate of ``δθ``. The increment is computed from the rotation matrices and the exact
logarithm (:func:`log_so3`), so it holds for any attitude source (synthetic modes or a recorded
series) and any size of angle the small-angle FGS model allows.

Measurement model per axis (IEEE Std 952 terms):

* white rate noise: ``n_j ~ N(0, σ²)``, ``σ² = N² · rate_hz + σ_s²`` with ``N`` the noise density
  [rad/s/√Hz] (angle random walk ``N`` rad/√s: the integrated angle error grows as ``N √t``) and
  ``σ_s`` a per-sample sigma [rad/s];
* bias: a turn-on value ``b_0 ~ N(0, σ_b²)`` and a random walk ``b_j = b_{j−1} + K √T w_j``,
  ``w_j ~ N(0, 1)``, with ``K`` the rate random walk [rad/s/√s] (the bias's standard deviation
  grows as ``K √t``);

``ω̃_j = ω_j + b_j + n_j``. Samples are at ``t_j = j / rate_hz``, ``j = 1, 2, ...`` (sample ``j``
covers ``(t_{j-1}, t_j]``), stamped with :func:`sample_ns`.

Random draws come from the scenario's ``gyro`` stream (:func:`fgs_nodes.core.rng.stream`), in this
fixed order for the whole run at once: ``b_0`` (3), the noise ``n`` (J × 3), the walk ``w`` (J × 3).
The engine and the gyro node both draw the series once with :func:`gyro_series`, so they agree to
the bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .disturbance import AttitudeSource
from .params import check_fields, resolve, schema_fields
from .rotations import expm_so3
from .timebase import NS_PER_S, ns_from_s

STREAM = "gyro"
"""Name of the gyro's random stream (``core.rng.stream(seed, STREAM)``)."""
MAX_SAMPLES_PER_STEP = 10
"""[-] most samples per plant step a scenario may ask for (``rate_hz · dt_s``; 1000 Hz at the 0.01 s step):
the lockstep QoS depth of the gyro topic (``qos.py``) holds the samples of the coordinator's run-ahead and
recorder lag at this many per step."""


@dataclass(frozen=True)
class GyroParams:
    """Frozen gyro parameters (``gyro`` in :data:`fgs_nodes.core.params.SCHEMA`: units, defaults and ranges
    there; every field is checked against it on construction).

    Attributes
    ----------
    rate_hz : float
        [Hz] sample rate.
    noise_density_rad_per_s_per_sqrt_hz : float
        [rad/s/√Hz] white rate noise density ``N`` (angle random walk).
    noise_rad_per_s : float
        [rad/s] white rate noise per sample ``σ_s`` (adds in quadrature).
    bias_sigma_rad_per_s : float
        [rad/s] turn-on bias per axis ``σ_b``.
    bias_walk_rad_per_s_per_sqrt_s : float
        [rad/s/√s] bias random walk ``K``.
    """

    rate_hz: float
    noise_density_rad_per_s_per_sqrt_hz: float
    noise_rad_per_s: float
    bias_sigma_rad_per_s: float
    bias_walk_rad_per_s_per_sqrt_s: float

    def __post_init__(self) -> None:
        check_fields(self, "gyro")

    @classmethod
    def from_params(cls, p: dict) -> "GyroParams":
        """From a ``gyro`` block (missing keys take the schema's defaults)."""
        return cls(**resolve("gyro", p, keys=schema_fields(cls, "gyro")))

    @property
    def period_s(self) -> float:
        """[s] sample interval ``T = 1 / rate_hz``."""
        return 1.0 / self.rate_hz

    @property
    def sample_sigma_rad_per_s(self) -> float:
        """[rad/s] white noise of one sample, ``σ = sqrt(N² rate_hz + σ_s²)``."""
        return math.sqrt(self.noise_density_rad_per_s_per_sqrt_hz ** 2 * self.rate_hz + self.noise_rad_per_s ** 2)

    @property
    def bias_step_sigma_rad_per_s(self) -> float:
        """[rad/s] standard deviation of the bias's change from one sample to the next, ``K √T``."""
        return self.bias_walk_rad_per_s_per_sqrt_s * math.sqrt(self.period_s)


def sample_ns(params: GyroParams, j: int) -> int:
    """Time of sample ``j`` in integer nanoseconds, ``round(j / rate_hz · 1e9)`` (its stamp)."""
    return int(round(j * NS_PER_S / params.rate_hz))


def sample_index(params: GyroParams, ns: int) -> int:
    """The sample whose time :func:`sample_ns` is nearest ``ns`` (a received stamp back to ``j``)."""
    return int(round(ns * params.rate_hz / NS_PER_S))


def samples_through(params: GyroParams, t_s: float) -> int:
    """How many samples are taken by ``t_s`` [s]: the largest ``j`` with ``sample_ns(j) <= ns_from_s(t_s)``
    (0 before the first)."""
    return samples_through_ns(params, ns_from_s(t_s))


def samples_through_ns(params: GyroParams, ns: int) -> int:
    """:func:`samples_through` of a time in integer nanoseconds."""
    ns = int(ns)
    if ns <= 0:
        return 0
    j = int(math.floor(ns * params.rate_hz / NS_PER_S))
    while sample_ns(params, j + 1) <= ns:
        j += 1
    while j > 0 and sample_ns(params, j) > ns:
        j -= 1
    return j


def run_samples(params: GyroParams, n_steps: int, dt_s: float) -> int:
    """Samples of a run of ``n_steps`` steps: those taken by its last step ``t = (n_steps − 1) dt_s``
    (the estimator of step k uses the samples taken by ``t_k``)."""
    return samples_through(params, (n_steps - 1) * dt_s) if n_steps > 0 else 0


def log_so3(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector of rotation matrices, the inverse of :func:`~fgs_nodes.core.rotations.expm_so3`.

    Parameters
    ----------
    rot : ndarray, shape (..., 3, 3)
        Rotations by angles below π/2 (the FGS model's are below a degree).

    Returns
    -------
    ndarray, shape (..., 3)
        [rad] ``φ`` with ``exp([φ]×) = rot``: ``φ = asin(|w|)/|w| · w``, ``w = vee(rot − rotᵀ)/2 = sin|φ| â``.
        ``asin(s)/s`` is its Taylor series below ``s = 1e-4`` (machine precision there).
    """
    w = 0.5 * np.stack([rot[..., 2, 1] - rot[..., 1, 2], rot[..., 0, 2] - rot[..., 2, 0],
                        rot[..., 1, 0] - rot[..., 0, 1]], axis=-1)
    s2 = np.sum(w * w, axis=-1)
    s = np.sqrt(s2)
    small = s < 1e-4
    safe = np.where(small, 1.0, s)
    f = np.where(small, 1.0 + s2 / 6.0 + 3.0 * s2 * s2 / 40.0, np.arcsin(np.minimum(safe, 1.0)) / safe)
    return w * f[..., None]


def body_increments_rad(source: AttitudeSource, t_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Body-frame rotation increments ``Δφ_j`` between consecutive times (module docstring).

    Parameters
    ----------
    source : AttitudeSource
        The disturbance (``core.model.disturbance_modes``).
    t_s : ndarray, shape (J + 1,)
        [s] times ``t_0 < t_1 < ... < t_J``.

    Returns
    -------
    ndarray, shape (J, 3)
        [rad] ``Δφ_j = log(C_d(t_{j−1}) C_d(t_j)ᵀ)``, body axes (pitch x, cross-pitch y, roll z).
    """
    c = expm_so3(source.attitude_rad(np.asarray(t_s, float)))
    if len(c) < 2:
        return np.zeros((0, 3))
    return log_so3(c[:-1] @ np.swapaxes(c[1:], -1, -2))


class GyroSeries(NamedTuple):
    """Every sample of a run (arrays of length J; sample ``j = index + 1``).

    Attributes
    ----------
    index : ndarray of int64, shape (J,)
        [-] sample number ``j`` (1 ...).
    t_ns : ndarray of int64, shape (J,)
        [ns] sample time :func:`sample_ns` (the stamp).
    true_rad_s : ndarray, shape (J, 3)
        [rad/s] noise-free mean body rate over each interval, ``Δφ_j / T``.
    bias_rad_s : ndarray, shape (J, 3)
        [rad/s] bias ``b_j``.
    rate_rad_s : ndarray, shape (J, 3)
        [rad/s] measured rate ``ω̃_j`` (what the gyro reports).
    """

    index: NDArray[np.int64]
    t_ns: NDArray[np.int64]
    true_rad_s: NDArray[np.float64]
    bias_rad_s: NDArray[np.float64]
    rate_rad_s: NDArray[np.float64]


def gyro_series(params: GyroParams, source: AttitudeSource, n_samples: int,
                rng: np.random.Generator) -> GyroSeries:
    """The gyro's samples ``j = 1 .. n_samples`` of a run.

    Parameters
    ----------
    params : GyroParams
    source : AttitudeSource
        The disturbance attitude (the same object the plant is driven by).
    n_samples : int
        J (:func:`run_samples`).
    rng : numpy.random.Generator
        The ``gyro`` stream; draws in the module's order (``b_0``, noise, walk), all at once.

    Returns
    -------
    GyroSeries
    """
    J = max(int(n_samples), 0)
    j = np.arange(1, J + 1, dtype=np.int64)
    # sample_ns of every j at once: j·1e9 exact in int64, one division by the rate and round half to even, as there
    t_ns = np.rint(np.arange(J + 1, dtype=np.int64) * NS_PER_S / params.rate_hz).astype(np.int64)
    # sample times in seconds as j / rate (the attitude source's argument); t_ns is its stamp
    true = body_increments_rad(source, np.arange(J + 1) / params.rate_hz) * params.rate_hz
    b0 = rng.standard_normal(3) * params.bias_sigma_rad_per_s
    noise = rng.standard_normal((J, 3)) * params.sample_sigma_rad_per_s
    walk = rng.standard_normal((J, 3)) * params.bias_step_sigma_rad_per_s
    bias = b0 + np.cumsum(walk, axis=0)
    return GyroSeries(j, t_ns[1:], true.reshape(J, 3), bias.reshape(J, 3), (true + bias + noise).reshape(J, 3))
