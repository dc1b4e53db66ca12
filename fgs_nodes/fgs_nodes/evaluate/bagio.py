"""Read a bag with the FGS topics into numpy arrays.

Works on bags written by :mod:`.engine_bag`, by the node graph, or by
``ros2 bag record`` (MCAP or sqlite3): message definitions are taken from the
bag when it carries them, otherwise from the fgs_msgs ``.msg`` files.
Times come from the header stamps (not the log time), in seconds.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .. import topics as _topics

NS, T_ATTITUDE, T_TRUTH = _topics.NS, _topics.ATTITUDE, _topics.PLANT_TRUTH
T_ESTIMATE, T_COMMAND, T_STATE = _topics.ESTIMATE, _topics.FSM_COMMAND, _topics.FSM_STATE
T_SCENARIO = _topics.SCENARIO
centroid_topic = _topics.centroid_topic

SCENARIO_METADATA_KEY = "fgs.scenario_yaml"  # the graph recorder's custom metadata (fgs_nodes.bag.SCENARIO_KEY)


ROLE_NAMES = {0: "active", 1: "passive", 2: "estimator_input", 3: "roll_sensor"}
ROLE_CODES = {v: k for k, v in ROLE_NAMES.items()}
MODE_NAMES = {0: "single", 1: "multi"}


def typestore():
    """The project's rosbags Typestore (:func:`fgs_nodes.bag.typestore`): one definition."""
    from ..bag import typestore as _typestore
    return _typestore()


def stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


@dataclass
class CameraFrames:
    """Every centroid one camera published, arrays of length F."""

    name: str
    camera_id: int
    role: str
    stamp_s: NDArray[np.float64]
    frame_seq: NDArray[np.int64]
    valid: NDArray[np.bool_]
    x_px: NDArray[np.float64]
    y_px: NDArray[np.float64]
    x_mm: NDArray[np.float64]
    y_mm: NDArray[np.float64]
    exposure_s: NDArray[np.float64]


@dataclass
class BagData:
    """The arrays of one bag. Per-step series are sorted by step; empty when the topic is absent."""

    path: Path
    topics: dict[str, int]                      # topic -> message count
    scenario_yaml: str | None
    attitude_step: NDArray[np.int64]
    attitude_t_s: NDArray[np.float64]
    attitude_rad: NDArray[np.float64]           # (K, 3) pitch, cross-pitch, roll
    truth_step: NDArray[np.int64]
    truth_t_s: NDArray[np.float64]
    truth_camera_names: list[str]
    camera_truth_mm: NDArray[np.float64]        # (K, C, 2)
    science_truth_mm: NDArray[np.float64]       # (K, S, 2)
    truth_fsm_rad: NDArray[np.float64]          # (K, 2) tip, tilt used for the trace
    roll_sensor_x_px: NDArray[np.float64]       # (K,)
    estimate_step: NDArray[np.int64]
    estimate_t_s: NDArray[np.float64]
    estimate_mm: NDArray[np.float64]
    estimate_valid: NDArray[np.bool_]
    estimate_mode: str | None
    estimate_inputs: list[str]
    weights: NDArray[np.float64]                # (K, I)
    ages_s: NDArray[np.float64]
    command_step: NDArray[np.int64]
    command_t_s: NDArray[np.float64]
    command_rad: NDArray[np.float64]            # (K, 2) tip, tilt
    integral_mm_s: NDArray[np.float64]
    state_step: NDArray[np.int64]
    state_t_s: NDArray[np.float64]
    fsm_rad: NDArray[np.float64]                # (K, 2) applied tip, tilt
    cameras: dict[str, CameraFrames] = field(default_factory=dict)

    @property
    def has_scenario(self) -> bool:
        return bool(self.scenario_yaml)


def _sorted(steps, *arrays):
    steps = np.asarray(steps, dtype=np.int64)
    order = np.argsort(steps, kind="stable")
    return (steps[order],) + tuple(np.asarray(a)[order] for a in arrays)


def _custom_scenario(path: Path) -> str | None:
    """The scenario YAML from the bag's custom metadata (graph recordings), if any."""
    import yaml
    meta = path / "metadata.yaml" if path.is_dir() else path.parent / "metadata.yaml"
    if not meta.is_file():
        return None
    info = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information", {})
    return (info.get("custom_data") or {}).get(SCENARIO_METADATA_KEY) or None


