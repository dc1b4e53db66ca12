"""Time conversions, defined once: seconds, nanoseconds, ROS stamps and step indices.

A *stamp* is anything with integer ``sec`` and ``nanosec`` fields: rclpy's
``builtin_interfaces.msg.Time``, a rosbags ``Time``, ``Header.stamp`` or
``Clock.clock``. Functions that make a stamp take its class, so this module
imports nothing from ROS and serves the nodes, the bag layer and the tools.

Rounding is part of the contract (the lockstep graph is bit-equal to the
engine): seconds become nanoseconds by ``round(t_s * 1e9)``; a stamp becomes
seconds as ``sec + nanosec * 1e-9``; a time becomes step ``k`` of a ``dt_s``
grid by ``round(ns / (dt_s * 1e9))``.
"""
from __future__ import annotations

from typing import Any, TypeVar

NS_PER_S = 1_000_000_000

S = TypeVar("S")


def ns_from_s(t_s: float) -> int:
    """``t_s`` [s] as integer nanoseconds, rounded to the nearest."""
    return int(round(float(t_s) * 1e9))


def sec_nanosec(ns: int) -> tuple[int, int]:
    """Integer nanoseconds as ``(sec, nanosec)`` with ``0 <= nanosec < 1e9``."""
    return divmod(int(ns), NS_PER_S)


def stamp_from_ns(ns: int, cls: type[S]) -> S:
    """A stamp of class ``cls`` (e.g. ``builtin_interfaces.msg.Time``) for ``ns``."""
    sec, nanosec = sec_nanosec(ns)
    return cls(sec=sec, nanosec=nanosec)


def stamp_from_s(t_s: float, cls: type[S]) -> S:
    """A stamp of class ``cls`` for ``t_s`` [s], rounded to the nanosecond."""
    return stamp_from_ns(ns_from_s(t_s), cls)


def stamp_ns(stamp: Any) -> int:
    """A stamp as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def stamp_s(stamp: Any) -> float:
    """A stamp in seconds, ``sec + nanosec * 1e-9``."""
    return stamp.sec + stamp.nanosec * 1e-9


def step_of_ns(ns: int, dt_s: float) -> int:
    """The step index ``k`` of time ``ns`` on the ``k * dt_s`` grid (nearest)."""
    return int(round(ns / (dt_s * 1e9)))


def step_of_stamp(stamp: Any, dt_s: float) -> int:
    """The step index of a stamp (lockstep: ``/clock`` and header stamps are ``k * dt_s``)."""
    return step_of_ns(stamp_ns(stamp), dt_s)


def n_steps(duration_s: float, dt_s: float) -> int:
    """Number of plant steps of a run, ``round(duration_s / dt_s)``; step k is at ``t = k dt_s``."""
    return int(round(duration_s / dt_s))
