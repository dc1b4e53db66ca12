"""Property: a mutated shipped scenario is either refused with a clear error that names the file and
the key (within a second), or it is a valid scenario whose run gives only finite metrics. Never a
traceback, a hang or a NaN.

Mutations (hypothesis draws them): a value replaced by an odd one (NaN, inf, huge, negative, wrong
type), a number scaled by a large or negative factor, a key deleted or added, a block deleted,
renamed or given a wrong type, a list grown or emptied, the YAML text cut short or a block repeated.
"""
import copy
import math
import os
import re
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, Phase, event, given, settings
from hypothesis import strategies as st

from fgs_nodes.core.attitude_series import AttitudeSeriesError
from fgs_nodes.core.engine import run
from fgs_nodes.core.params import SCENARIO_SETTINGS, spec_table
from fgs_nodes.core.scenario import ScenarioError, load_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(p for p in (REPO_ROOT / "scenarios").glob("*.yaml") if p.name != "study_reference.yaml")
DOCS = {p.stem: load_scenario(p).to_document() for p in SHIPPED}
EXAMPLES = int(os.environ.get("FGS_FUZZ_EXAMPLES", "250"))  # more for a longer local search
# the suite draws the same mutants every run (derandomized: a run's verdict does not depend on luck);
# FGS_FUZZ_RANDOM=1 draws new ones each run, for a local search (with FGS_FUZZ_EXAMPLES=2000 or so)
RANDOM = os.environ.get("FGS_FUZZ_RANDOM", "") not in ("", "0")
MAX_STEPS = 2000  # valid mutants run this many steps at most (duration capped), to keep the test short

ODD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 0.0, -0.5, 1e-300, 1e6, -1e6, 1e300, 2000.0, 5000.0]),
    st.integers(min_value=-2 ** 40, max_value=2 ** 40),
    st.booleans(), st.none(), st.text(max_size=6),
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), max_size=3),
    st.lists(st.text(max_size=3), max_size=3),
    st.dictionaries(st.text(min_size=1, max_size=3), st.integers(), max_size=2),
)
KINDS = ("value", "plausible", "scale", "delete_key", "add_key", "delete_block", "rename_block", "block_type", "list",
         "truncate", "repeat_block")


def plausible(spec):
    """Values of the spec's own type and range (extremes included): what only the cross-key rules,
    the physics and the engine can refuse or must survive."""
    if spec.choices:
        return st.sampled_from(spec.choices)
    lo = spec.min if spec.min is not None else -1e4
    hi = spec.max if spec.max is not None else max(lo + 1.0, 1e4)
    num = st.one_of(st.floats(min_value=lo, max_value=hi, exclude_min=spec.min_exclusive),
                    st.sampled_from([lo, hi]).filter(lambda v: not (spec.min_exclusive and v == lo)))
    return {"float": num, "int": st.integers(min_value=int(lo), max_value=int(min(hi, 2 ** 31))),
            "bool": st.booleans(), "str": st.text(max_size=8), "float_list": st.lists(num, max_size=4),
            "str_list": st.lists(st.sampled_from(["fsc1", "fsc2", "rsc", "x"]), max_size=3)}[spec.type]


def _spec(doc, block, key):
    if block == "scenario":
        return {p.name: p for p in SCENARIO_SETTINGS}.get(key)
    node_type = block if block in ("disturbance", "optics_plant", "estimator", "fsm_controller") else "fsc_camera"
    return spec_table(node_type).get(key)


