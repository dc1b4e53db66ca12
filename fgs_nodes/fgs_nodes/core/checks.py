"""Rules across the parameters of one node, defined once (the schema checks each value alone).

:func:`node_problems` is applied by the scenario loader to every node block and
by every node to its own ROS parameters, so a scenario file, ``fgs run``,
``ros2 launch`` and a node started by hand refuse the same things:

* a camera faster than the loop (``rate_hz`` above ``1/dt_s``), or whose rate
  draws can never pass ``min_rate_hz``; star-loss intervals that are not
  ordered start/end pairs; a photometric camera (``noise_model: photometric``)
  with a key it needs left unset, a region of interest larger than its
  detector, or a mean rate above what its exposure and ROI readout allow
  (:func:`fgs_nodes.core.photometry.problems`); guiding modes or flux events on a
  camera that is not photometric, flux events that are not ordered, disjoint
  ``[t_start, t_end, factor]`` triples with factors > 0;
* an estimator whose ``weights`` do not pair with ``inputs``, sum to zero
  (the loop would never close) or whose ``active_camera`` is not an input;
  a ``max_age_s`` that a normal frame interval of an input (up to
  ``1/min_rate_hz``) could exceed (the input would drop out while its star is there);
  a rigid-body or Kalman estimator with a roll-sensor input (not on the focal
  plane: its centroid is no image displacement at its position);
* a gyro taking more than ``gyro.MAX_SAMPLES_PER_STEP`` samples per plant step
  (the lockstep QoS depth of its topic is sized for that);
* disturbance mode and PSD lists that do not pair up;
* a roll-sensor camera without ``rsc_arcsec_per_px``;
* a focal-plane point (camera centre or science star) at or beyond ``d``
  (``fsm_to_focal_plane_mm``) from the boresight: a field angle of 45 degrees
  or more at the fold mirror, which no ray through the FSM reaches; grid
  layouts with a zero extent; a custom layout with unequal lists.
"""
from __future__ import annotations

import math
from typing import Mapping

from .disturbance import AXES
from .gyro import MAX_SAMPLES_PER_STEP
from .optics import science_layout_mm
from .photometry import problems as photometric_problems

Problem = tuple[str, str]  # (parameter name, what is wrong)


def _camera(p: Mapping) -> list[Problem]:
    out = []
    loop_hz = 1.0 / p["dt_s"]
    if p["rate_hz"] > loop_hz * (1 + 1e-12):
        out.append(("rate_hz", f"{p['rate_hz']:g} Hz is above the loop rate 1/dt_s = {loop_hz:g} Hz "
                               "(a camera reads out at most once per step)"))
    if p["rate_hz"] < p["min_rate_hz"]:
        out.append(("min_rate_hz", f"{p['min_rate_hz']:g} Hz is above the mean rate rate_hz = {p['rate_hz']:g} Hz "
                                   "(rate draws below min_rate_hz are redrawn)"))
    lost = list(p["star_lost_intervals_s"])
    if len(lost) % 2 or any(not a < b for a, b in zip(lost[0::2], lost[1::2])) or lost != sorted(lost):
        out.append(("star_lost_intervals_s", f"expected ordered start/end pairs [t0, t1, t2, t3, ...] with each "
                                             f"start < end, got {lost}"))
    if p["noise_model"] == "photometric":
        out += photometric_problems(p)
    else:
        for key in ("guiding_modes", "flux_events"):
            if p[key]:
                out.append((key, f"needs noise_model: photometric (the guider's modes and a star's flux changes "
                                 f"act on the frame's measured SNR and flux), got noise_model {p['noise_model']}"))
    ev = list(p["flux_events"])
    starts, ends, factors = ev[0::3], ev[1::3], ev[2::3]
    if len(ev) % 3 or any(not a < b for a, b in zip(starts, ends)) or starts != sorted(starts) \
            or any(b > a for b, a in zip(ends, starts[1:])) or any(not f > 0 for f in factors):
        out.append(("flux_events", f"expected triples [t_start_s, t_end_s, factor, ...] with t_start < t_end, "
                                   f"the intervals in order and not overlapping, and each factor > 0, got {ev}"))
    return out


