"""``fgs export``: a bag back to the CSV layout ``fgs import`` reads (:mod:`.logimport`).

* :func:`export_log` — a bag's attitude, gyro, FSM command and state, and centroids as CSV files plus
  the ``mapping.yaml`` that imports them back (angles in ``angle_unit``, focal-plane lengths in
  ``length_unit``; times as exact decimal seconds).

Topics and types are those of :mod:`fgs_nodes.topics` (gyro: ``sensor_msgs/Imu`` on ``T.GYRO``).
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from .. import topics as T
from ..core.attitude_series import ANGLE_UNITS
from ..core.params import ROLES
from .files import atomic_write_text
from .logimport import _check_out, _ns_text
from .logmap import LENGTH_UNITS_MM
from .metadata import BagError

MAPPING_NAME = 'mapping.yaml'


def _csv_text(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator='\n')
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def _f(v) -> str:
    return repr(float(v))


def export_log(bag, out, *, angle_unit: str = 'arcsec', length_unit: str = 'um', force: bool = False) -> dict:
    """Write a bag's importable streams as CSV files and the ``mapping.yaml`` that imports them back.

    Parameters
    ----------
    bag : path-like
        rosbag2 folder.
    out : path-like
        Folder to write (new or empty unless ``force``).
    angle_unit : str
        Unit of every angle column (:data:`~fgs_nodes.core.attitude_series.ANGLE_UNITS`); rates in it per s.
    length_unit : str
        ``'mm'`` or ``'um'``: centroid positions and (``<unit>*s``) the FSM integrator states.
    force : bool
        Replace the files of a non-empty ``out``.

    Returns
    -------
    dict
        ``{stream key: (path, rows)}``; the mapping is ``out/mapping.yaml``.

    Notes
    -----
    Times are header stamps as exact decimal seconds (``t_s``, base ``start``), so an import gives the
    same stamps; frame sequence numbers are kept, and steps (a ``step`` column only where they are not
    0, 1, ...: the import's default); values are written with ``repr`` (every float64 digit), so the
    only difference after an import is the unit conversion's rounding (a few ulp). Without a ``step``
    column ``attitude.csv`` is also an attitude CSV (:mod:`fgs_nodes.core.attitude_series`) for
    ``disturbance.attitude_csv``. Truth, estimates and diagnostics are not exported (a log has none).

    Raises
    ------
    BagError
        An unknown unit, an unusable bag, nothing to export, a camera whose pixel pitch cannot be told
        (no scenario in the bag and no frame with ``x_px != 0``), a non-empty ``out`` without ``force``.
    """
    import yaml
    from ..core.scenario import ScenarioError
    from .read import bag_scenario, decoded, topic_infos
    if angle_unit not in ANGLE_UNITS:
        raise BagError(f'--angle-unit: unknown unit {angle_unit!r} (expected one of {", ".join(ANGLE_UNITS)})')
    if length_unit not in LENGTH_UNITS_MM:
        raise BagError(f'--length-unit: unknown unit {length_unit!r} (expected one of {", ".join(LENGTH_UNITS_MM)})')
    infos = topic_infos(bag)
    want = {T.ATTITUDE: 'attitude', T.GYRO: 'gyro', T.FSM_COMMAND: 'fsm_command', T.FSM_STATE: 'fsm_state'}
    topics = {t: k for t, k in want.items() if t in infos and infos[t].msgtype == T.MSG_TYPES[t] and infos[t].count}
    cams = sorted(t for t, i in infos.items() if i.msgtype == T.CENTROID_TYPE and i.count
                  and t.startswith(T.NS + '/') and t.endswith('/centroid'))
    topics.update({t: t[len(T.NS) + 1:-len('/centroid')] for t in cams})
    if not topics:
        raise BagError(f'{bag}: nothing to export (no attitude, gyro, FSM command or state, or centroid messages)')
    out = Path(out)
    _check_out(out, force, ('CSV files', MAPPING_NAME))
    try:
        sc = bag_scenario(bag)
    except (BagError, ScenarioError):
        sc = None
    rows: dict[str, list] = {t: [] for t in topics}
    for _t, topic, m in decoded(bag, topics=list(topics)):
        rows[topic].append(m)
    a = ANGLE_UNITS[angle_unit]
    lu = LENGTH_UNITS_MM[length_unit]
    mapping: dict = {'version': 1, 'name': sc.name if sc is not None else Path(bag).name}
    files: dict[str, tuple[Path, int]] = {}
    texts: dict[Path, str] = {}
    time = {'column': 't_s', 'unit': 's', 'base': 'start'}

    def stamp(m) -> str:
        return _ns_text(int(m.header.stamp.sec) * 10 ** 9 + int(m.header.stamp.nanosec))

    def add(key, name, header, body, columns, units, extra=None):
        if header[-1] == 'step' and all(r[-1] == i for i, r in enumerate(body)):
            header, body = header[:-1], [r[:-1] for r in body]    # steps 0, 1, ...: the import's default
            columns = {f: c for f, c in columns.items() if f != 'step'}
        p = out / name
        texts[p] = _csv_text(header, body)
        files[key] = (p, len(body))
        block = {'file': name, **(extra or {}), 'time': dict(time), 'columns': columns, 'units': units}
        if key.startswith('centroids.'):
            mapping.setdefault('centroids', {})[key.split('.', 1)[1]] = block
        else:
            mapping[key] = block

    for topic, key in topics.items():
        ms = rows[topic]
        if key == 'attitude':
            cols = [f'{ax}_{angle_unit}' for ax in ('pitch', 'cross_pitch', 'roll')]
            add(key, 'attitude.csv', ['t_s', *cols, 'step'],
                [[stamp(m), _f(m.pitch_rad / a), _f(m.cross_pitch_rad / a), _f(m.roll_rad / a), int(m.step)]
                 for m in ms],
                {'pitch': cols[0], 'cross_pitch': cols[1], 'roll': cols[2], 'step': 'step'},
                {c: angle_unit for c in cols})
        elif key == 'gyro':
            cols = [f'{ax}_rate_{angle_unit}_s' for ax in ('pitch', 'cross_pitch', 'roll')]
            add(key, 'gyro.csv', ['t_s', *cols],
                [[stamp(m), _f(m.angular_velocity.x / a), _f(m.angular_velocity.y / a),
                  _f(m.angular_velocity.z / a)] for m in ms],
                {'pitch_rate': cols[0], 'cross_pitch_rate': cols[1], 'roll_rate': cols[2]},
                {c: f'{angle_unit}/s' for c in cols})
        elif key == 'fsm_command':
            cols = [f'tip_{angle_unit}', f'tilt_{angle_unit}', f'integral_x_{length_unit}_s',
                    f'integral_y_{length_unit}_s']
            add(key, 'fsm_command.csv', ['t_s', *cols, 'step'],
                [[stamp(m), _f(m.tip_rad / a), _f(m.tilt_rad / a), _f(m.integral_x_mm_s / lu),
                  _f(m.integral_y_mm_s / lu), int(m.step)] for m in ms],
                {'tip': cols[0], 'tilt': cols[1], 'integral_x': cols[2], 'integral_y': cols[3], 'step': 'step'},
                {cols[0]: angle_unit, cols[1]: angle_unit, cols[2]: f'{length_unit}*s', cols[3]: f'{length_unit}*s'})
        elif key == 'fsm_state':
            cols = [f'tip_{angle_unit}', f'tilt_{angle_unit}']
            add(key, 'fsm_state.csv', ['t_s', *cols, 'step'],
                [[stamp(m), _f(m.tip_rad / a), _f(m.tilt_rad / a), int(m.step)] for m in ms],
                {'tip': cols[0], 'tilt': cols[1], 'step': 'step'}, {c: angle_unit for c in cols})
        else:
            cam = key
            ids = [int(m.camera_id) for m in ms]
            cid = max(set(ids), key=ids.count)
            role_code = int(ms[0].role)
            if role_code >= len(ROLES):
                raise BagError(f'{bag}: {topic}: role code {role_code} is not one of fgs_msgs/Centroid\'s ROLE_*')
            if sc is not None and cam in sc.nodes:
                pixel_um = float(sc.nodes[cam]['pixel_um'])
            else:
                r = [m.x_mm / m.x_px for m in ms if m.x_px != 0 and math.isfinite(m.x_mm / m.x_px)]
                if not r:
                    raise BagError(f'{bag}: {topic}: cannot tell the camera\'s pixel pitch (no scenario in the bag, '
                                   'no frame with x_px != 0)')
                pixel_um = float(f'{float(np.median(r)) * 1e3:.12g}')
            cols = [f'x_{length_unit}', f'y_{length_unit}']
            add(f'centroids.{cam}', f'centroids_{cam}.csv', ['t_s', 'frame_seq', 'valid', *cols, 'exposure_s'],
                [[stamp(m), int(m.frame_seq), int(bool(m.valid)), _f(m.x_mm / lu), _f(m.y_mm / lu),
                  _f(m.exposure_s)] for m in ms],
                {'x': cols[0], 'y': cols[1], 'valid': 'valid', 'frame_seq': 'frame_seq', 'exposure': 'exposure_s'},
                {cols[0]: length_unit, cols[1]: length_unit, 'exposure_s': 's'},
                extra={'camera_id': cid, 'role': ROLES[role_code], 'pixel_um': pixel_um})
    out.mkdir(parents=True, exist_ok=True)
    for p, text in texts.items():
        atomic_write_text(p, text)
    head = (f'# Written by `fgs export {bag}`: `fgs import {MAPPING_NAME} --out DIR` reads these files back\n'
            f'# (format: fgs_nodes/bag/logmap.py). Angles in {angle_unit}, focal-plane lengths in {length_unit}, '
            'times as header stamps in exact decimal seconds.\n')
    atomic_write_text(out / MAPPING_NAME, head + yaml.safe_dump(mapping, sort_keys=False, default_flow_style=None,
                                                                 width=120))
    return files
