"""Scenario files: YAML with a ``scenario:`` block and one ``ros__parameters``
block per node, validated on load against :mod:`.params`.

A file may ``extends:`` another (a path relative to itself); its blocks are
merged key by key over the base. Every error names the file and the key and
says what was expected, before anything runs.

Overrides name a parameter by its path, ``block.key`` (``estimator.decay_s``,
``fsc1.noise_px``, ``scenario.duration_s``) or a bare ``key`` of the scenario
block (``duration_s``): :meth:`Scenario.with_overrides`, :func:`load_scenario`
and ``fgs sweep --set`` all resolve and check them here (:func:`set_value`,
:func:`get_value`).

An optional ``calibration:`` block (keys ``params.CALIBRATION_SETTINGS``, paths ``calibration.key``) derives
``optics_plant.empirical_gain`` from a flight's |k_fit| and geometry (:func:`.calibration.flight_gain`); the
derived value replaces the optics block's. A scenario without the block resolves exactly as before.
"""
from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .calibration import flight_gain
from .checks import node_problems
from .params import (CALIBRATION_SETTINGS, FROM_SCENARIO, OPTIONAL_NODE_TYPES, SCENARIO_NODE_TYPES,
                     SCENARIO_SETTINGS, UNSET_UNLESS_GIVEN, ParamSpec, own_table, spec_table)
from .timebase import n_steps


def dump_yaml(doc: Any) -> str:
    """``yaml.safe_dump(doc, sort_keys=False)``'s text, written by libyaml's emitter (some 5 times faster) where the
    two write the same: the emitters fold a long escaped (double-quoted) string differently, so a string that is
    not printable ASCII must fit on its line; else PyYAML's."""
    c_dumper = getattr(yaml, "CSafeDumper", None)
    return yaml.dump(doc, Dumper=c_dumper if c_dumper is not None and _no_fold(doc, 0) else yaml.SafeDumper,
                     sort_keys=False)


def _no_fold(v: Any, indent: int) -> bool:
    """True if no escaped string of ``v`` (a mapping or sequence written in block style at ``indent``) reaches the
    emitters' 80-column fold; every key printable ASCII."""
    def fits(x, column):
        return not isinstance(x, str) or (x.isascii() and x.isprintable()) or \
            column + len(x.encode("unicode_escape")) + 2 <= 76
    if isinstance(v, dict):
        for k, x in v.items():
            if not (isinstance(k, str) and k.isascii() and k.isprintable()):
                return False
            if not (_no_fold(x, indent + 2) if isinstance(x, (dict, list, tuple)) else fits(x, indent + len(k) + 2)):
                return False
        return True
    return all(_no_fold(x, indent + 2) if isinstance(x, (dict, list, tuple)) else fits(x, indent + 2) for x in v)

FIXED_NODES = tuple(t for t in SCENARIO_NODE_TYPES if t != "fsc_camera" and t not in OPTIONAL_NODE_TYPES)
OPTIONAL_NODES = OPTIONAL_NODE_TYPES  # a block named like the type adds the node (``gyro``)
SCENARIO_KEYS: dict[str, ParamSpec] = {p.name: p for p in SCENARIO_SETTINGS}
CALIBRATION_KEYS: dict[str, ParamSpec] = {p.name: p for p in CALIBRATION_SETTINGS}
TOP_BLOCKS = ("scenario", "calibration")  # top-level blocks that are not nodes
# scenario settings that nodes receive as parameters: set once, in the scenario block
FROM_SCENARIO_KEYS = frozenset(p.name for specs in FROM_SCENARIO.values() for p in specs)
LIVENESS_MIN_S = 5.0   # [s] the node graph's liveness bound at least (Scenario.liveness_bound_s)
LIVENESS_FRAMES = 3    # and at least this many frame intervals of the slowest camera


class ScenarioError(ValueError):
    """A scenario file is missing, malformed or has a bad value."""


