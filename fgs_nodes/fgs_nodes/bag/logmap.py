"""Bringing a bench's or a flight's own logs in (``fgs import``): the column mapping file, validated, and the
CSV / Parquet tables it names read into the bag's units. ROS-free (no rosbags either: :mod:`.logs` writes).

Everything is checked before anything is written: each error is one :class:`LogMappingError` naming the
file, the mapping key or column, the row (CSV: also the line) and what was expected.

The mapping file's format (streams, :data:`FIELDS`, :data:`UNITS`, time bases) is documented in
``docs/import-format.md``; ``tests/data/import_example/mapping.yaml`` is a complete example.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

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
RESERVED_NAMES = ('disturbance', 'optics_plant', 'estimator', 'fsm_controller', 'gyro', 'scenario', 'recorder',
                  'lockstep_clock', 'replay')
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


@dataclass
class StreamData:
    """One stream read and converted.

    Attributes
    ----------
    stream : Stream
    t_ns : ndarray of int64, shape (N,)
        [ns] bag time (``time.base`` and ``offset_s`` applied), strictly increasing, >= 0.
    values : dict[str, ndarray]
        In the bag's units: angles [rad], rates [rad/s], integrator states [mm s], exposure [s]; a
        camera's ``x_mm``, ``y_mm``, ``x_px``, ``y_px``, ``valid`` (bool), ``frame_seq`` (int64),
        ``exposure_s``; ``step`` (int64) for the per-step streams. Unmapped fields are filled
        (0, true, the row index).
    filled : list of str
        The fields not in the log, and what they were set to.
    conversions : dict[str, str]
        column -> ``'arcsec -> rad'`` for each column read.
    """

    stream: Stream
    t_ns: NDArray[np.int64]
    values: dict
    filled: list = field(default_factory=list)
    conversions: dict = field(default_factory=dict)

    @property
    def rows(self) -> int:
        return len(self.t_ns)


@dataclass
class ImportedLog:
    """A whole log: the mapping, its streams, and the epoch the epoch-based streams were put on 0 with."""

    mapping: Mapping
    streams: list
    epoch_start_ns: int | None = None

    def stream(self, kind: str) -> StreamData | None:
        """The stream of ``kind`` (a per-step kind), or None."""
        return next((s for s in self.streams if s.stream.kind == kind), None)

    @property
    def cameras(self) -> list:
        """The centroid streams, in mapping order."""
        return [s for s in self.streams if s.stream.kind == 'centroid']


# --- the mapping file -------------------------------------------------------------------------------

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


# --- tables -----------------------------------------------------------------------------------------

class _Table:
    """A table's columns by name: CSV cells as strings (with their line numbers), or Parquet arrays."""

    def __init__(self, path: Path):
        self.path = path
        self.parquet = path.suffix.lower() == '.parquet'
        if not path.is_file():
            raise LogMappingError(f'{path}: file not found')
        if self.parquet:
            import pyarrow.parquet as pq
            try:
                self.table = pq.read_table(path)
            except Exception as exc:  # noqa: BLE001 - pyarrow raises several error types for a bad file
                raise LogMappingError(f'{path}: not a readable Parquet file ({type(exc).__name__}: {exc})') from None
            self.names = list(self.table.column_names)
            self.n = self.table.num_rows
            return
        try:
            with path.open(newline='', encoding='utf-8-sig') as f:
                rows = [(i + 1, r) for i, r in enumerate(csv.reader(f))]
        except (UnicodeDecodeError, csv.Error) as exc:
            raise LogMappingError(f'{path}: not a readable CSV file ({exc})') from None
        rows = [(ln, r) for ln, r in rows if r and any(c.strip() for c in r) and not r[0].lstrip().startswith('#')]
        if not rows:
            raise LogMappingError(f'{path}: empty file (expected a header row naming the columns)')
        self.names = [c.strip() for c in rows[0][1]]
        body = rows[1:]
        width = len(self.names)
        for ln, r in body:
            if len(r) != width:
                raise LogMappingError(f'{path}: line {ln}: expected {width} cells (as the header), got {len(r)}')
        self.lines = [ln for ln, _ in body]
        self.cells = {name: [r[j].strip() for _, r in body] for j, name in enumerate(self.names)}
        self.n = len(body)

    def row(self, i: int) -> str:
        """``'row 3 (line 5)'`` (CSV) or ``'row 3'`` (Parquet): data row ``i`` (0-based), 1-based in the text."""
        return f'row {i + 1}' if self.parquet else f'row {i + 1} (line {self.lines[i]})'

    def has(self, column: str) -> bool:
        return column in self.names


