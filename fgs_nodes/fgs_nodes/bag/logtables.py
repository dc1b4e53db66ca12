"""The CSV / Parquet tables a mapping file (:mod:`.logmap`) names, read into the bag's units (``fgs import``).

Every cell is checked before anything is written: each error is one :class:`~.logmap.LogMappingError`
naming the file, the mapping key or column, the row (CSV: also the line) and what was expected. The
streams' times are put on the bag's axis: ``base: start`` as given, ``base: epoch`` with the earliest
epoch time of all epoch streams as 0. ROS-free.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .logmap import BAG_UNITS, FIELDS, TIME_UNITS_NS, UNITS, LogMappingError, Mapping, Stream, TimeSpec, load_mapping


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
