"""The column mapping file of ``fgs import`` (a bench's or a flight's own logs), read and validated: its format.

ROS-free (no rosbags either: :mod:`.logimport` writes). The tables it names are read by :mod:`.logtables`.

Everything is checked before anything is written: each error is one :class:`LogMappingError` naming the
file, the mapping key or column, the row (CSV: also the line) and what was expected.

The mapping file's format (streams, :data:`FIELDS`, :data:`UNITS`, time bases) is documented in
``docs/import-format.md``; ``tests/data/import_example/mapping.yaml`` is a complete example.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from ..core.attitude_series import ANGLE_UNITS
from ..core.disturbance import AXES
from ..core.params import own_table
from .metadata import BagError

FORMAT_VERSION = 1
PER_STEP_KINDS = ('attitude', 'gyro', 'fsm_command', 'fsm_state')
STREAM_KINDS = PER_STEP_KINDS + ('centroids',)

# field -> (kind of value, required); "axes" streams need at least one of their angle fields
FIELDS: dict[str, dict[str, tuple[str, bool]]] = {
    'attitude': {**{ax: ('angle', False) for ax in AXES}, 'step': ('count', False)},
    'gyro': {f'{ax}_rate': ('rate', False) for ax in AXES},
    'fsm_command': {'tip': ('angle', True), 'tilt': ('angle', True), 'integral_x': ('integral', False),
                    'integral_y': ('integral', False), 'step': ('count', False)},
    'fsm_state': {'tip': ('angle', True), 'tilt': ('angle', True), 'step': ('count', False)},
    'centroid': {'x': ('length', True), 'y': ('length', True), 'valid': ('flag', False),
                 'frame_seq': ('count', False), 'exposure': ('time', False)},
}
AT_LEAST_ONE = {'attitude': AXES, 'gyro': tuple(f'{ax}_rate' for ax in AXES)}

TIME_UNITS_NS = {'s': 10 ** 9, 'ms': 10 ** 6, 'us': 10 ** 3, 'ns': 1}
TIME_BASES = ('start', 'epoch')
LENGTH_UNITS_MM = {'mm': 1.0, 'um': 1e-3}
# unit kind -> {unit: factor to the bag's unit} (rad, rad/s, mm, mm s, s); 'px' is converted with pixel_um
UNITS: dict[str, dict[str, float]] = {
    'angle': dict(ANGLE_UNITS),
    'rate': {f'{u}/s': f for u, f in ANGLE_UNITS.items()},
    'length': {**LENGTH_UNITS_MM, 'px': float('nan')},
    'integral': {f'{u}*s': f for u, f in LENGTH_UNITS_MM.items()},
    'time': {u: n / 1e9 for u, n in TIME_UNITS_NS.items()},
}
BAG_UNITS = {'angle': 'rad', 'rate': 'rad/s', 'length': 'mm', 'integral': 'mm*s', 'time': 's'}
STREAM_KEYS = ('file', 'time', 'columns', 'units')
CAMERA_KEYS = STREAM_KEYS + ('role', 'pixel_um', 'camera_id')
TOP_KEYS = ('version', 'name') + STREAM_KINDS
TIME_KEYS = ('column', 'unit', 'base', 'offset_s')
RESERVED_NAMES = ('disturbance', 'optics_plant', 'estimator', 'fsm_controller', 'gyro', 'roll_actuator', 'scenario',
                  'recorder', 'lockstep_clock', 'replay')
_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*$')


class LogMappingError(BagError):
    """A mapping file or a table it names cannot be imported; the message names the file, the key or
    column, the row and what was expected."""


@dataclass(frozen=True)
class TimeSpec:
    """``time:`` of a stream: its column, unit, base and offset."""

    column: str
    unit: str
    base: str
    offset_ns: int


@dataclass(frozen=True)
class Stream:
    """One validated stream of a mapping.

    Attributes
    ----------
    kind : str
        ``'attitude'``, ``'gyro'``, ``'fsm_command'``, ``'fsm_state'`` or ``'centroid'``.
    name : str
        The block's name (a camera's name for a centroid stream).
    key : str
        Its place in the mapping (``'attitude'``, ``'centroids.fsc1'``), for messages.
    file : Path
        The table, resolved against the mapping file's folder.
    time : TimeSpec
    columns : dict[str, str]
        field -> column.
    units : dict[str, str]
        column -> unit.
    role, pixel_um, camera_id
        A camera's (``None`` for the other kinds).
    """

    kind: str
    name: str
    key: str
    file: Path
    time: TimeSpec
    columns: dict
    units: dict
    role: str | None = None
    pixel_um: float | None = None
    camera_id: int | None = None


@dataclass(frozen=True)
class Mapping:
    """A validated mapping file: where it is, the stub's name, its streams in file order."""

    path: Path
    name: str
    streams: tuple


