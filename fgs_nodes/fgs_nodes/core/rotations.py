"""Rotations: the exact exponential map of so(3)."""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Skew-symmetric matrix ``[v]x`` with ``[v]x @ w == cross(v, w)``.

    Parameters
    ----------
    v : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    v = np.asarray(v, dtype=float)
    k = np.zeros(v.shape[:-1] + (3, 3))
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    k[..., 0, 1] = -w
    k[..., 0, 2] = y
    k[..., 1, 0] = w
    k[..., 1, 2] = -x
    k[..., 2, 0] = -y
    k[..., 2, 1] = x
    return k


def expm_so3(theta: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix ``exp([theta]x)`` (Rodrigues' formula, exact).

    Parameters
    ----------
    theta : array_like, shape (..., 3)
        Rotation vector [rad]; direction is the axis, norm the angle.

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Notes
    -----
    ``sin(a)/a`` and ``(1 - cos a)/a**2`` are evaluated with their Taylor
    series below ``a = 1e-4`` rad, where the closed forms lose precision; both
    are accurate to machine precision there (the next terms are O(a**4)).
    """
    theta = np.asarray(theta, dtype=float)
    a2 = np.sum(theta * theta, axis=-1)
    a = np.sqrt(a2)
    small = a < 1e-4
    if small.all():     # every angle in the series' range (a balloon's disturbance): the series alone
        s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0
        c = 0.5 - a2 / 24.0 + a2 * a2 / 720.0
    elif not small.any():
        s = np.sin(a) / a
        c = (1.0 - np.cos(a)) / (a * a)
    else:
        safe_a = np.where(small, 1.0, a)
        s = np.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, np.sin(safe_a) / safe_a)
        c = np.where(small, 0.5 - a2 / 24.0 + a2 * a2 / 720.0, (1.0 - np.cos(safe_a)) / (safe_a * safe_a))
    k = skew(theta)
    kk = k @ k
    return np.eye(3) + s[..., None, None] * k + c[..., None, None] * kk


def rot_x(angle_rad: float) -> NDArray[np.float64]:
    """Rotation by ``angle_rad`` about +x."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> NDArray[np.float64]:
    """Rotation by ``angle_rad`` about +y."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