def _where(table: _Table, key: str, column: str) -> str:
    return f'{table.path}: {key}: column {column!r}'


def _arrow(table: _Table, column: str, key: str, accept: str):
    """A Parquet column as numpy (nulls refused with their row); ``accept``: 'number', 'count', 'flag', 'time'."""
    import pyarrow as pa
    import pyarrow.compute as pc
    col = table.table.column(column)
    ty = col.type
    where = _where(table, key, column)
    if col.null_count:
        i = int(np.flatnonzero(np.asarray(pc.is_null(col).to_numpy(zero_copy_only=False)))[0])
        raise LogMappingError(f'{where}: {table.row(i)}: empty (null) cell (expected a value in every row)')
    ok = {'number': pa.types.is_integer(ty) or pa.types.is_floating(ty),
          'count': pa.types.is_integer(ty),
          'flag': pa.types.is_boolean(ty) or pa.types.is_integer(ty),
          'time': pa.types.is_integer(ty) or pa.types.is_floating(ty) or pa.types.is_timestamp(ty)}[accept]
    if not ok:
        expected = {'number': 'numbers', 'count': 'integers', 'flag': 'booleans or 0/1',
                    'time': 'numbers or timestamps'}[accept]
        raise LogMappingError(f'{where}: Arrow type {ty}: expected {expected}')
    return col, ty


def _numbers(table: _Table, column: str, key: str) -> NDArray[np.float64]:
    """Finite float64 values of ``column`` (empty, non-numeric, NaN and inf cells refused with their row)."""
    where = _where(table, key, column)
    if table.parquet:
        col, _ty = _arrow(table, column, key, 'number')
        v = np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.float64)
    else:
        cells = table.cells[column]
        v = np.empty(len(cells))
        for i, c in enumerate(cells):
            if not c:
                raise LogMappingError(f'{where}: {table.row(i)}: empty cell (expected a finite number)')
            try:
                v[i] = float(c)
            except ValueError:
                raise LogMappingError(f'{where}: {table.row(i)}: {c!r} is not a number (expected a finite '
                                      'number)') from None
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        i = int(bad[0])
        raise LogMappingError(f'{where}: {table.row(i)}: {float(v[i])!r} (expected a finite number: NaN and inf are '
                              'refused)')
    return v


def _counts(table: _Table, column: str, key: str, limit: int) -> NDArray[np.int64]:
    """Integers 0..limit-1 of ``column``."""
    where = _where(table, key, column)
    if table.parquet:
        col, _ty = _arrow(table, column, key, 'count')
        v = [int(x) for x in col.to_numpy(zero_copy_only=False)]
    else:
        v = []
        for i, c in enumerate(table.cells[column]):
            try:
                v.append(int(c))
            except ValueError:
                raise LogMappingError(f'{where}: {table.row(i)}: {c!r} is not an integer (expected an integer '
                                      f'0 .. {limit - 1})') from None
    for i, x in enumerate(v):
        if not 0 <= x < limit:
            raise LogMappingError(f'{where}: {table.row(i)}: {x} (expected an integer 0 .. {limit - 1})')
    return np.array(v, dtype=np.int64)


_TRUE, _FALSE = ('1', 'true', 'yes'), ('0', 'false', 'no')


