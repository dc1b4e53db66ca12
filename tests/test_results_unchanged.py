"""Every result from the shipped scenarios is what tests/data/golden_results.json holds, to the last bit.

The file was written by ``python tools/golden_results.py --write`` (see its docstring for what it
holds: ``fgs study`` at its defaults, the engine's metrics of every shipped scenario, and the bag
evaluation and per-topic message digests of the same runs recorded as bags). A refactor must leave
it unchanged; a change meant to change results regenerates it and says so in its commit.
"""
import importlib.util
import json
import math
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("golden_results", REPO / "tools" / "golden_results.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _diff(a, b, path, out):
    """Paths where ``a`` and ``b`` differ (exact: floats bit-equal, NaN equal to NaN)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'golden' if k in b else 'now'}")
            else:
                _diff(a[k], b[k], f"{path}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            _diff(x, y, f"{path}[{i}]", out)
    elif isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return
    elif type(a) is not type(b) or a != b:
        out.append(f"{path}: now {a!r}, golden {b!r}")


@pytest.fixture(scope="module")
def now():
    return _tool().compute()


@pytest.mark.parametrize("section", ["study", "engine", "bag"])
def test_results_equal_the_golden_file(now, section):
    golden = json.loads((REPO / "tests" / "data" / "golden_results.json").read_text())
    assert set(golden[section]) == set(now[section]), "the shipped scenarios changed: regenerate on purpose"
    out = []
    _diff(now[section], golden[section], section, out)
    assert not out, f"{len(out)} values differ from tests/data/golden_results.json:\n" + "\n".join(out[:30])


def test_the_comparison_can_fail():
    out = []
    _diff({"a": [1.0, 0.5]}, {"a": [1.0, 0.5000000000000001]}, "x", out)
    _diff({"a": 1}, {"a": 1.0}, "y", out)
    _diff({"n": float("nan")}, {"n": float("nan")}, "z", out)
    assert out == ["x.a[1]: now 0.5, golden 0.5000000000000001", "y.a: now 1, golden 1.0"]
