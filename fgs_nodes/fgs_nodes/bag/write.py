"""Writing a bag: :class:`BagWriter`, the one writer (rosbag2 folder, MCAP storage, format version 9).

Used by the graph's recorder and the HIL driver (raw CDR bytes as received)
and by :func:`write_result`, which records an in-process reference-engine run
in the node graph's topic format (``fgs engine-record``), so it can be
evaluated like any recording. :class:`FgsMessages` builds every message from
plain values, for :func:`write_result` and ``fgs import`` alike.
"""
from __future__ import annotations

import os
import shutil
import struct
import time
from pathlib import Path

import numpy as np

from .. import topics as T
from ..core.camera import ROLE_CODES
from ..core.estimator import MODE_CODES
from ..core.timebase import ns_from_s, stamp_from_ns
from .metadata import SCENARIO_KEY, SEED_KEY, TIME_MODE_KEY
from .typestore import typestore


_MESSAGE_HEAD = struct.Struct('<BQHIQQ')   # MCAP Message record: opcode, length; channel, sequence, log, publish time
_CHUNK_BYTES = 2 ** 20                      # rosbags closes a chunk past 1 MiB


def _inline_write_ok(w) -> bool:
    """Whether :meth:`BagWriter._append` may stand in for ``w.write``: rosbags 0.11's MCAP storage writer, no
    per-message compression."""
    from rosbags.rosbag2.enums import CompressionMode
    from rosbags.rosbag2.storage_mcap import McapWriter
    return (type(w.storage) is McapWriter and w.compression_mode != CompressionMode.MESSAGE
            and all(hasattr(w.storage, a) for a in ('message_start_time', 'message_end_time', 'channel_stats', 'chunk'))
            and all(hasattr(w, a) for a in ('counts', 'min_timestamp', 'max_timestamp')))


