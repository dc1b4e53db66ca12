"""``fgs import``: a bench's or a flight's logs (CSV / Parquet, a column mapping file) to a bag with the
project's types and a scenario stub.

* :func:`import_log` — :func:`~fgs_nodes.bag.logtables.read_log` (every check, before anything is written),
  then ``OUT/bag`` (the messages built by :class:`~fgs_nodes.bag.write.FgsMessages`, as an engine run's),
  ``OUT/scenario.yaml`` (:func:`scenario_stub`: what the log tells, the rest marked GUESSED) and
  ``OUT/import.json`` (streams, rows, time spans, unit conversions, the epoch).
  With ``scenario=`` (the completed stub) the scenario goes into the bag instead, checked against the
  mapping's cameras, so the bag evaluates and replays like a recorded run.

The way back is :func:`fgs_nodes.bag.logexport.export_log` (``fgs export``). Topics and types are those
of :mod:`fgs_nodes.topics` (gyro: ``sensor_msgs/Imu`` on ``T.GYRO``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .. import topics as T
from ..core.camera import ROLE_CODES
from ..core.params import SCENARIO_SETTINGS, own_table, spec_table
from ..core.timebase import ns_from_s
from .files import atomic_write_text
from .logmap import LogMappingError
from .logtables import ImportedLog, read_log
from .metadata import BagError
from .write import BagWriter, FgsMessages

BAG_NAME, STUB_NAME, REPORT_NAME = 'bag', 'scenario.yaml', 'import.json'
DEFAULT_LIKE = 'superbit_single.yaml'
DEFAULT_LIKE_RSC = 'superbit_single_rsc.yaml'   # a log with a roll-sensor camera
TOPIC_OF = {'attitude': T.ATTITUDE, 'gyro': T.GYRO, 'fsm_command': T.FSM_COMMAND, 'fsm_state': T.FSM_STATE}


def _topic(d) -> str:
    return T.centroid_topic(d.stream.name) if d.stream.kind == 'centroid' else TOPIC_OF[d.stream.kind]


def _type(d) -> str:
    return T.CENTROID_TYPE if d.stream.kind == 'centroid' else T.MSG_TYPES[TOPIC_OF[d.stream.kind]]


def _ns_text(ns: int) -> str:
    """Integer ns as exact decimal seconds: ``1700000000123456789`` -> ``'1700000000.123456789'``."""
    sign = '-' if ns < 0 else ''
    sec, nsec = divmod(abs(int(ns)), 10 ** 9)
    return f'{sign}{sec}.{nsec:09d}'


def _check_out(out: Path, force: bool, names) -> None:
    """``out`` must be new or empty (``force``: its ``names`` are replaced, the rest kept)."""
    if out.exists() and not out.is_dir():
        raise BagError(f'{out}: exists and is not a folder')
    if out.is_dir() and any(out.iterdir()) and not force:
        raise BagError(f'{out}: exists and is not empty (--force replaces its {", ".join(names)})')


def _check_scenario(sc, log: ImportedLog, where: str) -> None:
    """The mapping's cameras must be the scenario's, with the same id, role and pixel pitch."""
    for d in log.cameras:
        s = d.stream
        if s.name not in sc.cameras:
            raise LogMappingError(f'{where}: scenario.cameras: {s.name!r} is imported ({s.key} in '
                                  f'{log.mapping.path}) but is not a camera of the scenario (cameras: '
                                  f'{", ".join(sc.cameras)})')
        block = sc.nodes[s.name]
        for key, ours in (('camera_id', s.camera_id), ('role', s.role), ('pixel_um', s.pixel_um)):
            theirs = block[key]
            same = math.isclose(theirs, ours, rel_tol=1e-12) if key == 'pixel_um' else theirs == ours
            if not same:
                raise LogMappingError(f'{where}: {s.name}.ros__parameters.{key}: {theirs!r}, but {log.mapping.path}: '
                                      f'{s.key}.{key} is {ours!r} (expected them to agree)')


def _write_bag(log: ImportedLog, path: Path, *, scenario=None, overwrite: bool = False) -> dict:
    """Every stream of ``log`` as messages in time order (ties in mapping order); ``{topic: count}``."""
    topics = {T.SCENARIO: T.MSG_TYPES[T.SCENARIO]} if scenario is not None else {}
    rank = {'attitude': 0, 'gyro': 1, 'centroid': 2, 'fsm_command': 3, 'fsm_state': 4}   # write_result's order
    for d in sorted(log.streams, key=lambda d: rank[d.stream.kind]):
        topics[_topic(d)] = _type(d)
    fm = FgsMessages()
    t = np.concatenate([d.t_ns for d in log.streams])
    si = np.concatenate([np.full(d.rows, i) for i, d in enumerate(log.streams)])
    ri = np.concatenate([np.arange(d.rows) for d in log.streams])
    events = np.lexsort((ri, si, t))
    text = scenario.to_yaml() if scenario is not None else ''
    with BagWriter(path, topics, scenario_yaml=text, seed=scenario.seed if scenario is not None else None,
                   time_mode=scenario.time_mode if scenario is not None else '', overwrite=overwrite) as w:
        if scenario is not None:
            w.write_msg(T.SCENARIO, 0, fm.scenario(text))
        for e in events:
            d = log.streams[si[e]]
            i = int(ri[e])
            ns = int(t[e])
            v = d.values
            kind = d.stream.kind
            if kind == 'attitude':
                msg = fm.attitude(ns, int(v['step'][i]), v['pitch'][i], v['cross_pitch'][i], v['roll'][i])
            elif kind == 'gyro':
                msg = fm.gyro(ns, v['pitch_rate'][i], v['cross_pitch_rate'][i], v['roll_rate'][i])
            elif kind == 'fsm_command':
                msg = fm.fsm_command(ns, int(v['step'][i]), v['tip'][i], v['tilt'][i], v['integral_x'][i],
                                     v['integral_y'][i])
            elif kind == 'fsm_state':
                msg = fm.fsm_state(ns, int(v['step'][i]), v['tip'][i], v['tilt'][i])
            else:
                s = d.stream
                msg = fm.centroid(ns, s.name, s.camera_id, ROLE_CODES[s.role], v['frame_seq'][i], v['valid'][i],
                                  v['x_px'][i], v['y_px'][i], v['x_mm'][i], v['y_mm'][i],
                                  max(0, ns - ns_from_s(v['exposure_s'][i])), v['exposure_s'][i])
            w.write_msg(_topic(d), ns, msg)
    return dict(w.counts)


def default_like(log: ImportedLog | None = None) -> Path:
    """The repository's scenario a stub copies its guesses from: ``superbit_single.yaml``, or
    ``superbit_single_rsc.yaml`` for a log with a roll-sensor camera.

    Raises
    ------
    LogMappingError
        No ``scenarios/`` folder beside the package (give ``like=``, ``--like``).
    """
    rsc = log is not None and any(d.stream.role == 'roll_sensor' for d in log.cameras)
    name = DEFAULT_LIKE_RSC if rsc else DEFAULT_LIKE
    for up in Path(__file__).resolve().parents:
        p = up / 'scenarios' / name
        if p.is_file():
            return p
    raise LogMappingError(f'scenarios/{name} not found beside the package: give the scenario to copy the stub\'s '
                          'guesses from (--like SCENARIO)')


def _yaml_value(v) -> str:
    import yaml
    return yaml.safe_dump(v, default_flow_style=True, width=10 ** 6).replace('\n...', '').strip()


def _median_interval_ns(t_ns) -> int | None:
    return int(np.median(np.diff(t_ns))) if len(t_ns) > 1 else None


def scenario_stub(log: ImportedLog, like, like_name: str) -> tuple[str, str | None]:
    """A scenario for ``log``: what the mapping and the data tell, the rest copied from ``like`` and marked.

    Parameters
    ----------
    log : ImportedLog
    like : fgs_nodes.core.scenario.Scenario
        The scenario the guesses come from (the instrument a log does not describe: optics, gains,
        camera positions and noise, the disturbance of a rerun).
    like_name : str
        Its name in the comments.

    Returns
    -------
    (str, str or None)
        The YAML text, every key with a comment above it (``from the log: ...`` or ``GUESSED
        (like_name): <the schema's description>``), and None when the scenario loader accepts it as it
        stands, else the loader's message (also at the top of the text).
    """
    from ..core.scenario import FIXED_NODES, ScenarioError, from_document, parse_yaml
    doc = like.to_document()
    st = doc['scenario']
    notes: dict[tuple[str, str], str] = {}
    guessed = f'GUESSED ({like_name})'

    def note(block, key, text):
        notes[(block, key)] = text

    st['name'] = log.mapping.name
    note('scenario', 'name', 'from the mapping (its name, else its file name)')
    st['description'] = f'imported by fgs import from {log.mapping.path.name}'
    note('scenario', 'description', 'what the scenario is for')
    st['time_mode'] = 'realtime'
    note('scenario', 'time_mode', 'from the log: it was recorded on a wall clock (replay QoS; lockstep reruns '
                                  'it in simulated time)')
    steps = [d for d in log.streams if d.stream.kind in ('attitude', 'fsm_command', 'fsm_state')]
    dt_ns = next((m for m in (_median_interval_ns(d.t_ns) for d in steps) if m), None)
    dt_spec = spec_table('disturbance')['dt_s']
    if dt_ns is not None and dt_spec.min <= dt_ns * 1e-9 <= dt_spec.max:
        st["dt_s"] = round(dt_ns / 1000) / 1e6
        src = next(d for d in steps if _median_interval_ns(d.t_ns))
        note('scenario', 'dt_s', f'from the log: median sample interval of {_topic(src)}, to the microsecond')
    dt = st['dt_s']
    if steps:
        n = max(int(d.values['step'].max() - d.values['step'].min()) + 1 for d in steps)
        st['duration_s'] = n * dt
        note('scenario', 'duration_s', f'from the log: {n} steps of dt_s (the longest per-step stream)')
    else:
        end_ns = max(int(d.t_ns[-1]) for d in log.streams)
        st['duration_s'] = (math.floor(end_ns * 1e-9 / dt) + 1) * dt
        note('scenario', 'duration_s', 'from the log: its span, to a whole step')
    cams = log.cameras
    like_blocks = {c: doc[c]['ros__parameters'] for c in like.cameras}
    if cams:
        for c in like.cameras:
            doc.pop(c)
        st['cameras'] = [d.stream.name for d in cams]
        note('scenario', 'cameras', 'from the mapping (its centroids blocks)')
    own = own_table('fsc_camera')
    new_blocks = {}
    for d in cams:
        s = d.stream
        src = s.name if s.name in like_blocks else next(
            (c for c in like.cameras if like_blocks[c]['role'] == s.role), like.cameras[0])
        block = dict(like_blocks[src])
        where = guessed if src == s.name else f'GUESSED ({like_name}, {src}\'s block)'
        for key in block:
            note(s.name, key, f'{where}: {own[key].description}')
        block.update(camera_id=s.camera_id, role=s.role, pixel_um=s.pixel_um)
        for key in ('camera_id', 'role', 'pixel_um'):
            note(s.name, key, f'from the mapping ({s.key}.{key})')
        if d.rows >= 2:
            span_s = (int(d.t_ns[-1]) - int(d.t_ns[0])) * 1e-9
            block['rate_hz'] = float(f'{(d.rows - 1) / span_s:.6g}')
            note(s.name, 'rate_hz', f'from the log: mean frame rate over {d.rows} frames')
            if d.rows >= 3:
                block['rate_sigma_hz'] = float(f'{np.std(1e9 / np.diff(d.t_ns)):.6g}')
                note(s.name, 'rate_sigma_hz', 'from the log: standard deviation of 1 / frame interval')
            if block['rate_hz'] < block['min_rate_hz']:
                block['min_rate_hz'] = float(f'{block["rate_hz"] / 2:.6g}')
                note(s.name, 'min_rate_hz', f'GUESSED: half the measured rate ({own["min_rate_hz"].description})')
        if 'exposure' in s.columns:
            block['exposure_s'] = float(np.median(d.values['exposure_s']))
            note(s.name, 'exposure_s', 'from the log: median exposure')
        new_blocks[s.name] = {'ros__parameters': block}
    if cams:   # camera blocks where the loader puts them: after the disturbance and the plant
        head = {k: doc[k] for k in doc if k in ('scenario',) + FIXED_NODES[:2]}
        tail = {k: doc[k] for k in doc if k not in head}
        doc = {**head, **new_blocks, **tail}
    est = doc['estimator']['ros__parameters']
    if cams:
        inputs = [d.stream.name for d in cams if d.stream.role != 'roll_sensor'] or [cams[0].stream.name]
        est['inputs'] = inputs
        note('estimator', 'inputs', 'from the mapping: its cameras that are not roll sensors')
        active = [d.stream.name for d in cams if d.stream.role == 'active']
        est['active_camera'] = active[0] if active else inputs[0]
        note('estimator', 'active_camera', 'from the mapping: the camera with role active' if active else
             f'GUESSED: the first input ({spec_table("estimator")["active_camera"].description})')
        if any(d.stream.role == 'estimator_input' for d in cams):
            est['mode'] = 'multi'
            note('estimator', 'mode', 'from the mapping: cameras with role estimator_input (multi-star)')
        elif active:
            est['mode'] = 'single'
            note('estimator', 'mode', 'from the mapping: a camera with role active (single-star)')
        if len(est['weights']) != len(inputs):
            est['weights'] = [1.0] * len(inputs)
            note('estimator', 'weights', 'GUESSED: equal weights, one per input')
    has_gyro = log.stream('gyro') is not None
    problem = None
    try:
        from_document(parse_yaml(_emit(doc, notes, guessed, '')), source=None)
    except ScenarioError as exc:
        problem = str(exc).replace('<scenario>: ', '')
    head = [f'# Scenario stub written by `fgs import` for {log.mapping.path.name}.',
            '# Values marked "from the log" / "from the mapping" come from the data; values marked GUESSED are',
            f'# copied from {like_name} (the instrument: optics, gains, camera positions and noise, the',
            '# disturbance of a rerun), which a log does not hold. Check and complete them, then put the',
            '# scenario into the bag:  fgs import MAPPING --out DIR --force --scenario DIR/scenario.yaml',
            '# To rerun the emulator on the logged attitude: fgs attitude-csv DIR/bag attitude.csv, then set',
            '# disturbance.attitude_csv to that file.']
    if has_gyro:
        head.append(f'# The log\'s gyro rates are in the bag on {T.GYRO} (sensor_msgs/Imu angular_velocity).')
    if problem:
        head += ['#', '# NOTE: the scenario loader refuses this stub as it stands; fix this first:', f'#   {problem}']
    return _emit(doc, notes, guessed, '\n'.join(head) + '\n'), problem


def _emit(doc: dict, notes: dict, guessed: str, head: str) -> str:
    """The document as YAML, each key with its comment line above it."""
    from ..core.scenario import FIXED_NODES
    lines = [head.rstrip('\n')] if head else []
    for block, body in doc.items():
        lines.append(f'{block}:')
        if block == 'scenario':
            items, indent = body.items(), '  '
            table = {p.name: p for p in SCENARIO_SETTINGS}
        else:
            lines.append('  ros__parameters:')
            items, indent = body['ros__parameters'].items(), '    '
            node_type = block if block in FIXED_NODES else 'fsc_camera'
            table = own_table(node_type)
        for key, value in items:
            text = notes.get((block, key))
            if text is None:
                spec = table.get(key)
                text = f'{guessed}: {spec.description}' if spec is not None else guessed
            lines.append(f'{indent}# {text}')
            lines.append(f'{indent}{key}: {_yaml_value(value)}')
        lines.append('')
    return '\n'.join(lines)


def import_log(mapping, out, *, scenario=None, like=None, force: bool = False) -> dict:
    """Import the log a mapping file describes into the run folder ``out``.

    Parameters
    ----------
    mapping : path-like
        The mapping file (:mod:`fgs_nodes.bag.logmap`).
    out : path-like
        Folder to write: ``bag/``, ``import.json`` and (without ``scenario``) ``scenario.yaml``.
    scenario : path-like, optional
        A completed scenario (e.g. the stub): stored in the bag (``/fgs/scenario`` and the metadata);
        its cameras must include the mapping's, with the same ``camera_id``, ``role`` and ``pixel_um``.
    like : path-like, optional
        The scenario the stub's guesses come from (default :func:`default_like`).
    force : bool
        Replace ``bag/``, ``import.json`` and ``scenario.yaml`` in a non-empty ``out`` (other files are
        kept: with ``scenario`` given, ``scenario.yaml`` is not written, so a completed stub stays).

    Returns
    -------
    dict
        What ``import.json`` holds.

    Raises
    ------
    LogMappingError
        The mapping or a table (nothing is written).
    ScenarioError
        ``scenario`` or ``like`` does not load.
    BagError
        ``out`` is not empty (without ``force``), or is a file.
    """
    from ..core.scenario import load_scenario
    log = read_log(mapping)
    out = Path(out)
    sc = stub = problem = None
    like_path = None
    if scenario is not None:
        sc = load_scenario(scenario)
        _check_scenario(sc, log, str(Path(scenario)))
    else:
        like_path = Path(like) if like is not None else default_like(log)
        stub, problem = scenario_stub(log, load_scenario(like_path), like_path.name)
    _check_out(out, force, (BAG_NAME, REPORT_NAME) + (() if sc is not None else (STUB_NAME,)))
    out.mkdir(parents=True, exist_ok=True)
    counts = _write_bag(log, out / BAG_NAME, scenario=sc, overwrite=force)
    report = {
        'mapping': str(log.mapping.path), 'bag': str(out / BAG_NAME),
        'scenario': str(scenario) if sc is not None else None,
        'scenario_stub': str(out / STUB_NAME) if stub is not None else None,
        'stub_guesses_from': str(like_path) if like_path is not None else None,
        'stub_problem': problem,
        'epoch_start_ns': log.epoch_start_ns,
        'epoch_start_s': _ns_text(log.epoch_start_ns) if log.epoch_start_ns is not None else None,
        'streams': {d.stream.key: {
            'topic': _topic(d), 'type': _type(d), 'file': str(d.stream.file), 'rows': d.rows,
            'first_s': int(d.t_ns[0]) * 1e-9, 'last_s': int(d.t_ns[-1]) * 1e-9,
            'time': {'column': d.stream.time.column, 'unit': d.stream.time.unit, 'base': d.stream.time.base,
                     'offset_s': d.stream.time.offset_ns * 1e-9},
            'columns': d.stream.columns, 'conversions': d.conversions, 'filled': d.filled,
            **({'camera_id': d.stream.camera_id, 'role': d.stream.role, 'pixel_um': d.stream.pixel_um}
               if d.stream.kind == 'centroid' else {})} for d in log.streams},
        'messages': counts,
    }
    if stub is not None:
        atomic_write_text(out / STUB_NAME, stub)
    atomic_write_text(out / REPORT_NAME, json.dumps(report, indent=2) + '\n')
    return report