@st.composite
def mutants(draw):
    """(YAML text, what was mutated: (kind, block, key))."""
    doc = copy.deepcopy(DOCS[draw(st.sampled_from(sorted(DOCS)))])
    block = draw(st.sampled_from(sorted(doc)))
    body = doc[block] if block == "scenario" else doc[block]["ros__parameters"]
    key = draw(st.sampled_from(sorted(body))) if body else None
    kind = draw(st.sampled_from(KINDS))
    if kind == "value" and key:
        body[key] = draw(ODD)
    elif kind == "plausible" and key and _spec(doc, block, key) is not None:
        body[key] = draw(plausible(_spec(doc, block, key)))
    elif kind == "scale" and key and isinstance(body[key], (int, float)) and not isinstance(body[key], bool):
        body[key] = body[key] * draw(st.sampled_from([-1.0, 1e-9, 1e3, 1e6, 1e12]))
    elif kind == "delete_key" and key:
        del body[key]
    elif kind == "add_key":
        key = draw(st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12))
        body[key] = draw(ODD)
    elif kind == "delete_block":
        del doc[block]
    elif kind == "rename_block":
        doc[block + draw(st.sampled_from(["_x", "2", "s"]))] = doc.pop(block)
    elif kind == "block_type":
        doc[block] = draw(ODD)
    elif kind == "list" and key and isinstance(body[key], list):
        body[key] = body[key] + body[key][:1] if draw(st.booleans()) else []
    text = yaml.safe_dump(doc, sort_keys=False)
    if kind == "truncate":
        text = text[:draw(st.integers(min_value=0, max_value=len(text)))]
    elif kind == "repeat_block":
        i = text.find(f"\n{block}:")
        j = text.find("\n", i + 1) if i >= 0 else -1
        nxt = re.search(r"\n\S", text[j:]) if j >= 0 else None
        if nxt:
            text = text + text[i + 1:j + nxt.start() + 1]
    return text, (kind, block, key)


def _numbers(x, path="metrics"):
    """Every number in a JSON-like structure, with its path."""
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _numbers(v, f"{path}.{k}")
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            yield from _numbers(v, f"{path}[{i}]")
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield path, x


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                       HealthCheck.function_scoped_fixture],
          **({} if RANDOM else {"derandomize": True, "database": None}))
@given(mutant=mutants())
def test_a_mutated_scenario_is_refused_clearly_or_runs_finite(tmp_path, mutant):
    text, (kind, block, key) = mutant
    path = tmp_path / "mutant.yaml"
    path.write_text(text)
    t0 = time.thread_time()   # this thread's CPU time: neither a loaded machine nor BLAS threads still spinning
    #                           after the previous example's run lengthen it (process_time counts those)
    try:
        sc = load_scenario(path)
    except ScenarioError as exc:
        elapsed = time.thread_time() - t0
        msg = str(exc)
        event(f"refused: {kind}")
        assert elapsed < 1.0, f"refusing took {elapsed:.2f} s of CPU (nothing is run first): {msg}"
        assert msg.startswith(f"{path.resolve()}: "), msg
        named = msg[len(str(path.resolve())) + 2:]
        # a key path (block.ros__parameters.key / scenario.key / block: ...) or a YAML line
        assert re.match(r"(scenario|\w+)(\.ros__parameters)?(\.('[^']*'|[\w*/.]+))?: |not valid YAML: |"
                        r"expected a mapping", named), msg
        return
    if sc.n_steps > MAX_STEPS:
        d = MAX_STEPS * sc.dt_s
        sc = sc.with_overrides(duration_s=d, settle_s=min(sc.settings["settle_s"], d / 2))
    try:
        metrics = run(sc).metrics()
    except AttitudeSeriesError as exc:  # a mutated attitude_csv path: the error names the file
        assert "attitude" in str(exc).lower() or str(sc.nodes["disturbance"]["attitude_csv"]) in str(exc), str(exc)
        return
    event(f"ran: {kind}")
    bad = [(p, v) for p, v in _numbers(metrics) if not math.isfinite(v)]
    assert bad == [], f"{kind} {block}.{key}: non-finite metrics {bad[:5]}"


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_of_mutation_is_drawn(kind):
    """The strategy reaches every kind (else the property above would test less than it says). The first example
    found is the answer: not shrunk (that took ~90 % of the time and proves nothing more)."""
    from hypothesis import find
    found = find(mutants(), lambda m: m[1][0] == kind,
                 settings=settings(max_examples=2000, database=None, phases=[Phase.generate]))
    assert found[1][0] == kind