class BagWriter:
    """A new rosbag2 bag folder (MCAP storage) written message by message.

    Parameters
    ----------
    path : path-like
        Folder to create; its parent is created if needed.
    topics : dict[str, str]
        ``{topic: 'pkg/msg/Type'}``, one connection each, in this order.
    scenario_yaml : str, optional
        Resolved scenario, stored as custom metadata (:data:`~fgs_nodes.bag.metadata.SCENARIO_KEY`).
    seed : int, optional
        Scenario seed, stored as custom metadata.
    time_mode : str, optional
        ``'lockstep'`` / ``'realtime'``, stored as custom metadata.
    overwrite : bool
        Replace an existing ``path`` (default: an existing path is an error).
    flush_s : float, optional
        [s] Crash safety (the recorder: 1 s). The pending MCAP chunk is closed, written and
        fsynced (:meth:`flush`) as soon as one topic's unflushed messages span ``flush_s`` of
        log time or the oldest of them was written ``flush_s`` of wall time ago (checked on
        every write and by :meth:`flush_if_due`), so a SIGKILL loses at most about ``flush_s``
        of each topic's messages and the rest is recoverable (:mod:`fgs_nodes.bag.recover`). None (default): rosbags' own 1 MiB
        chunks, flushed only by :meth:`close` (the bytes of engine-written bags stay as they were).
    fsync : bool
        With ``flush_s``: fsync the file after each flush and on close (default True).

    Raises
    ------
    FileExistsError
        ``path`` exists and ``overwrite`` is False.
    OSError
        From :meth:`write`, :meth:`flush` or :meth:`close` when the disk is full or the folder
        read-only: the writer is then closed (``failed`` holds the error) without writing
        anything more, so the file holds the chunks flushed before (recoverable).

    Notes
    -----
    ``metadata.yaml`` is written by :meth:`close` (also on leaving a ``with`` block);
    ``counts`` holds the messages written per topic, ``flushes`` the flushes so far.
    """

    def __init__(self, path, topics: dict[str, str], *, scenario_yaml: str = '', seed: int | None = None,
                 time_mode: str = '', overwrite: bool = False, flush_s: float | None = None,
                 fsync: bool = True):
        from rosbags.rosbag2 import StoragePlugin, Writer
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise FileExistsError(f'{self.path}: exists (use overwrite)')
            shutil.rmtree(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.typestore = typestore()
        self._w = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        for key, value in ((SCENARIO_KEY, scenario_yaml), (SEED_KEY, '' if seed is None else str(seed)),
                           (TIME_MODE_KEY, time_mode)):
            if value:
                self._w.set_custom_data(key, value)
        self._w.open()
        self.types = dict(topics)
        self._conns = {t: self._w.add_connection(t, ty, typestore=self.typestore) for t, ty in topics.items()}
        self.counts = {t: 0 for t in topics}
        self._fast = _inline_write_ok(self._w)
        self._open = True
        self.failed: OSError | None = None
        self.flushes = 0
        self._flush_s = None if flush_s is None else float(flush_s)
        self._flush_ns = None if flush_s is None else int(float(flush_s) * 1e9)
        self._fsync = fsync
        self._durable = 0              # [bytes] file size after the last successful flush
        self._pending_wall = None      # time.monotonic() of the oldest unflushed message
        self._first: dict[str, int] = {}   # [ns] per topic, log time of its oldest unflushed message
        if self._flush_s is not None:
            self.flush()               # the file header is on disk from the start

    def write(self, topic: str, timestamp_ns: int, raw: bytes) -> None:
        """Append raw CDR bytes to ``topic`` with log time ``timestamp_ns`` [ns] (flushes when due)."""
        t = int(timestamp_ns)
        try:
            self._append(self._conns[topic], t, raw)
        except OSError as exc:
            self._fail(exc)
            raise
        self.counts[topic] += 1
        if self._flush_ns is not None:
            if self._pending_wall is None:
                self._pending_wall = time.monotonic()
            first = self._first.setdefault(topic, t)
            if abs(t - first) >= self._flush_ns or time.monotonic() - self._pending_wall >= self._flush_s:
                self.flush()

    def _append(self, conn, t: int, raw) -> None:
        """rosbags' ``Writer.write`` + ``McapWriter.write`` for uncompressed-per-message MCAP, inlined: the same
        bytes (tests/bag/test_bag_write.py compares the files), a fifth of the CPU (a lockstep recorder writes about
        ten messages per step; rosbags checks the connection against a list of dataclasses and builds each record
        in a BytesIO of its own). Anything else goes through rosbags."""
        w = self._w
        st = w.storage
        if not self._fast:
            w.write(conn, t, raw)
            return
        if t < st.message_start_time:
            st.message_start_time = t
        if t > st.message_end_time:
            st.message_end_time = t
        cid = conn.id
        st.channel_stats[cid] += 1
        ch = st.chunk
        if t < ch.message_start_time:
            ch.message_start_time = t
        if t > ch.message_end_time:
            ch.message_end_time = t
        bio = ch.bio
        ch.msgs[cid].append((t, bio.tell()))
        bio.write(_MESSAGE_HEAD.pack(0x05, 22 + len(raw), cid, 0, t, t))
        bio.write(raw)
        w.counts[cid] += 1
        if t < w.min_timestamp:
            w.min_timestamp = t
        if t > w.max_timestamp:
            w.max_timestamp = t
        if bio.tell() > _CHUNK_BYTES:
            st.close_chunk()

    def flush_if_due(self) -> bool:
        """Flush if the oldest unflushed message was written ``flush_s`` ago (for a periodic timer)."""
        if (self._open and self._flush_s is not None and self._pending_wall is not None
                and time.monotonic() - self._pending_wall >= self._flush_s):
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the pending MCAP chunk (if it holds messages), write it out and fsync.

        Uses rosbags' MCAP storage writer (``close_chunk`` and its file object); a chunk
        holds the schemas and channels first, the rest only messages, each indexed in the
        summary on :meth:`close`.
        """
        storage = getattr(self._w, 'storage', None)
        if not self._open or storage is None:
            return
        try:
            if storage.chunk.msgs:
                storage.close_chunk()
            storage.bio.flush()
            if self._fsync:
                os.fsync(storage.bio.fileno())
        except OSError as exc:
            self._fail(exc)
            raise
        self._durable = storage.bio.tell()
        self._pending_wall = None
        self._first.clear()
        self.flushes += 1

    def _fail(self, exc: OSError) -> None:
        """Stop writing after an I/O error: close the file without the summary (no more bytes) and,
        when flushing, cut it back to the end of the last flushed chunk (the partial record after
        it is useless, and on a full disk this gives the space back to the run's logs)."""
        self.failed = exc
        self._open = False
        storage = getattr(self._w, 'storage', None)
        self._w.storage = None
        if storage is not None:
            try:
                storage.bio.close()
            except OSError:
                pass
            if self._durable:
                try:
                    os.truncate(storage.path, self._durable)
                except OSError:
                    pass

    def write_msg(self, topic: str, timestamp_ns: int, msg) -> None:
        """Serialise the rosbags message ``msg`` (of the topic's type) and append it."""
        self.write(topic, timestamp_ns, self.typestore.serialize_cdr(msg, self.types[topic]))

    @property
    def is_open(self) -> bool:
        """False once :meth:`close` ran."""
        return self._open

    def close(self) -> None:
        """Finalise the bag (index and ``metadata.yaml``); later calls do nothing.

        Raises
        ------
        OSError
            The summary or ``metadata.yaml`` could not be written (the data chunks stay
            recoverable).
        """
        if self._open:
            storage = self._w.storage
            try:
                self._w.close()
            except OSError as exc:
                self._w.storage = storage
                self._fail(exc)
                raise
            self._open = False
            if self._flush_s is not None and self._fsync:
                for p in (storage.path, self.path / 'metadata.yaml'):
                    try:
                        fd = os.open(str(p), os.O_RDONLY)
                        try:
                            os.fsync(fd)
                        finally:
                            os.close(fd)
                    except OSError:
                        pass
                from .files import fsync_dir
                fsync_dir(self.path)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


FRAME_IDS = {T.ATTITUDE: 'gondola', T.PLANT_TRUTH: 'focal_plane', T.ESTIMATE: 'focal_plane',
             T.FSM_COMMAND: 'fsm', T.FSM_STATE: 'fsm', T.GYRO: 'gondola', T.ROLL_COMMAND: 'roll_actuator',
             T.ROLL_STATE: 'roll_actuator'}


def _f64(a):
    return np.ascontiguousarray(a, dtype=np.float64)


class FgsMessages:
    """The project's messages built from plain values, defined once (:func:`write_result`, ``fgs import``).

    Each method returns a rosbags message of the topic's type (:data:`fgs_nodes.topics.MSG_TYPES`) with
    the header stamp ``ns`` [ns] and the frame id of :data:`FRAME_IDS` (a centroid: its camera's name).

    Parameters
    ----------
    ts : Typestore, optional
        Default: the shared :func:`~fgs_nodes.bag.typestore.typestore`.
    """

    def __init__(self, ts=None):
        self.M = (ts if ts is not None else typestore()).types
        self.Time = self.M['builtin_interfaces/msg/Time']

    def header(self, ns: int, frame: str):
        """``std_msgs/Header`` stamped ``ns`` [ns] in ``frame``."""
        return self.M['std_msgs/msg/Header'](stamp=stamp_from_ns(ns, self.Time), frame_id=frame)

    def scenario(self, text: str):
        """``/fgs/scenario``: the resolved scenario YAML."""
        return self.M['std_msgs/msg/String'](data=text)

    def attitude(self, ns: int, step: int, pitch_rad: float, cross_pitch_rad: float, roll_rad: float):
        """``fgs_msgs/Attitude`` [rad]."""
        return self.M['fgs_msgs/msg/Attitude'](
            header=self.header(ns, FRAME_IDS[T.ATTITUDE]), step=step, pitch_rad=float(pitch_rad),
            cross_pitch_rad=float(cross_pitch_rad), roll_rad=float(roll_rad))

    def plant_truth(self, ns: int, step: int, fsm_tip_rad: float, fsm_tilt_rad: float, camera_names,
                    camera_mm, science_mm, roll_sensor_x_px: float | None):
        """``fgs_msgs/PlantTruth``; ``camera_mm`` (C, 2) and ``science_mm`` (S, 2) [mm]; ``roll_sensor_x_px``
        None without a roll star camera (0 and ``roll_sensor_valid`` false on the topic)."""
        return self.M['fgs_msgs/msg/PlantTruth'](
            header=self.header(ns, FRAME_IDS[T.PLANT_TRUTH]), step=step, fsm_tip_rad=float(fsm_tip_rad),
            fsm_tilt_rad=float(fsm_tilt_rad), camera_names=camera_names,
            camera_x_mm=_f64(camera_mm[:, 0]), camera_y_mm=_f64(camera_mm[:, 1]),
            science_x_mm=_f64(science_mm[:, 0]), science_y_mm=_f64(science_mm[:, 1]),
            roll_sensor_x_px=0.0 if roll_sensor_x_px is None else float(roll_sensor_x_px),
            roll_sensor_valid=roll_sensor_x_px is not None)

    def centroid(self, ns: int, camera: str, camera_id: int, role: int, frame_seq: int, valid: bool,
                 x_px: float, y_px: float, x_mm: float, y_mm: float, exposure_start_ns: int, exposure_s: float,
                 mode: int = 0, snr: float = 0.0, flux_e: float = 0.0):
        """``fgs_msgs/Centroid`` read out at ``ns`` by ``camera`` (its frame id); ``role`` a ``ROLE_*`` code,
        ``mode`` a ``MODE_*`` code (TRACK by default)."""
        return self.M['fgs_msgs/msg/Centroid'](
            header=self.header(ns, camera), camera_id=camera_id, role=role,
            frame_seq=int(frame_seq), valid=bool(valid), x_px=float(x_px),
            y_px=float(y_px), x_mm=float(x_mm), y_mm=float(y_mm),
            exposure_start=stamp_from_ns(exposure_start_ns, self.Time), exposure_s=float(exposure_s),
            mode=int(mode), snr=float(snr), flux_e=float(flux_e))

    def estimate(self, ns: int, step: int, mode: int, valid: bool, x_mm: float, y_mm: float, camera_names,
                 weights, ages_s, roll_rad: float, roll_valid: bool):
        """``fgs_msgs/Estimate``; ``mode`` a ``MODE_*`` code."""
        return self.M['fgs_msgs/msg/Estimate'](
            header=self.header(ns, FRAME_IDS[T.ESTIMATE]), step=step, mode=mode,
            valid=bool(valid), x_mm=float(x_mm), y_mm=float(y_mm), camera_names=camera_names,
            weights=_f64(weights), ages_s=_f64(ages_s), roll_rad=float(roll_rad), roll_valid=bool(roll_valid))

    def fsm_command(self, ns: int, step: int, tip_rad: float, tilt_rad: float, integral_x_mm_s: float,
                    integral_y_mm_s: float):
        """``fgs_msgs/FsmCommand`` [rad], integrator states [mm s]."""
        return self.M['fgs_msgs/msg/FsmCommand'](
            header=self.header(ns, FRAME_IDS[T.FSM_COMMAND]), step=step, tip_rad=float(tip_rad),
            tilt_rad=float(tilt_rad), integral_x_mm_s=float(integral_x_mm_s),
            integral_y_mm_s=float(integral_y_mm_s))

    def fsm_state(self, ns: int, step: int, tip_rad: float, tilt_rad: float):
        """``fgs_msgs/FsmState`` [rad]."""
        return self.M['fgs_msgs/msg/FsmState'](
            header=self.header(ns, FRAME_IDS[T.FSM_STATE]), step=step, tip_rad=float(tip_rad),
            tilt_rad=float(tilt_rad))

    def roll_command(self, ns: int, step: int, roll_command_rad: float, roll_error_rad: float, integral_rad_s: float,
                     held: bool):
        """``fgs_msgs/RollCommand`` [rad], integrator state [rad s]."""
        return self.M['fgs_msgs/msg/RollCommand'](
            header=self.header(ns, FRAME_IDS[T.ROLL_COMMAND]), step=step, roll_command_rad=float(roll_command_rad),
            roll_error_rad=float(roll_error_rad), integral_rad_s=float(integral_rad_s), held=bool(held))

    def roll_state(self, ns: int, step: int, roll_rad: float, position_rad: float, rate_rad_per_s: float):
        """``fgs_msgs/RollState`` [rad], [rad/s]."""
        return self.M['fgs_msgs/msg/RollState'](
            header=self.header(ns, FRAME_IDS[T.ROLL_STATE]), step=step, roll_rad=float(roll_rad),
            position_rad=float(position_rad), rate_rad_per_s=float(rate_rad_per_s))

    def gyro(self, ns: int, pitch_rate_rad_s: float, cross_pitch_rate_rad_s: float, roll_rate_rad_s: float):
        """``sensor_msgs/Imu`` on :data:`~fgs_nodes.topics.GYRO`: body rates about +x, +y, +z [rad/s] in
        ``angular_velocity`` (covariance all 0: unknown); no orientation and no acceleration (their
        covariances' first element -1, the message's convention for "not provided")."""
        M = self.M
        unknown = np.zeros(9)
        absent = np.zeros(9)
        absent[0] = -1.0
        return M['sensor_msgs/msg/Imu'](
            header=self.header(ns, FRAME_IDS[T.GYRO]),
            orientation=M['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=absent,
            angular_velocity=M['geometry_msgs/msg/Vector3'](x=float(pitch_rate_rad_s),
                                                            y=float(cross_pitch_rate_rad_s),
                                                            z=float(roll_rate_rad_s)),
            angular_velocity_covariance=unknown,
            linear_acceleration=M['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
            linear_acceleration_covariance=absent.copy())


def write_result(result, path, *, overwrite: bool = False, include_scenario: bool = True, progress=None) -> Path:
    """Write a reference-engine run to the rosbag2 folder ``path``, as the node graph would record it.

    Header stamps and log times are the step times ``t_s`` (readout times for centroids)
    rounded to the nanosecond; ``/fgs/scenario`` is at log time 0.

    Parameters
    ----------
    result : fgs_nodes.core.engine.Result
    path : path-like
        Output folder (must not exist unless ``overwrite``).
    overwrite : bool
        Replace an existing folder.
    include_scenario : bool
        Publish the resolved scenario on ``/fgs/scenario`` and store it (and the seed) as
        custom metadata; False mimics a foreign bag.
    progress : callable(float), optional
        Called with the fraction of steps written, about every 10 %.

    Returns
    -------
    Path
        ``path``.
    """
    from ..core.model import camera_params, estimator_params
    sc = result.scenario
    names = list(sc.cameras)
    recs = [result.cameras[n] for n in names]
    ep = estimator_params(sc)
    topics = ({T.SCENARIO: T.MSG_TYPES[T.SCENARIO]} if include_scenario else {})
    topics.update({T.ATTITUDE: T.MSG_TYPES[T.ATTITUDE], T.PLANT_TRUTH: T.MSG_TYPES[T.PLANT_TRUTH]})
    topics.update({T.centroid_topic(n): T.CENTROID_TYPE for n in names})
    topics.update({t: T.MSG_TYPES[t] for t in (T.ESTIMATE, T.FSM_COMMAND, T.FSM_STATE)})
    gyro_ns = [ns_from_s(t) for t in getattr(result, 'gyro_t_s', ())]   # a scenario with a gyro: its samples
    if gyro_ns:
        from ..core.gyro import GyroParams
        topics[T.GYRO] = T.MSG_TYPES[T.GYRO]
        gyro_var = GyroParams.from_params(sc.nodes['gyro']).sample_sigma_rad_per_s ** 2
        gyro_cov = np.diag([gyro_var] * 3).reshape(9)   # as the gyro node publishes it
        j = 0
    roll = len(getattr(result, 'roll_actuator_rad', ())) > 0   # a roll actuator: its command and applied angle
    if roll:
        from ..core.model import roll_actuator_params
        from ..core.roll import roll_error_rad
        rp = roll_actuator_params(sc)
        topics.update({t: T.MSG_TYPES[t] for t in T.ROLL_TOPICS})
    fm = FgsMessages()

    rsc = [i for i, r in enumerate(recs) if r.role == 'roll_sensor']
    rsc_pixel_mm = {c.name: c.pixel_mm for c in camera_params(sc)}[names[rsc[0]]] if rsc else None
    due: dict[int, list[tuple[int, int]]] = {}     # step -> [(camera index, frame index)]
    for ci, r in enumerate(recs):
        for fi, k in enumerate(r.step):
            due.setdefault(int(k), []).append((ci, fi))
    K = len(result.t_s)
    next_report = 0.1
    with BagWriter(path, topics, scenario_yaml=sc.to_yaml() if include_scenario else '',
                   seed=sc.seed if include_scenario else None, overwrite=overwrite) as w:
        if include_scenario:
            w.write_msg(T.SCENARIO, 0, fm.scenario(sc.to_yaml()))
        for k in range(K):
            ns = ns_from_s(result.t_s[k])
            a = result.attitude_rad[k]
            w.write_msg(T.ATTITUDE, ns, fm.attitude(ns, k, a[0], a[1], a[2]))
            ct = result.camera_truth_mm[k]
            w.write_msg(T.PLANT_TRUTH, ns, fm.plant_truth(
                ns, k, result.fsm_rad[k, 0], result.fsm_rad[k, 1], names, ct, result.science_truth_mm[k],
                ct[rsc[0], 0] / rsc_pixel_mm if rsc else None))
            for ci, fi in due.get(k, ()):
                r = recs[ci]
                sns = ns_from_s(r.stamp_s[fi])
                ens = max(0, ns_from_s(r.stamp_s[fi] - r.exposure_s[fi]))
                guide = () if r.mode is None else (int(r.mode[fi]), r.snr[fi], r.flux_e[fi])
                # logged at the step it was published (its stamp, the readout, is the camera's latency earlier)
                w.write_msg(T.centroid_topic(r.name), ns, fm.centroid(
                    sns, r.name, r.camera_id, ROLE_CODES[r.role], r.frame_seq[fi], r.valid[fi], r.x_px[fi],
                    r.y_px[fi], r.x_mm[fi], r.y_mm[fi], ens, r.exposure_s[fi], *guide))
            w.write_msg(T.ESTIMATE, ns, fm.estimate(
                ns, k, MODE_CODES[ep.mode], result.estimate_valid[k], result.estimate_mm[k, 0],
                result.estimate_mm[k, 1], list(ep.inputs), result.weights[k], result.ages_s[k],
                result.roll_rad[k] if len(result.roll_rad) else 0.0,
                result.roll_valid[k] if len(result.roll_valid) else False))
            w.write_msg(T.FSM_COMMAND, ns, fm.fsm_command(ns, k, result.command_rad[k, 0], result.command_rad[k, 1],
                                                          result.integral_mm_s[k, 0], result.integral_mm_s[k, 1]))
            w.write_msg(T.FSM_STATE, ns, fm.fsm_state(ns, k, result.fsm_rad[k, 0], result.fsm_rad[k, 1]))
            if roll:   # as the roll_actuator node's, but the state of step k (as the FsmState here): r_k
                r_k, e_roll = result.roll_actuator_rad[k], result.roll_rad[k]
                usable = bool(result.roll_valid[k]) and bool(np.isfinite(e_roll))
                error = roll_error_rad(rp, e_roll, r_k) if usable and sc.settings['loop_closed'] else 0.0
                w.write_msg(T.ROLL_COMMAND, ns, fm.roll_command(ns, k, result.roll_command_rad[k], error,
                                                                result.roll_integral_rad_s[k], not usable))
                rate = (r_k - result.roll_actuator_rad[k - 1]) / sc.dt_s if k else 0.0
                w.write_msg(T.ROLL_STATE, ns, fm.roll_state(ns, k, r_k, result.roll_position_rad[k], rate))
            while gyro_ns and j < len(gyro_ns) and gyro_ns[j] <= ns:   # the samples taken by t_k
                g = fm.gyro(gyro_ns[j], *result.gyro_rate_rad_s[j])
                g.angular_velocity_covariance = gyro_cov.copy()
                w.write_msg(T.GYRO, gyro_ns[j], g)
                j += 1
            if progress is not None and K and (k + 1) / K >= next_report:
                progress((k + 1) / K)
                next_report += 0.1
    return Path(path)


def record(scenario, path, *, overwrite: bool = False, include_scenario: bool = True, progress=None):
    """Run ``scenario`` in the reference engine and :func:`write_result` it to ``path``.

    Returns
    -------
    (fgs_nodes.core.engine.Result, Path)
    """
    from ..core.engine import run
    result = run(scenario)
    return result, write_result(result, path, overwrite=overwrite, include_scenario=include_scenario,
                                progress=progress)