@dataclass(frozen=True)
class Scenario:
    """A resolved, validated scenario.

    Attributes
    ----------
    name : str
    source : pathlib.Path or None
        The file it was loaded from.
    settings : dict
        The ``scenario:`` block, defaults filled in.
    nodes : dict
        ``{node_name: {param: value}}`` for every node, defaults filled in and
        the scenario settings each node receives (``params.FROM_SCENARIO``: seed,
        dt_s, duration_s, time_mode, ...) copied in from ``settings``.
    node_types : dict
        ``{node_name: node_type}`` (cameras are ``fsc_camera``).
    calibration : dict
        The ``calibration:`` block, defaults filled in (empty without one: ``empirical_gain`` as given).
    """

    name: str
    source: Path | None
    settings: dict[str, Any]
    nodes: dict[str, dict[str, Any]]
    node_types: dict[str, str] = field(default_factory=dict)
    calibration: dict[str, Any] = field(default_factory=dict)

    @property
    def seed(self) -> int:
        return self.settings["seed"]

    @property
    def dt_s(self) -> float:
        return self.settings["dt_s"]

    @property
    def duration_s(self) -> float:
        return self.settings["duration_s"]

    @property
    def cameras(self) -> list[str]:
        return list(self.settings["cameras"])

    @property
    def time_mode(self) -> str:
        return self.settings["time_mode"]

    @property
    def liveness_bound_s(self) -> float:
        """[s] the node graph's liveness bound: ``liveness_s`` when set, else max(:data:`LIVENESS_MIN_S`,
        :data:`LIVENESS_FRAMES` frame intervals of the slowest camera)."""
        given = float(self.settings.get("liveness_s") or 0.0)
        if given > 0:
            return given
        rates = [float(self.nodes[c]["rate_hz"]) for c in self.cameras if self.nodes.get(c, {}).get("rate_hz")]
        return max(LIVENESS_MIN_S, LIVENESS_FRAMES / min(rates)) if rates else LIVENESS_MIN_S

    @property
    def on_silent_node(self) -> str:
        """``stop`` (default) or ``continue``: what a node silent past the liveness bound does to a realtime run."""
        return str(self.settings.get("on_silent_node") or "stop")

    @property
    def n_steps(self) -> int:
        """Plant steps of the run, ``round(duration_s / dt_s)``; step k is at ``t = k dt_s``."""
        return n_steps(self.duration_s, self.dt_s)

    def with_overrides(self, values: Mapping[str, Any] | None = None, /, **settings: Any) -> "Scenario":
        """A copy with parameters replaced by path, re-validated as a whole.

        Parameters
        ----------
        values : mapping of str to value, optional
            ``{path: value}``; a path is ``block.key`` (``"estimator.decay_s"``, ``"fsc1.noise_px"``,
            ``"scenario.seed"``) or a bare key of the ``scenario:`` block (``"duration_s"``), the paths
            of ``fgs sweep --set``. Applied in order.
        **settings
            ``scenario:`` settings by name (``duration_s=30.0``), applied after ``values``.

        Returns
        -------
        Scenario
            The new scenario; this one is unchanged.

        Raises
        ------
        ScenarioError
            Naming the path and what was expected: an unknown block or key, a value of the wrong type,
            NaN or inf, out of range (:func:`set_value`); or a rule across keys the new values break.

        Examples
        --------
        >>> sc = load_scenario("scenarios/superbit_multi.yaml")             # doctest: +SKIP
        >>> sc.with_overrides({"estimator.decay_s": 0.5, "duration_s": 30})  # doctest: +SKIP
        """
        doc = self.to_document()
        apply_overrides(doc, values, **settings)
        return from_document(doc, source=self.source)

    def without(self, node: str) -> "Scenario":
        """A copy without node ``node``'s block (``"roll_actuator"``), re-validated as a whole; this one is unchanged.

        Raises
        ------
        ScenarioError
            ``node`` is not a block of the scenario, or the rest refuses to stand without it (a camera the
            ``scenario:`` block lists).
        """
        doc = self.to_document()
        if node not in self.nodes:
            raise ScenarioError(f"{self.source or '<scenario>'}: no block {node!r} to remove")
        del doc[node]
        return from_document(doc, source=self.source)

    def value(self, path: str) -> Any:
        """The value at ``path`` (``"estimator.decay_s"``, ``"duration_s"``; see :meth:`with_overrides`).

        Raises
        ------
        ScenarioError
            An unknown block or key, naming the path.
        """
        return get_value(self.to_document(), path)

    def to_document(self) -> dict[str, Any]:
        """The resolved scenario as a YAML-ready document (no ``extends``)."""
        settings = {k: v for k, v in self.settings.items() if k != "extends"}
        doc: dict[str, Any] = {"scenario": copy.deepcopy(settings)}
        if self.calibration:
            doc["calibration"] = copy.deepcopy(self.calibration)
        for node, params in self.nodes.items():
            doc[node] = {"ros__parameters": {k: copy.deepcopy(v) for k, v in params.items()
                                             if k not in FROM_SCENARIO_KEYS}}
        return doc

    def to_yaml(self) -> str:
        return dump_yaml(self.to_document())

    def ros_parameters(self, node: str) -> dict[str, Any]:
        """The ROS parameters of scenario node ``node`` (``params.SCHEMA`` of its type).

        Its block with the scenario settings it receives (seed, dt_s, duration_s,
        time_mode, ...); the ``optics_plant`` also gets every camera's own block
        as the nested parameters ``camera.<name>.<key>``, from which it builds
        the same plant model as the engine, and the ``estimator`` those of its
        inputs (ids, detector sizes and frame rates its input checks use).
        A ``kalman`` estimator also gets the ``optics_plant`` block as
        ``optics.<key>`` (its image-motion and FSM Jacobians come from the plant
        model) and, gyro-aided, the ``gyro`` block as ``gyro.<key>`` (rate and
        noise: the filter's process noise); the ``gyro`` node gets the
        ``disturbance`` block as ``disturbance.<key>`` (it samples the same
        attitude the plant is driven by); with a ``roll_actuator`` block, the
        ``optics_plant`` gets it as ``roll_actuator.<key>`` (where the roll
        actuator's angle acts, and its initial angle).
        """
        p = copy.deepcopy(self.nodes[node])
        if node in ("optics_plant", "estimator"):
            own = own_table("fsc_camera")
            names = self.cameras if node == "optics_plant" else p["inputs"]
            p["camera"] = {c: {k: copy.deepcopy(v) for k, v in self.nodes[c].items() if k in own} for c in names}
        if node == "estimator" and p["mode"] == "kalman":
            p["optics"] = self._own_block("optics_plant")
            if p["gyro_aided"]:
                p["gyro"] = self._own_block("gyro")
        if self.node_types.get(node) == "gyro":
            p["disturbance"] = self._own_block("disturbance")
        if node == "optics_plant" and "roll_actuator" in self.nodes:
            p["roll_actuator"] = self._own_block("roll_actuator")
        return p

    def _own_block(self, node: str) -> dict[str, Any]:
        """A copy of node ``node``'s own keys (its type's ``params.OWN``, without the scenario settings)."""
        own = own_table(self.node_types[node])
        return {k: copy.deepcopy(v) for k, v in self.nodes[node].items() if k in own}