def read_bag(path: str | os.PathLike, *, progress=None) -> BagData:
    """Read every FGS topic of the rosbag2 folder (or file) ``path``.

    Parameters
    ----------
    path : path of a rosbag2 directory (metadata.yaml + .mcap/.db3)
    progress : callable(float), optional
        Called with the fraction of messages read, about every 10 %.
    """
    from rosbags.highlevel import AnyReader

    path = Path(path)
    att, tru, est, cmd, st = [], [], [], [], []
    cams: dict[str, list] = {}
    cam_meta: dict[str, tuple[int, str]] = {}
    truth_names: list[str] = []
    est_inputs: list[str] = []
    est_mode = None
    scenario_yaml = None
    with AnyReader([path], default_typestore=typestore()) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        wanted = [c for c in reader.connections
                  if c.topic.startswith(NS + "/") and (c.topic in (T_ATTITUDE, T_TRUTH, T_ESTIMATE, T_COMMAND, T_STATE,
                                                                   T_SCENARIO) or c.topic.endswith("/centroid"))]
        total = max(1, sum(c.msgcount for c in wanted))
        done, next_report = 0, 0.1
        for conn, _t, raw in reader.messages(connections=wanted):
            m = reader.deserialize(raw, conn.msgtype)
            topic = conn.topic
            if topic == T_ATTITUDE:
                att.append((m.step, stamp_s(m.header), m.pitch_rad, m.cross_pitch_rad, m.roll_rad))
            elif topic == T_TRUTH:
                if not truth_names:
                    truth_names = list(m.camera_names)
                tru.append((m.step, stamp_s(m.header), m.fsm_tip_rad, m.fsm_tilt_rad, m.roll_sensor_x_px,
                            np.column_stack([m.camera_x_mm, m.camera_y_mm]),
                            np.column_stack([m.science_x_mm, m.science_y_mm])))
            elif topic == T_ESTIMATE:
                if not est_inputs:
                    est_inputs = list(m.camera_names)
                est_mode = MODE_NAMES.get(int(m.mode), str(m.mode))
                est.append((m.step, stamp_s(m.header), m.x_mm, m.y_mm, m.valid,
                            np.asarray(m.weights, float), np.asarray(m.ages_s, float)))
            elif topic == T_COMMAND:
                cmd.append((m.step, stamp_s(m.header), m.tip_rad, m.tilt_rad, m.integral_x_mm_s, m.integral_y_mm_s))
            elif topic == T_STATE:
                st.append((m.step, stamp_s(m.header), m.tip_rad, m.tilt_rad))
            elif topic == T_SCENARIO:
                scenario_yaml = m.data
            else:
                name = topic[len(NS) + 1:-len("/centroid")]
                cam_meta.setdefault(name, (int(m.camera_id), ROLE_NAMES.get(int(m.role), str(m.role))))
                cams.setdefault(name, []).append((stamp_s(m.header), m.frame_seq, m.valid, m.x_px, m.y_px,
                                                  m.x_mm, m.y_mm, m.exposure_s))
            done += 1
            if progress is not None and done / total >= next_report:
                progress(done / total)
                next_report += 0.1

    def cols(rows, n):
        return [np.array([r[i] for r in rows]) for i in range(n)] if rows else [np.zeros(0)] * n

    a = cols(att, 5)
    a_step, a_t, a3 = _sorted(a[0], a[1], np.column_stack(a[2:5]) if att else np.zeros((0, 3)))
    if tru:
        t_step, t_t, t_fsm, t_rsc, t_cam, t_sci = _sorted(
            [r[0] for r in tru], [r[1] for r in tru], [(r[2], r[3]) for r in tru], [r[4] for r in tru],
            np.stack([r[5] for r in tru]), np.stack([r[6] for r in tru]))
    else:
        t_step, t_t, t_fsm, t_rsc = np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 2)), np.zeros(0)
        t_cam, t_sci = np.zeros((0, 0, 2)), np.zeros((0, 0, 2))
    if est:
        e_step, e_t, e_xy, e_valid, e_w, e_age = _sorted(
            [r[0] for r in est], [r[1] for r in est], [(r[2], r[3]) for r in est], [r[4] for r in est],
            np.stack([r[5] for r in est]), np.stack([r[6] for r in est]))
    else:
        e_step, e_t, e_xy, e_valid = np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 2)), np.zeros(0, bool)
        e_w, e_age = np.zeros((0, 0)), np.zeros((0, 0))
    c = cols(cmd, 6)
    c_step, c_t, c_ang, c_int = _sorted(c[0], c[1], np.column_stack(c[2:4]) if cmd else np.zeros((0, 2)),
                                        np.column_stack(c[4:6]) if cmd else np.zeros((0, 2)))
    s = cols(st, 4)
    s_step, s_t, s_ang = _sorted(s[0], s[1], np.column_stack(s[2:4]) if st else np.zeros((0, 2)))
    frames = {}
    for name, rows in cams.items():
        rows.sort(key=lambda r: (r[0], r[1]))
        r = cols(rows, 8)
        cid, role = cam_meta[name]
        frames[name] = CameraFrames(name, cid, role, r[0].astype(float), r[1].astype(np.int64), r[2].astype(bool),
                                    r[3].astype(float), r[4].astype(float), r[5].astype(float), r[6].astype(float),
                                    r[7].astype(float))
    if not scenario_yaml:
        scenario_yaml = _custom_scenario(path)
    return BagData(path, topics, scenario_yaml, a_step, a_t, a3, t_step, t_t, truth_names, t_cam, t_sci, t_fsm,
                   t_rsc, e_step, e_t, e_xy, e_valid.astype(bool), est_mode, est_inputs, e_w, e_age,
                   c_step, c_t, c_ang, c_int, s_step, s_t, s_ang, frames)