def _flags(table: _Table, column: str, key: str) -> NDArray[np.bool_]:
    where = _where(table, key, column)
    if table.parquet:
        col, _ty = _arrow(table, column, key, 'flag')
        v = list(col.to_numpy(zero_copy_only=False))
        out = []
        for i, x in enumerate(v):
            if isinstance(x, (bool, np.bool_)) or x in (0, 1):
                out.append(bool(x))
            else:
                raise LogMappingError(f'{where}: {table.row(i)}: {x!r} (expected true/false or 1/0)')
        return np.array(out, dtype=bool)
    out = []
    for i, c in enumerate(table.cells[column]):
        low = c.lower()
        if low in _TRUE or low in _FALSE:
            out.append(low in _TRUE)
        else:
            raise LogMappingError(f'{where}: {table.row(i)}: {c!r} (expected 1/0 or true/false)')
    return np.array(out, dtype=bool)


def _times_ns(table: _Table, spec: TimeSpec, key: str) -> NDArray[np.int64]:
    """The time column in integer ns (value x unit + offset_s): exact for CSV decimals, integers and timestamps."""
    where = _where(table, key, spec.column)
    if table.parquet:
        import pyarrow as pa
        col, ty = _arrow(table, spec.column, key, 'time')
        if pa.types.is_timestamp(ty) != (spec.unit == 'timestamp'):
            raise LogMappingError(f'{where}: Arrow type {ty}: ' + (
                'a timestamp column: expected time.unit: timestamp' if pa.types.is_timestamp(ty)
                else 'expected a timestamp column for time.unit: timestamp'))
        if pa.types.is_timestamp(ty):
            per = {'s': 10 ** 9, 'ms': 10 ** 6, 'us': 10 ** 3, 'ns': 1}[ty.unit]
            ns = [int(x) * per for x in col.cast(pa.int64()).to_numpy(zero_copy_only=False)]
        elif pa.types.is_integer(ty):
            ns = [int(x) * TIME_UNITS_NS[spec.unit] for x in col.to_numpy(zero_copy_only=False)]
        else:
            v = np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.float64)
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                i = int(bad[0])
                raise LogMappingError(f'{where}: {table.row(i)}: {float(v[i])!r} (expected a finite time)')
            ns = [int(round(float(x) * TIME_UNITS_NS[spec.unit])) for x in v]
    else:
        if spec.unit == 'timestamp':
            raise LogMappingError(f'{where}: time.unit timestamp is for Parquet timestamp columns; a CSV time '
                                  f'column needs one of {", ".join(TIME_UNITS_NS)}')
        scale = Decimal(TIME_UNITS_NS[spec.unit])
        ns = []
        for i, c in enumerate(table.cells[spec.column]):
            if not c:
                raise LogMappingError(f'{where}: {table.row(i)}: empty cell (expected a finite time in {spec.unit})')
            try:
                d = Decimal(c)
            except InvalidOperation:
                d = None
            if d is None:
                raise LogMappingError(f'{where}: {table.row(i)}: {c!r} is not a number (expected a finite time '
                                      f'in {spec.unit})')
            if not d.is_finite():
                raise LogMappingError(f'{where}: {table.row(i)}: {c!r} (expected a finite time: NaN and inf are '
                                      'refused)')
            ns.append(int((d * scale).to_integral_value()))
    out = np.array([x + spec.offset_ns for x in ns], dtype=np.int64)
    d = np.diff(out)
    if d.size and np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0]) + 1
        raise LogMappingError(f'{where}: {table.row(i)}: time {_cell(table, spec.column, i)} is not after '
                              f'{table.row(i - 1)}\'s {_cell(table, spec.column, i - 1)} (expected strictly '
                              'increasing times)')
    return out


def _cell(table: _Table, column: str, i: int) -> str:
    if table.parquet:
        return str(table.table.column(column)[i].as_py())
    return table.cells[column][i]


