"""A bag's FGS topics as numpy arrays (:func:`read_bag`), for evaluation and the graph tests.

Works on bags written by :func:`~fgs_nodes.bag.write.write_result`, by the node
graph's recorder, or by ``ros2 bag record`` (MCAP or sqlite3). Times come from
the header stamps (not the log time), in seconds; camera readouts are the
engine's :class:`~fgs_nodes.core.engine.CameraRecord`.
"""
from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .. import topics as T
from ..core.camera import ROLES
from ..core.engine import CameraRecord
from ..core.estimator import MODES
from ..core.gate import GateState, LatestRejections, check_sequence
from ..core.timebase import stamp_s
from .read import damage_counts, decoded, read_metadata, topic_infos
from .recover import needs_recovery, one_warning, recover

CENTROID_SUFFIX = '/centroid'
PER_STEP = T.step_topics(roll=True) + (T.SCENARIO,)


@dataclass
class BagData:
    """The arrays of one bag (names as in :class:`~fgs_nodes.core.engine.Result`).

    Per-step series are sorted by step, each topic with its own ``*_step`` (K,) [-]
    and header-stamp ``*_t_s`` (K,) [s]; empty (length 0) when the topic is absent.

    Attributes
    ----------
    path : Path
        The rosbag2 folder.
    topics : dict[str, int]
        Topic -> message count.
    scenario_yaml : str or None
        ``/fgs/scenario``, else the custom metadata's scenario.
    attitude_rad : (K, 3) [rad]
        Pitch, cross-pitch, roll.
    truth_camera_names : list of str
        Column order of ``camera_truth_mm``.
    camera_truth_mm : (K, C, 2) [mm]
    science_truth_mm : (K, S, 2) [mm]
    truth_fsm_rad : (K, 2) [rad]
        Tip, tilt the plant applied.
    roll_sensor_x_px : (K,) [px]
        NaN where the truth has no roll sensor (``roll_sensor_valid`` false on the topic).
    estimate_mm : (K, 2) [mm]
    estimate_valid : (K,) bool
    estimate_mode : str or None
        ``core.estimator.MODES`` name of the last estimate.
    estimate_inputs : list of str
        Column order of ``weights`` and ``ages_s``.
    weights : (K, I) [-]
    ages_s : (K, I) [s]
    estimate_roll_rad : (K,) [rad]
        The estimator's image-roll estimate (0 where ``estimate_roll_valid`` is false; 0 for a bag
        recorded before ``Estimate`` had the field).
    estimate_roll_valid : (K,) bool
    command_rad : (K, 2) [rad]
        FSM command tip, tilt.
    integral_mm_s : (K, 2) [mm s]
    fsm_rad : (K, 2) [rad]
        FSM state tip, tilt (``/fgs/fsm/state``).
    cameras : dict[str, CameraRecord]
        Every centroid per camera, sorted by (stamp, frame_seq); ``step`` is None.
    recovered : str or None
        The bag was cut short and read by recovery (:mod:`fgs_nodes.bag.recover`): what was
        recovered, in one line; None for a complete bag.
    rejections : dict or None
        ``{node: {topic: {reason: n}}}``: what each checking node rejected of what it received
        (its last ``/diagnostics`` status, :mod:`fgs_nodes.core.gate`); None when the bag has no
        ``/diagnostics`` (an engine run: nothing is received).
    skipped : dict
        ``{topic: {reason: n}}``: recorded messages left out of the arrays: a damaged bag's, on any topic
        (``unreadable``, ``undecodable``: :func:`~.read.decoded`), and per-step ones a stray publisher's
        (malformed, non-finite, a repeated or far-jumping step; see ``_screen``).
    parameter_changes : list of dict
        Tunable parameters set during the run, in time order: ``{"t_s", "node", "name", "value"}``
        (``/fgs/parameters/applied``: ``t_s`` is the stamp of the step they apply from).
    gyro_t_s : (J,) [s]
        ``/fgs/gyro/rate`` sample stamps, in time order (empty without a gyro).
    gyro_rate_rad_s : (J, 3) [rad/s]
        Its body rates ``angular_velocity`` (x pitch, y cross-pitch, z roll).
    roll_command_step, roll_command_rad, roll_command_held : (R,) [-], [rad], bool
        ``/fgs/roll/command``: the roll controller's command and whether it was held (empty without a roll
        actuator).
    roll_state_step, roll_state_rad, roll_state_rate_rad_per_s : (R,) [-], [rad], [rad/s]
        ``/fgs/roll/state``: the actuator's applied image roll from step ``roll_state_step`` on (steps 1..K; r_0 is
        ``core.roll.initial_applied_rad``) and its rate over the step before.
    """

    path: Path
    topics: dict[str, int]
    scenario_yaml: str | None
    attitude_step: NDArray[np.int64]            # (K,) [-]
    attitude_t_s: NDArray[np.float64]           # (K,) [s]
    attitude_rad: NDArray[np.float64]           # (K, 3) [rad]
    truth_step: NDArray[np.int64]               # (K,) [-]
    truth_t_s: NDArray[np.float64]              # (K,) [s]
    truth_camera_names: list[str]               # C names
    camera_truth_mm: NDArray[np.float64]        # (K, C, 2) [mm]
    science_truth_mm: NDArray[np.float64]       # (K, S, 2) [mm]
    truth_fsm_rad: NDArray[np.float64]          # (K, 2) [rad]
    roll_sensor_x_px: NDArray[np.float64]       # (K,) [px]
    estimate_step: NDArray[np.int64]            # (K,) [-]
    estimate_t_s: NDArray[np.float64]           # (K,) [s]
    estimate_mm: NDArray[np.float64]            # (K, 2) [mm]
    estimate_valid: NDArray[np.bool_]           # (K,)
    estimate_mode: str | None
    estimate_inputs: list[str]                  # I names
    weights: NDArray[np.float64]                # (K, I) [-]
    ages_s: NDArray[np.float64]                 # (K, I) [s]
    command_step: NDArray[np.int64]             # (K,) [-]
    command_t_s: NDArray[np.float64]            # (K,) [s]
    command_rad: NDArray[np.float64]            # (K, 2) [rad]
    integral_mm_s: NDArray[np.float64]          # (K, 2) [mm s]
    state_step: NDArray[np.int64]               # (K,) [-]
    state_t_s: NDArray[np.float64]              # (K,) [s]
    fsm_rad: NDArray[np.float64]                # (K, 2) [rad]
    cameras: dict[str, CameraRecord] = field(default_factory=dict)
    recovered: str | None = None
    rejections: dict[str, dict[str, dict[str, int]]] | None = None
    skipped: dict[str, dict[str, int]] = field(default_factory=dict)
    parameter_changes: list[dict] = field(default_factory=list)
    estimate_roll_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))   # (K,) [rad]
    estimate_roll_valid: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))  # (K,)
    gyro_t_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))         # (J,) [s]
    gyro_rate_rad_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))  # (J, 3) [rad/s]
    roll_command_step: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))   # (R,) [-]
    roll_command_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))           # (R,) [rad]
    roll_command_held: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))      # (R,)
    roll_state_step: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))     # (R,) [-]
    roll_state_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))             # (R,) [rad]
    roll_state_rate_rad_per_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))  # (R,) [rad/s]

    @property
    def has_scenario(self) -> bool:
        """True when the bag carries the resolved scenario."""
        return bool(self.scenario_yaml)