def _estimator(p: Mapping, cameras: Mapping[str, Mapping] | None) -> list[Problem]:
    out = []
    inputs, weights = list(p["inputs"]), list(p["weights"])
    if not inputs or len(set(inputs)) != len(inputs):
        out.append(("inputs", f"expected a non-empty list of distinct cameras, got {inputs}"))
    if len(weights) != len(inputs):
        out.append(("weights", f"expected {len(inputs)} values, one per input"))
    elif not sum(weights) > 0:
        out.append(("weights", f"expected a positive sum, got {weights} (no input would ever count)"))
    if p["active_camera"] not in inputs:
        out.append(("active_camera", f"expected one of inputs {inputs}, got {p['active_camera']!r}"))
    for name in inputs:
        c = (cameras or {}).get(name)
        if c is not None and c.get("role") == "roll_sensor":   # it reads the boresight roll, not a star
            if p["mode"] in ("rigid", "kalman"):
                out.append(("inputs", f"{name} is a roll_sensor, not on the focal plane: mode {p['mode']} fits "
                                      "focal-plane displacements at the inputs' positions"))
            elif p["mode"] == "multi":
                out.append(("inputs", f"{name} is a roll_sensor, not on the focal plane: mode multi would fuse its "
                                      "roll reading with the guide stars' displacements (leave it out of inputs; "
                                      "it is recorded either way)"))
            elif name == p["active_camera"]:   # single-star: a passive input is only observed
                out.append(("active_camera", f"{name} is a roll_sensor, not on the focal plane: single-star mode "
                                             "would steer the FSM on its roll reading"))
        if c is not None and p["max_age_s"] <= 1.0 / c["min_rate_hz"]:
            out.append(("max_age_s", f"{p['max_age_s']:g} s is not above {name}'s longest frame interval "
                                     f"1/min_rate_hz = {1.0 / c['min_rate_hz']:g} s (the input would drop out "
                                     "while its star is there)"))
    return out


def _gyro(p: Mapping) -> list[Problem]:
    n = p["rate_hz"] * p["dt_s"]
    if n > MAX_SAMPLES_PER_STEP * (1 + 1e-12):
        return [("rate_hz", f"{p['rate_hz']:g} Hz is {n:g} samples per plant step of dt_s = {p['dt_s']:g} s "
                            f"(expected at most {MAX_SAMPLES_PER_STEP}: the lockstep topic's depth is sized for it)")]
    return []


def _disturbance(p: Mapping) -> list[Problem]:
    out = []
    for ax in AXES:
        n = len(p[f"{ax}_amplitudes_arcsec"])
        if len(p[f"{ax}_frequencies_hz"]) != n or (not p["random_phases"] and len(p[f"{ax}_phases_rad"]) != n):
            out.append((f"{ax}_*", f"amplitudes, frequencies and phases must have the same length ({n})"))
        if len(p[f"{ax}_psd_frequencies_hz"]) != len(p[f"{ax}_psd_arcsec2_per_hz"]):
            out.append((f"{ax}_psd_*", "frequencies and values must pair up"))
    return out


def _optics(p: Mapping, cameras: Mapping[str, Mapping] | None) -> list[Problem]:
    out = []
    d = p["fsm_to_focal_plane_mm"]
    layout = p["science_layout"]
    if layout == "custom":
        if not p["science_x_mm"] or len(p["science_x_mm"]) != len(p["science_y_mm"]):
            return [("science_x_mm/science_y_mm", "custom layout needs equal, non-empty lists")]
    else:
        for key in ("science_extent_x_mm", "science_extent_y_mm"):
            if not p[key] > 0:
                out.append((key, f"expected > 0 for the {layout} layout, got {p[key]!r}"))
        if out:
            return out
    sci = science_layout_mm(layout, p["science_extent_x_mm"], p["science_extent_y_mm"], p["science_x_mm"],
                            p["science_y_mm"])
    r = max(math.hypot(x, y) for x, y in sci)
    if r >= d:
        out.append(("science_x_mm" if layout == "custom" else "science_extent_x_mm",
                    f"a science star lies {r:g} mm from the boresight, at or beyond fsm_to_focal_plane_mm = {d:g} mm "
                    "(field angle >= 45 deg at the fold mirror): not on this focal plane"))
    for name, c in (cameras or {}).items():
        if c.get("role") == "roll_sensor":
            if not p["rsc_arcsec_per_px"] >= 0.01:
                out.append(("rsc_arcsec_per_px", f"expected 0.01 to 1000: camera {name} is a roll_sensor (it sees "
                                                 f"roll through this scale), got {p['rsc_arcsec_per_px']!r}"))
            continue  # the RSC is not on the science focal plane
        rc = math.hypot(c["position_x_mm"], c["position_y_mm"])
        if rc >= d:
            out.append((f"{name}.position_*_mm", f"camera centre {rc:g} mm from the boresight, at or beyond "
                                                 f"fsm_to_focal_plane_mm = {d:g} mm (field angle >= 45 deg at the "
                                                 "fold mirror): not on this focal plane"))
    return out


def node_problems(node_type: str, p: Mapping, *, cameras: Mapping[str, Mapping] | None = None) -> list[Problem]:
    """What is wrong across the parameters ``p`` of a ``node_type`` node (each value already checked).

    Parameters
    ----------
    node_type : str
        A key of ``params.SCHEMA``.
    p : mapping
        The node's parameters (with the scenario settings it receives, e.g. ``dt_s``).
    cameras : mapping, optional
        ``optics_plant`` and ``estimator``: ``{name: camera block}`` of the cameras (positions, frame rates).

    Returns
    -------
    list of (str, str)
        ``(parameter, message)`` pairs; empty when the node's parameters are consistent.
    """
    if node_type == "fsc_camera":
        return _camera(p)
    if node_type == "estimator":
        return _estimator(p, cameras)
    if node_type == "disturbance":
        return _disturbance(p)
    if node_type == "gyro":
        return _gyro(p)
    if node_type == "optics_plant":
        return _optics(p, cameras)
    return []