def _fail(where, key: str, msg: str):
    raise LogMappingError(f'{where}: {key}: {msg}' if key else f'{where}: {msg}')


def _mapping_of(where, key: str, value, known) -> dict:
    if not isinstance(value, dict):
        _fail(where, key, f'expected a mapping of keys ({", ".join(known)}), got {value!r}')
    for k in value:
        if k not in known:
            name = k if isinstance(k, str) else repr(k)
            _fail(where, f'{key}.{name}' if key else name, f'unknown key (known: {", ".join(known)})')
    return value


def _string(where, key: str, value) -> str:
    if not isinstance(value, str) or not value.strip():
        _fail(where, key, f'expected a non-empty string, got {value!r}')
    return value


def _finite(where, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(where, key, f'expected a finite number, got {value!r}')
    return float(value)


def _time_spec(where, key: str, value) -> TimeSpec:
    t = _mapping_of(where, key, value, TIME_KEYS)
    for req in ('column', 'unit', 'base'):
        if req not in t:
            _fail(where, f'{key}.{req}', {'column': 'required key missing (the name of the time column)',
                                          'unit': f'required key missing (one of {", ".join(TIME_UNITS_NS)}, or '
                                                  'timestamp for an Arrow timestamp column)',
                                          'base': 'required key missing (start: the values count from the start '
                                                  'of the log; epoch: absolute times, e.g. Unix time)'}[req])
    column = _string(where, f'{key}.column', t['column'])
    unit = t['unit']
    if unit not in (*TIME_UNITS_NS, 'timestamp'):
        _fail(where, f'{key}.unit', f'unknown time unit {unit!r} (expected one of {", ".join(TIME_UNITS_NS)}, '
                                    'or timestamp for an Arrow timestamp column)')
    base = t['base']
    if base not in TIME_BASES:
        _fail(where, f'{key}.base', f'unknown time base {base!r} (expected start: the values count from the start '
                                    'of the log, or epoch: absolute times on a clock common to the epoch streams)')
    if unit == 'timestamp' and base != 'epoch':
        _fail(where, f'{key}.base', 'a timestamp column holds absolute times: expected base: epoch')
    offset = _finite(where, f'{key}.offset_s', t.get('offset_s', 0.0))
    return TimeSpec(column, unit, base, int(round(offset * 1e9)))


def _stream(where, folder: Path, kind: str, name: str, key: str, body, position: int) -> Stream:
    fkind = 'centroid' if kind == 'centroids' else kind
    known = CAMERA_KEYS if fkind == 'centroid' else STREAM_KEYS
    body = _mapping_of(where, key, body, known)
    required = ('file', 'time', 'columns') + (('role', 'pixel_um') if fkind == 'centroid' else ())
    for req in required:
        if req not in body:
            hint = {'file': 'the table: a .csv or .parquet file, relative to the mapping file',
                    'time': 'time: {column: ..., unit: ..., base: start|epoch}',
                    'columns': f'a column for each field ({", ".join(FIELDS[fkind])})',
                    'role': 'one of ' + ', '.join(own_table('fsc_camera')['role'].choices),
                    'pixel_um': '[um] the pixel pitch, which converts between px and mm'}[req]
            _fail(where, f'{key}.{req}', f'required key missing ({hint})')
    file = folder / _string(where, f'{key}.file', body['file'])
    if file.suffix.lower() not in ('.csv', '.parquet'):
        _fail(where, f'{key}.file', f'{body["file"]!r}: expected a .csv or .parquet file')
    time = _time_spec(where, f'{key}.time', body['time'])
    fields = FIELDS[fkind]
    columns = _mapping_of(where, f'{key}.columns', body['columns'], tuple(fields))
    for f, (_k, req) in fields.items():
        if req and f not in columns:
            _fail(where, f'{key}.columns.{f}', 'required field missing (the name of its column)')
    if fkind in AT_LEAST_ONE and not any(f in columns for f in AT_LEAST_ONE[fkind]):
        _fail(where, f'{key}.columns', f'expected a column for at least one of {", ".join(AT_LEAST_ONE[fkind])}')
    seen: dict[str, str] = {time.column: 'the time'}
    for f, col in columns.items():
        _string(where, f'{key}.columns.{f}', col)
        if col in seen:
            _fail(where, f'{key}.columns.{f}', f'column {col!r} is already {seen[col]} column of this stream')
        seen[col] = f'the {f}'
    units = body.get('units') or {}
    if not isinstance(units, dict):
        _fail(where, f'{key}.units', f'expected a mapping column: unit, got {units!r}')
    by_column = {col: f for f, col in columns.items()}
    for col, unit in units.items():
        if col not in by_column:
            _fail(where, f'{key}.units.{col}', f'unknown key: not a column of {key}.columns '
                                               f'(columns: {", ".join(by_column) or "none"})')
        ukind = fields[by_column[col]][0]
        if ukind not in UNITS:
            _fail(where, f'{key}.units.{col}', f'the {by_column[col]} column takes no unit')
        if unit not in UNITS[ukind]:
            _fail(where, f'{key}.units.{col}', f'unknown unit {unit!r} for the {by_column[col]} field '
                                               f'(expected one of {", ".join(UNITS[ukind])})')
    for f, col in columns.items():
        if fields[f][0] in UNITS and col not in units:
            _fail(where, f'{key}.units.{col}', f'required: the unit of column {col!r} ({f}; one of '
                                               f'{", ".join(UNITS[fields[f][0]])})')
    if fkind != 'centroid':
        return Stream(fkind, name, key, file, time, dict(columns), dict(units))
    cam = own_table('fsc_camera')
    try:
        role = cam['role'].check(body['role'])
    except ValueError as exc:
        _fail(where, f'{key}.role', str(exc))
    try:
        pixel_um = cam['pixel_um'].check(body['pixel_um'])
    except ValueError as exc:
        _fail(where, f'{key}.pixel_um', f'[um] pixel pitch: {exc}')
    try:
        camera_id = cam['camera_id'].check(body.get('camera_id', position))
    except ValueError as exc:
        _fail(where, f'{key}.camera_id', str(exc))
    return Stream('centroid', name, key, file, time, dict(columns), dict(units), role, pixel_um, camera_id)


def load_mapping(path) -> Mapping:
    """Read and validate a mapping file (format in the module docstring); the tables are not read.

    Raises
    ------
    LogMappingError
        Missing file, bad YAML (with its line), a key given twice, an unknown key, a missing required
        key, a bad value or unit; the message names the file and the key.
    """
    import yaml
    from ..core.scenario import parse_yaml
    p = Path(path)
    if not p.is_file():
        raise LogMappingError(f'{p}: mapping file not found')
    try:
        doc = parse_yaml(p.read_text())
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        at = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark is not None else ''
        raise LogMappingError(f'{p}: not valid YAML: {at}{exc.problem or exc}') from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise LogMappingError(f'{p}: not valid YAML: {exc}') from None
    doc = _mapping_of(p, '', doc, TOP_KEYS)
    version = doc.get('version', FORMAT_VERSION)
    if version != FORMAT_VERSION or isinstance(version, bool):
        _fail(p, 'version', f'expected {FORMAT_VERSION}, got {version!r}')
    name = _string(p, 'name', doc.get('name', p.stem))
    streams = []
    for kind in PER_STEP_KINDS:
        if kind in doc:
            streams.append(_stream(p, p.parent, kind, kind, kind, doc[kind], 0))
    if 'centroids' in doc:
        cams = doc['centroids']
        if not isinstance(cams, dict) or not cams:
            _fail(p, 'centroids', f'expected a mapping of camera name: block, got {cams!r}')
        ids: dict[int, str] = {}
        for i, (cam, body) in enumerate(cams.items()):
            if not isinstance(cam, str) or not _NAME.match(cam) or cam in RESERVED_NAMES:
                _fail(p, f'centroids.{cam}', 'expected a camera name of letters, digits and _ (not starting with '
                                             f'a digit; not {", ".join(RESERVED_NAMES)}): it names the topic '
                                             '/fgs/<camera>/centroid and the scenario block')
            s = _stream(p, p.parent, 'centroids', cam, f'centroids.{cam}', body, i + 1)
            if s.camera_id in ids:
                _fail(p, f'centroids.{cam}.camera_id', f'{s.camera_id} is also centroids.{ids[s.camera_id]}\'s '
                                                       '(expected one id per camera)')
            ids[s.camera_id] = cam
            streams.append(s)
    if not streams:
        _fail(p, '', f'no stream (expected at least one of {", ".join(STREAM_KINDS)})')
    return Mapping(p, name, tuple(streams))