def _sorted(steps, *arrays):
    steps = np.asarray(steps, dtype=np.int64)
    order = np.argsort(steps, kind="stable")
    return (steps[order],) + tuple(np.asarray(a)[order] for a in arrays)


def _cols(rows, n):
    return [np.array([r[i] for r in rows]) for i in range(n)] if rows else [np.zeros(0)] * n


def _by_step(rows, widths):
    """Rows ``(step, t, *fields)`` -> step, t and one array per field group of ``widths`` (stacked), by step."""
    n = 2 + sum(widths)
    c = _cols(rows, n)
    groups, i = [], 2
    for w in widths:
        groups.append(np.column_stack(c[i:i + w]) if rows else np.zeros((0, w)))
        i += w
    return _sorted(c[0], c[1], *groups)


def _stacked(rows, shapes):
    """Rows ``(step, t, *items)`` whose items are arrays (stacked per item), by step; ``shapes`` when empty."""
    if not rows:
        return (np.zeros(0, np.int64), np.zeros(0)) + tuple(np.zeros(s) for s in shapes)
    items = [np.stack([r[2 + j] for r in rows]) if isinstance(rows[0][2 + j], np.ndarray)
             else np.array([r[2 + j] for r in rows]) for j in range(len(shapes))]
    return _sorted([r[0] for r in rows], [r[1] for r in rows], *items)