class _UniqueKeyLoader(yaml.SafeLoader):
    """A SafeLoader that refuses a key given twice in one mapping (plain YAML keeps the last, silently)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _value in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} given twice (first on line {seen[key] + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str, *, written: bool = False):
    """YAML text to Python objects, refusing duplicated keys (``yaml.YAMLError`` naming the line).

    ``written``: the text is :meth:`Scenario.to_yaml`'s (a sweep point's, a batch exposure's), whose keys are
    unique by construction: parsed by libyaml when PyYAML has it (the same objects, some eight times faster)."""
    if written:
        return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", _UniqueKeyLoader))
    return yaml.load(text, Loader=_UniqueKeyLoader)


def _read(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ScenarioError(f"{path}: scenario file not found")
    try:
        doc = parse_yaml(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a text (UTF-8) file: byte {exc.start} ({exc.object[exc.start]:#04x}) "
                            "is not UTF-8; a scenario is YAML text") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file ({exc.strerror or exc})") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        raise ScenarioError(f"{path}: not valid YAML: {where}{exc.problem or exc}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise ScenarioError(f"{path}: expected a mapping of blocks at the top level")
    return doc


def _check_block(where: str, block: Any, table: dict[str, ParamSpec]) -> dict[str, Any]:
    if not isinstance(block, dict):
        raise ScenarioError(f"{where}: expected a mapping of keys")
    out = {}
    for key, value in block.items():
        if key not in table:
            name = key if isinstance(key, str) and key.isidentifier() else repr(key)
            raise ScenarioError(f"{where}.{name}: unknown key (known: {', '.join(sorted(table))})")
        try:
            out[key] = table[key].check(value)
        except ValueError as exc:
            raise ScenarioError(f"{where}.{key}: {exc}") from None
    return out


def _block_type(node: str) -> str:
    """The node type of a scenario block named ``node`` (any name not a fixed or optional node is a camera)."""
    return node if node in FIXED_NODES or node in OPTIONAL_NODES else "fsc_camera"


def split_path(path: str) -> tuple[str, str]:
    """``"block.key"`` -> ``(block, key)``; a bare ``"key"`` is the scenario block's: ``("scenario", key)``.

    Raises
    ------
    ScenarioError
        ``path`` is not a string of one or two dot-separated names.
    """
    parts = path.split(".") if isinstance(path, str) else []
    if not 1 <= len(parts) <= 2 or not all(p.isidentifier() for p in parts):
        raise ScenarioError(f"{path!r}: expected a parameter path block.key (estimator.decay_s) or a scenario "
                            "key (duration_s)")
    return ("scenario", parts[0]) if len(parts) == 1 else (parts[0], parts[1])


def path_spec(doc: Mapping[str, Any], path: str) -> ParamSpec:
    """The :class:`~.params.ParamSpec` a scenario document ``doc`` has at ``path`` (see :func:`split_path`).

    Raises
    ------
    ScenarioError
        Naming the path: no such block in ``doc``, or no such key in the block's type.
    """
    block, key = split_path(path)
    if block == "scenario":
        table, what, kind = SCENARIO_KEYS, "the scenario block", ""
    elif block == "calibration" and block in doc:
        table, what, kind = CALIBRATION_KEYS, "the calibration block", ""
    elif block in doc:
        kind = _block_type(block)
        table, what, kind = own_table(kind), f"block {block!r}", (f"an {kind}; " if kind != block else "")
    else:
        raise ScenarioError(f"{path}: no block {block!r} in the scenario (blocks: scenario, "
                            f"{', '.join(b for b in doc if b != 'scenario')})")
    if key == "extends":
        raise ScenarioError(f"{path}: not an override (extends is read when a file is loaded)")
    if key not in table:
        if key in FROM_SCENARIO_KEYS:
            raise ScenarioError(f"{path}: a scenario setting, set once for every node: scenario.{key}")
        near = difflib.get_close_matches(key, list(table), n=3)
        hint = f"did you mean {' or '.join(near)}?" if near else f"known: {', '.join(sorted(table))}"
        raise ScenarioError(f"{path}: not a parameter of {what} ({kind}{hint})")
    return table[key]


def get_value(doc: Mapping[str, Any], path: str) -> Any:
    """The value at ``path`` in a resolved scenario document (:meth:`Scenario.to_document`).

    Raises
    ------
    ScenarioError
        An unknown block or key (:func:`path_spec`), or a key the document does not hold.
    """
    path_spec(doc, path)
    block, key = split_path(path)
    src = doc.get(block, {}) if block in TOP_BLOCKS else doc[block].get("ros__parameters") or {}
    if key not in src:
        raise ScenarioError(f"{path}: not set in the scenario")
    return src[key]


def set_value(doc: dict[str, Any], path: str, value: Any) -> None:
    """Set ``path`` in scenario document ``doc`` to ``value``, checked against the schema first.

    The value is checked alone (type, finite, range, choices: :meth:`~.params.ParamSpec.check`); rules
    across keys are :func:`from_document`'s.

    Raises
    ------
    ScenarioError
        Naming the path and what was expected (``estimator.decay_s: expected a number, got 'fast'``).
    """
    spec = path_spec(doc, path)
    try:
        checked = spec.check(value)
    except ValueError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    block, key = split_path(path)
    if block in TOP_BLOCKS:
        doc.setdefault(block, {})[key] = checked
    else:
        if not isinstance(doc[block].get("ros__parameters"), dict):
            doc[block]["ros__parameters"] = {}
        doc[block]["ros__parameters"][key] = checked


def apply_overrides(doc: dict[str, Any], values: Mapping[str, Any] | None = None, /, **settings: Any) -> None:
    """:func:`set_value` for each ``{path: value}`` of ``values`` in order, then each ``scenario:`` setting of
    ``settings`` (``ScenarioError`` at the first bad one)."""
    if values is not None and not isinstance(values, Mapping):
        raise ScenarioError(f"overrides: expected a mapping of path to value, got {values!r}")
    for path, value in [*(values or {}).items(), *settings.items()]:
        set_value(doc, path, value)


def _blocks_of(where: str, doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Node blocks of one document, each key checked against its node type's schema."""
    blocks: dict[str, dict[str, Any]] = {}
    for node, body in doc.items():
        if node in TOP_BLOCKS:
            continue
        if not isinstance(body, dict) or set(body) != {"ros__parameters"}:
            raise ScenarioError(f"{where}: {node}: expected a block with exactly one key 'ros__parameters'")
        table = own_table(_block_type(node))
        params = body["ros__parameters"] or {}
        for key in params if isinstance(params, dict) else ():
            if key in FROM_SCENARIO_KEYS:
                raise ScenarioError(f"{where}: {node}.ros__parameters.{key}: set it in the scenario block, not per node")
        blocks[node] = _check_block(f"{where}: {node}.ros__parameters", params, table)
    return blocks


