"""Recorded attitude time series (attitude replay): a CSV of time and
pitch / cross-pitch / roll, validated and resampled to the plant rate.

The object built here, :class:`AttitudeSeries`, has the same
``attitude_rad(t_s)`` interface as the synthetic :class:`~.disturbance.Modes`,
so the reference engine and the disturbance node play it unchanged.

CSV format
----------
One header row naming the columns with their units, then one row per sample::

    t_s,pitch_arcsec,cross_pitch_arcsec,roll_arcsec
    0.00,0.0,0.0,0.0
    0.01,0.0,0.0,0.0314
    ...

* Time column: ``t_s``, ``t_ms``, ``t_us`` or ``t_ns`` (``time_*`` also
  accepted); strictly increasing, finite. Lines starting with ``#`` are comments.
* Axis columns: ``pitch_<unit>``, ``cross_pitch_<unit>``, ``roll_<unit>`` with
  ``<unit>`` one of :data:`ANGLE_UNITS` (``rad``, ``mrad``, ``urad``, ``deg``,
  ``arcsec``, ``mas``). At least one axis; a missing axis is zero. Any other
  column, or an unknown unit, is an error.
* Run time ``t`` maps to CSV time ``t_first + time_offset_s`` (so flight data
  stamped with an epoch play from their first sample).

Interpolation (stated, selectable): ``linear`` (default), ``cubic`` (natural
cubic spline through the samples) or ``previous`` (zero-order hold). Asking for
times outside the recorded span raises: a replay never extrapolates silently.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .disturbance import AXES

ANGLE_UNITS = {
    "rad": 1.0,
    "mrad": 1e-3,
    "urad": 1e-6,
    "deg": math.pi / 180.0,
    "arcsec": math.pi / (180.0 * 3600.0),
    "mas": math.pi / (180.0 * 3600.0 * 1000.0),
}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
INTERPOLATIONS = ("linear", "cubic", "previous")
_TIME_SLACK_S = 1e-9


class AttitudeSeriesError(ValueError):
    """A recorded attitude series (CSV) that cannot be used; the message says why and where."""


def _natural_spline_second_derivatives(t: NDArray, y: NDArray) -> NDArray:
    """Second derivatives M (N, C) of the natural cubic spline through (t, y[:, c]) (Thomas algorithm)."""
    n = len(t)
    m = np.zeros_like(y)
    if n < 3:
        return m
    h = np.diff(t)
    # interior equations i = 1..n-2: h[i-1] M[i-1] + 2 (h[i-1] + h[i]) M[i] + h[i] M[i+1] = rhs[i]
    rhs = 6.0 * ((y[2:] - y[1:-1]) / h[1:, None] - (y[1:-1] - y[:-2]) / h[:-1, None])
    a = h[:-1].copy()                 # sub-diagonal
    b = 2.0 * (h[:-1] + h[1:])        # diagonal
    c = h[1:].copy()                  # super-diagonal
    nn = n - 2
    cp = np.zeros(nn)
    dp = np.zeros((nn, y.shape[1]))
    cp[0] = c[0] / b[0]
    dp[0] = rhs[0] / b[0]
    for i in range(1, nn):
        den = b[i] - a[i] * cp[i - 1]
        cp[i] = c[i] / den
        dp[i] = (rhs[i] - a[i] * dp[i - 1]) / den
    x = np.zeros((nn, y.shape[1]))
    x[-1] = dp[-1]
    for i in range(nn - 2, -1, -1):
        x[i] = dp[i] - cp[i] * x[i + 1]
    m[1:-1] = x
    return m


@dataclass(frozen=True)
class AttitudeSeries:
    """A recorded attitude series, evaluated by interpolation.

    Attributes
    ----------
    t_s : ndarray, shape (N,)
        Sample times on the run's time axis [s] (strictly increasing).
    samples_rad : ndarray, shape (N, 3)
        [pitch, cross-pitch, roll] [rad].
    interpolation : str
        One of :data:`INTERPOLATIONS`.
    source : str
        Where it came from (file path), for messages.
    """

    t_s: NDArray[np.float64]
    samples_rad: NDArray[np.float64]
    interpolation: str = "linear"
    source: str = "<array>"
    _m: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, float)
        y = np.asarray(self.samples_rad, float)
        where = self.source
        if self.interpolation not in INTERPOLATIONS:
            raise AttitudeSeriesError(f"{where}: unknown interpolation {self.interpolation!r} "
                                      f"(expected one of {', '.join(INTERPOLATIONS)})")
        if t.ndim != 1 or y.shape != (len(t), 3):
            raise AttitudeSeriesError(f"{where}: expected times (N,) and samples (N, 3), got {t.shape} and {y.shape}")
        if len(t) < 2:
            raise AttitudeSeriesError(f"{where}: need at least 2 samples, got {len(t)}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            bad = int(np.flatnonzero(~(np.isfinite(t) & np.all(np.isfinite(y), axis=1)))[0])
            raise AttitudeSeriesError(f"{where}: non-finite value in sample {bad}")
        d = np.diff(t)
        if np.any(d <= 0):
            i = int(np.flatnonzero(d <= 0)[0])
            raise AttitudeSeriesError(f"{where}: time is not strictly increasing at sample {i + 1} "
                                      f"(t = {t[i + 1]!r} after {t[i]!r})")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "samples_rad", y)
        object.__setattr__(self, "_m", _natural_spline_second_derivatives(t, y)
                           if self.interpolation == "cubic" else np.zeros((0, 3)))

    @property
    def start_s(self) -> float:
        return float(self.t_s[0])

    @property
    def end_s(self) -> float:
        return float(self.t_s[-1])

    def check_covers(self, t0_s: float, t1_s: float) -> None:
        """Raise :class:`AttitudeSeriesError` unless [t0_s, t1_s] lies inside the recorded span."""
        if t0_s < self.start_s - _TIME_SLACK_S or t1_s > self.end_s + _TIME_SLACK_S:
            raise AttitudeSeriesError(
                f"{self.source}: the recorded series covers run time {self.start_s:.6g}..{self.end_s:.6g} s, "
                f"the run needs {t0_s:.6g}..{t1_s:.6g} s (shorten duration_s or supply a longer series)")

    def attitude_rad(self, t_s: ArrayLike) -> NDArray[np.float64]:
        """:meth:`~.disturbance.AttitudeSource.attitude_rad` by the stated interpolation (the run
        must lie inside the recorded span)."""
        t = np.asarray(t_s, float)
        scalar = t.ndim == 0
        tt = np.atleast_1d(t).ravel()
        if tt.size:
            self.check_covers(float(tt.min()), float(tt.max()))
        tt = np.clip(tt, self.t_s[0], self.t_s[-1])
        if self.interpolation == "linear":
            out = np.column_stack([np.interp(tt, self.t_s, self.samples_rad[:, j]) for j in range(3)])
        else:
            i = np.clip(np.searchsorted(self.t_s, tt, side="right") - 1, 0, len(self.t_s) - 2)
            if self.interpolation == "previous":
                # exact sample times (and the last sample) take their own value
                i = np.where(tt >= self.t_s[i + 1], i + 1, i)
                out = self.samples_rad[i]
            else:
                t0, t1 = self.t_s[i], self.t_s[i + 1]
                h = (t1 - t0)[:, None]
                a = ((t1 - tt) / (t1 - t0))[:, None]
                b = 1.0 - a
                y0, y1 = self.samples_rad[i], self.samples_rad[i + 1]
                m0, m1 = self._m[i], self._m[i + 1]
                out = a * y0 + b * y1 + ((a ** 3 - a) * m0 + (b ** 3 - b) * m1) * h ** 2 / 6.0
        out = np.asarray(out, float).reshape(t.shape + (3,)) if not scalar else np.asarray(out[0], float)
        return out

    def resample(self, dt_s: float, n_steps: int, t0_s: float = 0.0) -> NDArray[np.float64]:
        """The series at the plant steps ``t0_s + k dt_s``, k = 0..n_steps-1, shape (n_steps, 3) [rad]."""
        if n_steps <= 0:
            return np.zeros((0, 3))
        return self.attitude_rad(t0_s + np.arange(n_steps) * dt_s)


def _parse_header(header: list[str], where: str) -> tuple[int, float, dict[int, float]]:
    """(time column index, time scale to s, {axis index: (column index, scale to rad)})."""
    cols = [h.strip() for h in header]
    t_col, t_scale = None, None
    axes: dict[int, tuple[int, float]] = {}
    axis_names = sorted(AXES, key=len, reverse=True)  # "cross_pitch" before "pitch"
    for j, name in enumerate(cols):
        low = name.lower()
        for prefix in ("t_", "time_"):
            if low.startswith(prefix):
                unit = low[len(prefix):]
                if unit not in TIME_UNITS:
                    raise AttitudeSeriesError(f"{where}: column {name!r}: unknown time unit {unit!r} "
                                              f"(expected one of {', '.join(TIME_UNITS)})")
                if t_col is not None:
                    raise AttitudeSeriesError(f"{where}: more than one time column ({cols[t_col]!r}, {name!r})")
                t_col, t_scale = j, TIME_UNITS[unit]
                break
        else:
            for ax in axis_names:
                if low.startswith(ax + "_"):
                    unit = low[len(ax) + 1:]
                    if unit not in ANGLE_UNITS:
                        raise AttitudeSeriesError(f"{where}: column {name!r}: unknown angle unit {unit!r} "
                                                  f"(expected one of {', '.join(ANGLE_UNITS)})")
                    i = AXES.index(ax)
                    if i in axes:
                        raise AttitudeSeriesError(f"{where}: axis {ax!r} given twice")
                    axes[i] = (j, ANGLE_UNITS[unit])
                    break
            else:
                raise AttitudeSeriesError(
                    f"{where}: column {name!r} not understood: expected a time column t_<unit> "
                    f"({', '.join(TIME_UNITS)}) and axis columns pitch_/cross_pitch_/roll_<unit> "
                    f"({', '.join(ANGLE_UNITS)}), e.g. t_s,pitch_arcsec,cross_pitch_arcsec,roll_arcsec")
    if t_col is None:
        raise AttitudeSeriesError(f"{where}: no time column (expected t_s, t_ms, t_us or t_ns) in header {cols}")
    if not axes:
        raise AttitudeSeriesError(f"{where}: no attitude column (pitch_<unit>, cross_pitch_<unit>, roll_<unit>) "
                                  f"in header {cols}")
    return t_col, t_scale, axes


def load_attitude_csv(path: str | Path, *, interpolation: str = "linear",
                      time_offset_s: float = 0.0) -> AttitudeSeries:
    """Read and validate an attitude CSV (format in the module docstring).

    Parameters
    ----------
    path : str or pathlib.Path
    interpolation : {"linear", "cubic", "previous"}
    time_offset_s : float
        Run time 0 is CSV time ``t_first + time_offset_s`` [s].

    Raises
    ------
    AttitudeSeriesError
        Missing file, bad header, unknown units, non-numeric or non-finite
        values, fewer than two samples, non-monotonic time.
    """
    p = Path(path)
    where = str(p)
    if not p.is_file():
        raise AttitudeSeriesError(f"{where}: attitude CSV not found")
    try:
        with p.open(newline="", encoding="utf-8-sig") as f:
            rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#") and any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise AttitudeSeriesError(f"{where}: not a readable attitude CSV ({exc})") from None
    if not rows:
        raise AttitudeSeriesError(f"{where}: empty file (expected a header such as t_s,roll_arcsec)")
    t_col, t_scale, axes = _parse_header(rows[0], where)
    data = rows[1:]
    n = len(data)
    t = np.empty(n)
    y = np.zeros((n, 3))
    for r, row in enumerate(data):
        line = r + 2
        if len(row) != len(rows[0]):
            raise AttitudeSeriesError(f"{where}: line {line}: expected {len(rows[0])} values, got {len(row)}")
        try:
            t[r] = float(row[t_col]) * t_scale
            for i, (j, scale) in axes.items():
                y[r, i] = float(row[j]) * scale
        except ValueError as exc:
            raise AttitudeSeriesError(f"{where}: line {line}: not a number ({exc})") from None
    if n >= 2:
        d = np.diff(t)
        if np.any(d <= 0):
            i = int(np.flatnonzero(d <= 0)[0])
            raise AttitudeSeriesError(f"{where}: line {i + 3}: time is not strictly increasing "
                                      f"({rows[i + 2][t_col]} after {rows[i + 1][t_col]})")
    t_run = t - (t[0] if n else 0.0) - time_offset_s
    return AttitudeSeries(t_run, y, interpolation=interpolation, source=where)


def write_attitude_csv(path: str | Path, t_s: ArrayLike, attitude_rad: ArrayLike, *, unit: str = "arcsec") -> Path:
    """Write an attitude CSV (``t_s`` + three axes in ``unit``) that :func:`load_attitude_csv` reads back."""
    if unit not in ANGLE_UNITS:
        raise AttitudeSeriesError(f"unknown angle unit {unit!r} (expected one of {', '.join(ANGLE_UNITS)})")
    t = np.asarray(t_s, float)
    a = np.asarray(attitude_rad, float) / ANGLE_UNITS[unit]
    p = Path(path)
    with p.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s"] + [f"{ax}_{unit}" for ax in AXES])
        for k in range(len(t)):
            w.writerow([repr(float(t[k]))] + [repr(float(v)) for v in a[k]])
    return p