def _camera(name, role, rows) -> CameraRecord:
    rows.sort(key=lambda r: (r[0], r[1]))
    r = _cols(rows, 12)
    ids = r[8].astype(np.int64)
    values, n = np.unique(ids, return_counts=True)
    cid = int(values[np.argmax(n)]) if len(ids) else 0  # the camera's own id: its frames' most common one
    return CameraRecord(name, cid, role, stamp_s=r[0].astype(float), frame_seq=r[1].astype(np.int64),
                        valid=r[2].astype(bool), x_px=r[3].astype(float), y_px=r[4].astype(float),
                        x_mm=r[5].astype(float), y_mm=r[6].astype(float), exposure_s=r[7].astype(float),
                        camera_ids=ids, mode=r[9].astype(np.int64), snr=r[10].astype(float), flux_e=r[11].astype(float))


@one_warning
def read_bag(path: str | os.PathLike, *, progress=None) -> BagData:
    """Read every FGS topic of the bag at ``path`` into arrays.

    Parameters
    ----------
    path : path-like
        rosbag2 folder (metadata.yaml + .mcap/.db3), or its data file.
    progress : callable(float), optional
        Called with the fraction of messages read, about every 10 %.

    Returns
    -------
    BagData

    Raises
    ------
    BagError
        Not a bag, or its storage is corrupt. A bag cut short (MCAP without its footer or
        ``metadata.yaml``, even one whose metadata lists more messages) is recovered with a
        warning on stderr, and ``recovered`` says so.
    """
    meta = read_metadata(path)
    reason = needs_recovery(meta.folder)
    recovered = recover(meta.folder, reason=reason).describe() if reason else None
    infos = topic_infos(meta.folder)
    damage: dict = {}
    att, tru, est, cmd, st, rcmd, rst = [], [], [], [], [], [], []
    cams: dict[str, list] = {}
    cam_meta: dict[str, str] = {}  # camera -> role
    scenario_yaml = None
    diag = LatestRejections()
    wanted = [t for t in infos if (t.startswith(T.NS + '/') and (t in PER_STEP or t.endswith(CENTROID_SUFFIX)))
              or t in (T.DIAGNOSTICS, T.APPLIED_PARAMETERS, T.GYRO)]
    gyro: list[tuple] = []
    changes: list[dict] = []
    total = max(1, sum(infos[t].count for t in wanted))
    done, next_report = 0, 0.1
    for _t, topic, m in decoded(meta.folder, topics=wanted, damage=damage):
        if topic == T.ATTITUDE:
            att.append((m.step, stamp_s(m.header.stamp), m.pitch_rad, m.cross_pitch_rad, m.roll_rad))
        elif topic == T.PLANT_TRUTH:
            rsc_ok = getattr(m, 'roll_sensor_valid', math.isfinite(m.roll_sensor_x_px))   # older bags: NaN = none
            tru.append((m.step, stamp_s(m.header.stamp), m.fsm_tip_rad, m.fsm_tilt_rad,
                        m.roll_sensor_x_px if rsc_ok else math.nan,
                        _xy(m.camera_x_mm, m.camera_y_mm), _xy(m.science_x_mm, m.science_y_mm),
                        tuple(m.camera_names)))
        elif topic == T.ESTIMATE:
            est.append((m.step, stamp_s(m.header.stamp), m.x_mm, m.y_mm, m.valid,
                        np.asarray(m.weights, float), np.asarray(m.ages_s, float), tuple(m.camera_names),
                        int(m.mode), float(getattr(m, 'roll_rad', 0.0)), bool(getattr(m, 'roll_valid', False))))
        elif topic == T.FSM_COMMAND:
            cmd.append((m.step, stamp_s(m.header.stamp), m.tip_rad, m.tilt_rad, m.integral_x_mm_s,
                        m.integral_y_mm_s))
        elif topic == T.FSM_STATE:
            st.append((m.step, stamp_s(m.header.stamp), m.tip_rad, m.tilt_rad))
        elif topic == T.ROLL_COMMAND:
            rcmd.append((m.step, stamp_s(m.header.stamp), m.roll_command_rad, bool(m.held)))
        elif topic == T.ROLL_STATE:
            rst.append((m.step, stamp_s(m.header.stamp), m.roll_rad, m.rate_rad_per_s))
        elif topic == T.SCENARIO:
            scenario_yaml = m.data
        elif topic == T.DIAGNOSTICS:
            diag.take(stamp_s(m.header.stamp), m.status)
        elif topic == T.GYRO:
            w = m.angular_velocity
            gyro.append((stamp_s(m.header.stamp), w.x, w.y, w.z))
        elif topic == T.APPLIED_PARAMETERS:
            changes += [{"t_s": stamp_s(m.stamp), "node": m.node, "name": prm.name, "value": _parameter_value(prm.value)}
                        for prm in m.changed_parameters]
        else:
            name = topic[len(T.NS) + 1:-len(CENTROID_SUFFIX)]
            role = ROLES[int(m.role)] if int(m.role) < len(ROLES) else str(m.role)
            cam_meta.setdefault(name, role)
            cams.setdefault(name, []).append((stamp_s(m.header.stamp), m.frame_seq, m.valid, m.x_px, m.y_px,
                                              m.x_mm, m.y_mm, m.exposure_s, int(m.camera_id),
                                              int(getattr(m, 'mode', 0)), float(getattr(m, 'snr', 0.0)),
                                              float(getattr(m, 'flux_e', 0.0))))
        done += 1
        if progress is not None and done / total >= next_report:
            progress(done / total)
            next_report += 0.1

    skipped: dict[str, dict[str, int]] = {t: dict(v) for t, v in damage_counts(damage).items()}
    att = _screen(T.ATTITUDE, att, skipped, finite=(2, 3, 4))
    tru = _screen(T.PLANT_TRUTH, tru, skipped, key=lambda r: (r[5].shape, r[6].shape, r[7]), finite=(2, 3, 5, 6))
    est = _screen(T.ESTIMATE, est, skipped, key=lambda r: (r[5].shape, r[6].shape, r[7], r[8]), finite=(2, 3, 5, 9))
    cmd = _screen(T.FSM_COMMAND, cmd, skipped, finite=(2, 3, 4, 5))
    st = _screen(T.FSM_STATE, st, skipped, finite=(2, 3))
    rcmd = _screen(T.ROLL_COMMAND, rcmd, skipped, finite=(2,))
    rst = _screen(T.ROLL_STATE, rst, skipped, finite=(2, 3))
    truth_names = list(tru[0][7]) if tru else []
    est_inputs = list(est[0][7]) if est else []
    est_mode = (MODES[est[-1][8]] if est[-1][8] < len(MODES) else str(est[-1][8])) if est else None
    a_step, a_t, a_rad = _by_step(att, (3,))
    t_step, t_t, t_fsm, t_rsc, t_cam, t_sci = _stacked(
        [(r[0], r[1], (r[2], r[3]), r[4], r[5], r[6]) for r in tru], ((0, 2), (0,), (0, 0, 2), (0, 0, 2)))
    e_step, e_t, e_xy, e_valid, e_w, e_age, e_roll, e_roll_valid = _stacked(
        [(r[0], r[1], (r[2], r[3]), r[4], r[5], r[6], r[9], r[10]) for r in est],
        ((0, 2), (0,), (0, 0), (0, 0), (0,), (0,)))
    c_step, c_t, c_ang, c_int = _by_step(cmd, (2, 2))
    s_step, s_t, s_ang = _by_step(st, (2,))
    rc_step, _rc_t, rc_rad, rc_held = _by_step(rcmd, (1, 1))
    rs_step, _rs_t, rs_rad, rs_rate = _by_step(rst, (1, 1))
    return BagData(
        path=meta.folder, topics={t: i.count for t, i in infos.items()},
        scenario_yaml=scenario_yaml or meta.scenario_yaml,
        attitude_step=a_step, attitude_t_s=a_t, attitude_rad=a_rad,
        truth_step=t_step, truth_t_s=t_t, truth_camera_names=truth_names, camera_truth_mm=t_cam,
        science_truth_mm=t_sci, truth_fsm_rad=t_fsm, roll_sensor_x_px=t_rsc,
        estimate_step=e_step, estimate_t_s=e_t, estimate_mm=e_xy, estimate_valid=e_valid.astype(bool),
        estimate_mode=est_mode, estimate_inputs=est_inputs, weights=e_w, ages_s=e_age,
        command_step=c_step, command_t_s=c_t, command_rad=c_ang, integral_mm_s=c_int,
        state_step=s_step, state_t_s=s_t, fsm_rad=s_ang,
        cameras={n: _camera(n, cam_meta[n], rows) for n, rows in cams.items()}, recovered=recovered,
        rejections=diag.counts() if T.DIAGNOSTICS in infos else None, skipped=skipped,
        parameter_changes=sorted(changes, key=lambda c: c["t_s"]),
        estimate_roll_rad=e_roll.astype(float), estimate_roll_valid=e_roll_valid.astype(bool),
        gyro_t_s=np.array([g[0] for g in sorted(gyro)], dtype=float),
        gyro_rate_rad_s=np.array([g[1:] for g in sorted(gyro)], dtype=float).reshape(-1, 3),
        roll_command_step=rc_step, roll_command_rad=rc_rad[:, 0].astype(float),
        roll_command_held=rc_held[:, 0].astype(bool), roll_state_step=rs_step,
        roll_state_rad=rs_rad[:, 0].astype(float), roll_state_rate_rad_per_s=rs_rate[:, 0].astype(float))