def _calibration_of(where: str, doc: dict[str, Any]) -> dict[str, Any] | None:
    """A document's ``calibration:`` block, its keys checked (None without one)."""
    if "calibration" not in doc:
        return None
    return _check_block(f"{where}: calibration", doc["calibration"] or {}, CALIBRATION_KEYS)


def _load_layers(path: Path, seen: tuple[Path, ...]) -> tuple[dict[str, Any], dict[str, dict[str, Any]],
                                                               dict[str, Any] | None]:
    path = path.resolve()
    if path in seen:
        raise ScenarioError(f"{path}: 'extends' forms a cycle")
    doc = _read(path)
    settings = _check_block(f"{path}: scenario", doc.get("scenario", {}), SCENARIO_KEYS)
    blocks = _blocks_of(str(path), doc)
    calibration = _calibration_of(str(path), doc)
    if settings.get("extends"):
        base_settings, base_blocks, base_cal = _load_layers(path.parent / settings["extends"], seen + (path,))
        for node, params in blocks.items():
            base_blocks[node] = {**base_blocks.get(node, {}), **params}
        settings, blocks = {**base_settings, **settings}, base_blocks
        if base_cal is not None:
            calibration = {**base_cal, **(calibration or {})}
    return settings, blocks, calibration


def from_document(doc: dict[str, Any], *, source: Path | None = None) -> Scenario:
    """Validate an in-memory scenario document (no ``extends``)."""
    where = str(source) if source else "<scenario>"
    settings = _check_block(f"{where}: scenario", doc.get("scenario", {}), SCENARIO_KEYS)
    return _finish(where, settings, _blocks_of(where, doc), source, _calibration_of(where, doc))