def _read_stream(s: Stream, table: _Table) -> StreamData:
    key = s.key
    for f, col in [('time', s.time.column)] + list(s.columns.items()):
        if not table.has(col):
            mk = f'{key}.time.column' if f == 'time' else f'{key}.columns.{f}'
            raise LogMappingError(f'{table.path}: {mk}: column {col!r} is not in the file (columns: '
                                  f'{", ".join(table.names)})')
    if table.n == 0:
        raise LogMappingError(f'{table.path}: {key}: no data rows (expected at least one)')
    t_ns = _times_ns(table, s.time, f'{key}.time')
    n = len(t_ns)
    fields = FIELDS[s.kind]
    values: dict[str, NDArray] = {}
    filled: list[str] = []
    conv: dict[str, str] = {}
    for f, (kind, _req) in fields.items():
        col = s.columns.get(f)
        if col is None:
            continue
        k = f'{key}.columns.{f}'
        if kind == 'count':
            values[f] = _counts(table, col, k, 2 ** 63 if f == 'step' else 2 ** 32)
        elif kind == 'flag':
            values[f] = _flags(table, col, k)
        else:
            unit = s.units[col]
            v = _numbers(table, col, k)
            if kind == 'time' and np.any(v < 0):
                i = int(np.flatnonzero(v < 0)[0])
                raise LogMappingError(f'{_where(table, k, col)}: {table.row(i)}: {float(v[i])!r} (expected an exposure '
                                      '>= 0)')
            if unit == 'px':
                values[f] = v
                conv[col] = f'px -> mm (x {s.pixel_um:g} um)'
            else:
                values[f] = v * UNITS[kind][unit]
                conv[col] = f'{unit} -> {BAG_UNITS[kind]}' + ('' if unit == BAG_UNITS[kind] else
                                                               f' (x {UNITS[kind][unit]:.10g})')
    for f, (kind, _req) in fields.items():
        if f in values:
            continue
        if kind == 'count':
            values[f] = np.arange(n, dtype=np.int64)
            filled.append(f'{f}: the row index (not in the log)')
        elif kind == 'flag':
            values[f] = np.ones(n, dtype=bool)
            filled.append(f'{f}: true (not in the log)')
        else:
            values[f] = np.zeros(n)
            filled.append(f'{f}: 0 (not in the log)')
    if s.kind == 'centroid':
        pix_mm = s.pixel_um * 1e-3
        out = {'valid': values['valid'], 'frame_seq': values['frame_seq'], 'exposure_s': values['exposure']}
        for ax in ('x', 'y'):
            if s.units[s.columns[ax]] == 'px':
                out[f'{ax}_px'], out[f'{ax}_mm'] = values[ax], values[ax] * pix_mm
            else:
                out[f'{ax}_mm'], out[f'{ax}_px'] = values[ax], values[ax] / pix_mm
        values = out
    return StreamData(s, t_ns, values, filled, conv)


def read_log(mapping_path) -> ImportedLog:
    """Validate a mapping file and read every stream it names into the bag's units (nothing is written).

    Returns
    -------
    ImportedLog
        Each stream's times on the bag's axis (see the module docstring) and values.

    Raises
    ------
    LogMappingError
        Anything wrong with the mapping or the tables: the first problem, naming the file, the key or
        column, the row and what was expected.
    """
    mapping = load_mapping(mapping_path)
    tables: dict[Path, _Table] = {}
    data = []
    for s in mapping.streams:
        if s.file not in tables:
            tables[s.file] = _Table(s.file)
        data.append(_read_stream(s, tables[s.file]))
    epoch = [d for d in data if d.stream.time.base == 'epoch']
    t0 = min(int(d.t_ns[0]) for d in epoch) if epoch else None
    for d in epoch:
        d.t_ns = d.t_ns - t0
    for d in data:
        if d.t_ns[0] < 0:
            table = tables[d.stream.file]
            raise LogMappingError(f'{_where(table, d.stream.key + ".time", d.stream.time.column)}: {table.row(0)}: '
                                  f'time {d.t_ns[0] * 1e-9:g} s is before the start of the log (expected >= 0 '
                                  'with base start: adjust time.offset_s)')
    return ImportedLog(mapping, data, t0)