_VALUE_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value", 5: "byte_array_value",
                 6: "bool_array_value", 7: "integer_array_value", 8: "double_array_value", 9: "string_array_value"}


def _parameter_value(v):
    """An ``rcl_interfaces/ParameterValue`` as a plain JSON-ready value (None when not set)."""
    f = _VALUE_FIELDS.get(int(v.type))
    if f is None:
        return None
    x = getattr(v, f)
    return [y.item() if hasattr(y, "item") else y for y in x] if f.endswith("array_value") else (
        x.item() if hasattr(x, "item") else x)


def _xy(x, y) -> np.ndarray:
    """``(N, 2)`` from two lists; lists of unequal length give an ``(N, 0)``-shaped misfit (malformed)."""
    return np.column_stack([x, y]) if len(x) == len(y) else np.zeros((max(len(x), len(y)), 0))


def _all_finite(rows: list, fields) -> np.ndarray:
    """Per row, whether every value at the indices ``fields`` is finite (a field is a number or an array of the
    same shape in every row: one array operation a field; rows of other shapes are checked one by one)."""
    ok = np.ones(len(rows), bool)
    for i in fields:
        try:
            a = np.asarray([r[i] for r in rows], dtype=float)
        except (ValueError, TypeError):   # ragged (a malformed row's lengths) or not numbers: row by row
            ok &= np.array([bool(np.isfinite(r[i]).all()) for r in rows], bool)
            continue
        ok &= np.isfinite(a.reshape(len(rows), -1)).all(axis=1)
    return ok