def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None, /, **settings: Any) -> Scenario:
    """Load, merge and validate a scenario file.

    Parameters
    ----------
    path : str or pathlib.Path
    overrides : mapping of str to value, optional
        ``{path: value}`` to replace after merging, before validation (``{"estimator.decay_s": 0.5}``;
        the paths of :meth:`Scenario.with_overrides`).
    **settings
        ``scenario:`` settings to replace (``duration_s=30.0``), after ``overrides``.

    Raises
    ------
    ScenarioError
        Naming the file, the block and key (or the override's path), and what was expected.
    """
    path = Path(path)
    settings_, blocks, calibration = _load_layers(path, ())
    where = str(path.resolve())
    doc: dict[str, Any] = {"scenario": settings_, **({} if calibration is None else {"calibration": calibration}),
                           **{n: {"ros__parameters": b} for n, b in blocks.items()}}
    apply_overrides(doc, overrides, **settings)
    blocks = {n: b["ros__parameters"] for n, b in doc.items() if n not in TOP_BLOCKS}
    return _finish(where, doc["scenario"], blocks, path.resolve(), doc.get("calibration"))


def _calibrate(where: str, calibration: dict[str, Any] | None, nodes: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The ``calibration:`` block with its defaults, and ``optics_plant.empirical_gain`` replaced by the gain it
    derives (:func:`.calibration.flight_gain`); ``{}`` and nothing changed without a block."""
    if calibration is None:
        return {}
    cal = dict(calibration)
    for key, spec in CALIBRATION_KEYS.items():
        if key not in cal:
            if spec.default is None:
                raise ScenarioError(f"{where}: calibration.{key}: required key missing ({spec.description})")
            cal[key] = copy.deepcopy(spec.default)
    gain = flight_gain(cal)
    try:
        gain = spec_table("optics_plant")["empirical_gain"].check(gain)
    except ValueError as exc:
        raise ScenarioError(f"{where}: calibration: the derived optics_plant.empirical_gain: {exc}") from None
    nodes["optics_plant"]["empirical_gain"] = gain
    return cal


def _finish(where: str, settings: dict[str, Any], blocks: dict[str, dict[str, Any]], source: Path | None,
            calibration: dict[str, Any] | None = None) -> Scenario:
    for key, spec in SCENARIO_KEYS.items():
        if key not in settings and key not in UNSET_UNLESS_GIVEN:
            if spec.default is None:
                raise ScenarioError(f"{where}: scenario.{key}: required key missing ({spec.description})")
            settings[key] = copy.deepcopy(spec.default)
    cameras = settings["cameras"]
    if len(set(cameras)) != len(cameras) or not cameras:
        raise ScenarioError(f"{where}: scenario.cameras: expected a non-empty list of distinct names")
    node_types = {n: n for n in FIXED_NODES}
    node_types.update({c: "fsc_camera" for c in cameras})
    clash = [c for c in cameras if c in OPTIONAL_NODES]
    if clash:
        raise ScenarioError(f"{where}: scenario.cameras: {clash[0]!r} is the name of a node type, not a camera name")
    node_types.update({n: n for n in OPTIONAL_NODES if n in blocks})
    nodes: dict[str, dict[str, Any]] = {}
    for node, params in blocks.items():
        if node not in node_types:
            raise ScenarioError(f"{where}: {node}: unknown node block (expected one of {', '.join(node_types)}; "
                                "cameras must be listed in scenario.cameras)")
        nodes[node] = dict(params)
    for node, node_type in node_types.items():
        if node not in nodes:
            raise ScenarioError(f"{where}: {node}: block missing")
        table = spec_table(node_type)
        for key, spec in table.items():
            if key in FROM_SCENARIO_KEYS:
                nodes[node][key] = copy.deepcopy(settings[key])
            elif key not in nodes[node]:
                if spec.default is None:
                    raise ScenarioError(f"{where}: {node}.ros__parameters.{key}: required key missing ({spec.description})")
                nodes[node][key] = copy.deepcopy(spec.default)
    cal = _calibrate(where, calibration, nodes)
    _cross_check(where, settings, nodes, node_types)
    optional = tuple(n for n in OPTIONAL_NODES if n in nodes)  # after the cameras: sensors, then estimator
    ordered = {n: nodes[n] for n in (*FIXED_NODES[:2], *cameras, *optional, *FIXED_NODES[2:])}
    return Scenario(settings["name"], source, settings, ordered, node_types, cal)


def _cross_check(where: str, settings: dict[str, Any], nodes: dict[str, dict[str, Any]],
                 node_types: dict[str, str]) -> None:
    cams = settings["cameras"]
    dt, steps = settings["dt_s"], n_steps(settings["duration_s"], settings["dt_s"])
    if steps < 2:
        raise ScenarioError(f"{where}: scenario.duration_s: {settings['duration_s']:g} s is {steps} step(s) of "
                            f"dt_s = {dt:g} s (expected at least 2 steps)")
    kept = steps - math.ceil(settings["settle_s"] / dt - 1e-9)
    if kept < 2:
        raise ScenarioError(f"{where}: scenario.settle_s: {settings['settle_s']:g} s leaves {max(kept, 0)} of the "
                            f"{steps} steps to evaluate (expected settle_s at most duration_s - 2 dt_s)")
    for cam in nodes["estimator"]["inputs"]:
        if cam not in cams:
            raise ScenarioError(f"{where}: estimator.ros__parameters.inputs: {cam!r} is not a camera (cameras: {cams})")
    est = nodes["estimator"]
    if est["mode"] == "kalman" and est["gyro_aided"] and "gyro" not in nodes:
        raise ScenarioError(f"{where}: estimator.ros__parameters.gyro_aided: mode kalman with gyro_aided needs a gyro "
                            "block (the gyro's samples drive the filter); add one, or set gyro_aided: false")
    roll = nodes.get("roll_actuator")
    if roll is not None and roll["architecture"] == "roll_stage" and est["mode"] == "kalman":
        raise ScenarioError(f"{where}: roll_actuator.ros__parameters.architecture: roll_stage with estimator mode "
                            "kalman is not modelled (the filter's model and the gyro do not see the roll stage); "
                            "use the derotator, or estimator mode rigid")
    gain = nodes.get("optics_plant", {}).get("empirical_gain")
    if est["mode"] == "kalman" and isinstance(gain, (int, float)) and gain == 0:
        raise ScenarioError(f"{where}: optics_plant.ros__parameters.empirical_gain: 0 moves no point of the focal "
                            "plane, so the Kalman estimator's model (image motion per rotation) is singular "
                            "(expected > 0 with estimator mode kalman)")
    for node, node_type in node_types.items():
        for key, message in node_problems(node_type, nodes[node], cameras={c: nodes[c] for c in cams}):
            raise ScenarioError(f"{where}: {node}.ros__parameters.{key}: {message}")
