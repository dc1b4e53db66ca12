"""Every result from the shipped scenarios is what tests/data/golden_results.json holds: exactly, but the
floats that may round differently on another CPU, which agree to a stated tolerance.

The file was written by ``python tools/golden_results.py --write``; its docstring says what it holds and
which values may be asserted exactly across machines (integers, flags, strings, counts, the recorded
messages' bytes but their floats, the cameras' time schedule) and which only to ``RTOL``/``ATOL`` (the
floats that pass through BLAS/LAPACK: the ray trace, the rigid fit, the Kalman filter's model). A refactor must
leave it unchanged; a change meant to change results regenerates it and says so in its commit.
"""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

REPO = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("golden_results", REPO / "tools" / "golden_results.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


TOOL = _tool()


@pytest.fixture(scope="module")
def now():
    return TOOL.compute()


@pytest.mark.parametrize("section", ["study", "engine", "bag"])
def test_results_equal_the_golden_file(now, section):
    golden = json.loads((REPO / "tests" / "data" / "golden_results.json").read_text())
    assert set(golden[section]) == set(now[section]), "the shipped scenarios changed: regenerate on purpose"
    out = TOOL.compare(now[section], golden[section], section)
    assert not out, f"{len(out)} values differ from tests/data/golden_results.json:\n" + "\n".join(out[:30])


# Values one CPU gave against the golden file's (an AMD EPYC with AVX2, OpenBLAS Haswell kernels, against
# the machine that wrote the file): relative 1.9e-11 and 9.4e-10.
OTHER_CPU = [
    ("engine.gigabit_asym_kalman.fsc_rms.fsc1.total_arcsec", 0.7858841747538007, 0.7858841747387912),
    ("engine.gigabit_asym_kalman.rotation_centre_mm[1]", 0.8330952099101063, 0.8330952106937711),
]


def _doc(path: str, value):
    """A document holding ``value`` at a dotted ``path`` (a trailing ``[i]`` is a list index)."""
    *parents, leaf = path.split(".")
    index = None
    if leaf.endswith("]"):
        leaf, index = leaf[:-1].split("[")
        value = [0.0] * int(index) + [value]
    doc = {leaf: value}
    for p in reversed(parents):
        doc = {p: doc}
    return doc


@pytest.mark.parametrize("path, now_value, golden_value", OTHER_CPU)
def test_another_cpus_rounding_passes(path, now_value, golden_value):
    assert TOOL.compare(_doc(path, now_value), _doc(path, golden_value)) == []


@pytest.mark.parametrize("path, _now, golden_value", OTHER_CPU)
def test_ten_times_the_tolerance_fails(path, _now, golden_value):
    off = golden_value + 10 * (TOOL.RTOL * abs(golden_value) + TOOL.ATOL)
    out = TOOL.compare(_doc(path, off), _doc(path, golden_value))
    assert len(out) == 1 and out[0].startswith(path) and "beyond rtol" in out[0]


@pytest.mark.parametrize("path", [
    "engine.superbit_multi.camera_rates.fsc1.interval_mean_s",       # the cameras' seeded schedule
    "bag.superbit_multi.metrics.frame_intervals.fsc2.interval_p95_s",
    "bag.superbit_multi.metrics.estimator_weights.fsc1.age_mean_s",
    "bag.superbit_multi.metrics.plate_scale_arcsec_per_mm",
])
def test_one_ulp_in_a_blas_free_float_fails(path):
    golden = 0.13867132867132870
    out = TOOL.compare(_doc(path, float(np.nextafter(golden, 1.0))), _doc(path, golden))
    assert len(out) == 1 and out[0].startswith(path) and "beyond" not in out[0]


def test_exact_values_and_structure_are_compared_exactly():
    out = TOOL.compare({"a": [1.0, 2], "b": "x", "c": {"d": 1}, "n": float("nan"), "f": True},
                       {"a": [1.0, 2.0], "b": "y", "c": {"e": 1}, "n": float("nan"), "f": 1})
    assert out == ["a[1]: now 2, golden 2.0", "b: now 'x', golden 'y'", "c.d: only in now", "c.e: only in golden",
                   "f: now True, golden 1"]


def test_message_floats_are_compared_on_their_own_scale():
    """A message field's mean is compared on the scale of its RMS (a mean near zero is not a relative
    figure), its RMS and largest magnitude on their own; the digest of the rest is exact."""
    field = {"finite": 2000, "mean": 1e-9, "rms": 1e-6, "max_abs": 3e-6}
    golden = {"bag": {"s": {"messages": {"/t": {"messages": 2000, "sha256_but_floats": "ab", "floats": {"x": field}}}}}}

    def moved(**change):
        d = json.loads(json.dumps(golden))
        topic = d["bag"]["s"]["messages"]["/t"]
        for k, v in change.items():
            (topic if k in ("messages", "sha256_but_floats") else topic["floats"]["x"])[k] = v
        return d

    assert TOOL.compare(moved(mean=1e-9 + 0.5 * TOOL.RTOL * 1e-6), golden) == []
    assert len(TOOL.compare(moved(mean=1e-9 + 10 * TOOL.RTOL * 1e-6), golden)) == 1
    assert len(TOOL.compare(moved(rms=1e-6 * (1 + 10 * TOOL.RTOL)), golden)) == 1
    assert len(TOOL.compare(moved(sha256_but_floats="ac"), golden)) == 1
    assert len(TOOL.compare(moved(finite=1999), golden)) == 1


def test_the_digest_splits_floats_from_the_rest():
    """Two messages that differ in a float only have the same exact digest and close float statistics; an
    integer, a string or a non-finite float changes the digest."""
    from fgs_nodes.bag.typestore import typestore
    ts = typestore()
    Estimate = ts.types["fgs_msgs/msg/Estimate"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]

    def split(x_mm=0.25, step=3, name="fsc1", roll=0.0):
        m = Estimate(header=Header(stamp=Time(sec=1, nanosec=5), frame_id="fp"), step=step, mode=1, valid=True,
                     x_mm=x_mm, y_mm=-0.5, camera_names=[name], weights=np.array([1.0]), ages_s=np.array([0.1]),
                     roll_rad=roll, roll_valid=False)
        exact, floats = [], {}
        TOOL._split_fields(m, "msg", exact, floats)
        return repr(exact), floats

    exact, floats = split()
    assert floats["msg.x_mm"] == [0.25] and floats["msg.weights"] == [1.0]
    assert split(x_mm=float(np.nextafter(0.25, 1.0)))[0] == exact
    assert split(step=4)[0] != exact
    assert split(name="fsc2")[0] != exact
    assert split(roll=float("nan"))[0] != exact
    stats = TOOL._float_stats([3.0, -4.0])
    assert stats == {"finite": 2, "mean": -0.5, "rms": pytest.approx(np.sqrt(12.5), rel=1e-15), "max_abs": 4.0}