def _screen(topic: str, rows: list, skipped: dict, *, key=None, finite=()) -> list:
    """The rows ``(step, t, *fields)`` of a per-step topic that a reader can trust, sorted by step.

    A bag holds what was on the wire, a stray publisher's messages too. Dropped, and counted in
    ``skipped[topic][reason]`` (:data:`fgs_nodes.core.gate.REASONS`): ``malformed`` (array lengths or
    camera names, ``key``, other than most of the topic's messages), ``non_finite`` (a field at an
    index in ``finite``), and by :func:`~fgs_nodes.core.gate.check_sequence` in step order from the
    first step its successor follows: ``seq_repeat`` (a step recorded twice: the first is kept) and
    ``seq_jump`` (further past the last kept step than the topic has messages, plus
    ``topics.MAX_STEP_GAP``: a recording's real gaps are never that long).
    """
    bad: dict[str, int] = {}
    if key is not None and rows:
        keys = [key(r) for r in rows]
        common = Counter(keys).most_common(1)[0][0]
        bad["malformed"] = sum(k != common for k in keys)
        rows = [r for r, k in zip(rows, keys) if k == common]
    if finite and rows:
        n = len(rows)
        rows = [r for r, ok in zip(rows, _all_finite(rows, finite)) if ok]
        bad["non_finite"] = n - len(rows)
    rows.sort(key=lambda r: r[0])
    steps = {r[0] for r in rows}
    follow = [k for k in steps if k + 1 in steps]
    state = GateState(last_seq=(min(follow) if follow else min(steps, default=0)) - 1)
    gap = len(rows) + T.MAX_STEP_GAP  # a real run's steps jump at most by what was lost, never past this
    kept = []
    for r in rows:
        reason, new = check_sequence(state, r[0], gap)
        if reason is None:
            state = new
            kept.append(r)
        else:
            bad[reason] = bad.get(reason, 0) + 1
    bad = {r: n for r, n in sorted({**skipped.get(topic, {}), **bad}.items()) if n}
    if bad:
        skipped[topic] = bad
    return kept


@one_warning
def read_rejections(path: str | os.PathLike) -> dict[str, dict[str, dict[str, int]]] | None:
    """Only :attr:`BagData.rejections` of the bag at ``path`` (reads /diagnostics alone: cheap on a long run)."""
    meta = read_metadata(path)
    reason = needs_recovery(meta.folder)
    if reason:
        recover(meta.folder, reason=reason)
    infos = topic_infos(meta.folder)
    if T.DIAGNOSTICS not in infos:
        return None
    diag = LatestRejections()
    for _t, _topic, m in decoded(meta.folder, topics=[T.DIAGNOSTICS]):
        diag.take(stamp_s(m.header.stamp), m.status)
    return diag.counts()
