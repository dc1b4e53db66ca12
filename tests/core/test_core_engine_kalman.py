"""The gyro-aided Kalman estimator in the reference engine (issue 12): the scenario rules, noise-free tracking of
the true image error (its mapping from gyro rates to image motion and its handling of exposure times), and the
comparison of multi, rigid and kalman sigma_sci across camera rates (printed; run with -s to see the table)."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from fgs_nodes.core.engine import run
from fgs_nodes.core.optics import OpticsParams, OpticsPlant
from fgs_nodes.core.scenario import ScenarioError, from_document, load_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
SC = REPO_ROOT / "scenarios"
IDEAL = {"noise_density_rad_per_s_per_sqrt_hz": 0.0, "bias_sigma_rad_per_s": 0.0, "bias_walk_rad_per_s_per_sqrt_s": 0.0}


def derived(name, duration_s=20.0, *, rate_scale=1.0, **blocks):
    """``scenarios/<name>.yaml`` with every camera's rate (and jitter) scaled and ``blocks`` merged in
    (``{block: {key: value}}``)."""
    sc = load_scenario(SC / f"{name}.yaml", duration_s=duration_s)
    doc = sc.to_document()
    for c in sc.cameras:
        b = doc[c]["ros__parameters"]
        b["rate_hz"] *= rate_scale
        b["rate_sigma_hz"] *= rate_scale
    for block, keys in blocks.items():
        doc.setdefault(block, {"ros__parameters": {}})["ros__parameters"].update(keys)
    return from_document(doc, source=sc.source)


def test_kalman_with_a_gyro_needs_a_gyro_block():
    with pytest.raises(ScenarioError, match="needs a gyro block"):
        derived("superbit_multi", estimator={"mode": "kalman"})
    sc = derived("superbit_multi", estimator={"mode": "kalman", "gyro_aided": False})   # constant velocity only
    assert "gyro" not in sc.node_types and "optics" in sc.ros_parameters("estimator")


def test_a_gyro_too_fast_for_the_step_is_refused():
    derived("superbit_kalman", gyro={"rate_hz": 1000.0}).with_overrides(dt_s=0.01)   # 10 samples per step: fine
    with pytest.raises(ScenarioError, match="50 samples per plant step"):
        derived("superbit_kalman", gyro={"rate_hz": 1000.0}).with_overrides(dt_s=0.05)


def test_a_camera_cannot_be_named_gyro(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(f"scenario:\n  extends: {SC}/superbit_multi.yaml\n  cameras: [fsc1, gyro]\n")
    with pytest.raises(ScenarioError, match="'gyro' is the name of a node type"):
        load_scenario(f)


THREE_AXIS = {"pitch_amplitudes_arcsec": [0.5], "pitch_frequencies_hz": [0.3], "pitch_phases_rad": [0.0],
              "cross_pitch_amplitudes_arcsec": [0.3], "cross_pitch_frequencies_hz": [0.7],
              "cross_pitch_phases_rad": [1.0]}


@pytest.mark.parametrize("projection", ["exact", "uniform"])
@pytest.mark.parametrize("exposure_s,tol_mm,roll_rel", [(0.0, 5e-6, 1e-5), (0.03, 1.5e-4, 1e-3)])
def test_noise_free_filter_tracks_the_true_error(projection, exposure_s, tol_mm, roll_rel):
    """Ideal gyro, noise-free cameras, pitch and cross-pitch beside the study's roll: the estimate is the true
    image error at the correction point (the plant's trace of the boresight with the applied FSM) to 5e-6 mm
    of a 1e-2 mm signal, and the roll estimate is -G δθ_z (to first order: with pitch and cross-pitch beside
    roll, to a relative O(|δθ|) ~ 1e-5). With 0.03 s exposures (4 plant samples per frame)
    frames are applied at their mid time: what remains is the curvature of the motion within the exposure,
    (2π f)² times the samples' mean square offset from the mid time (125e-6 s²) over 2, about 1e-3 of the
    0.7 Hz mode's and 4e-4 of the roll's amplitude (applied at the readout instead, the error would be the
    motion over 15 ms: 1e-3 mm)."""
    cams = {"noise_px": 0.0, "exposure_s": exposure_s}
    sc = derived("superbit_kalman", gyro=IDEAL, fsc1=cams, fsc2=cams, disturbance=THREE_AXIS,
                 optics_plant={"projection": projection})
    r = run(sc)
    plant = OpticsPlant(OpticsParams.from_params(sc.nodes["optics_plant"]), [(0.0, 0.0)])
    truth = plant.displacement_series_mm(r.attitude_rad, r.fsm_rad[:, 0], r.fsm_rad[:, 1])[:, 0, :]
    after = r.t_s > 1.0
    assert r.estimate_valid.all() and r.roll_valid.all()
    assert np.abs(truth[after]).max() > 5e-3
    assert np.abs(r.estimate_mm[after] - truth[after]).max() < tol_mm
    image_roll = -58.39 * r.attitude_rad[:, 2]
    assert np.abs(r.roll_rad[after] - image_roll[after]).max() <= roll_rel * np.abs(image_roll).max()


def test_the_gyro_samples_are_recorded_in_the_result():
    r = run(load_scenario(SC / "superbit_kalman.yaml", duration_s=2.0))
    # 200 Hz, the samples taken by the last step (t = 1.99 s): j = 1 .. 398
    assert len(r.gyro_t_s) == 398 and r.gyro_t_s[0] == pytest.approx(0.005) and r.gyro_t_s[-1] == pytest.approx(1.99)
    assert r.gyro_rate_rad_s.shape == (398, 3) and np.isfinite(r.gyro_rate_rad_s).all()
    assert len(run(load_scenario(SC / "superbit_multi.yaml", duration_s=2.0)).gyro_t_s) == 0


COMPARE_S = 30.0
RATE_SCALES = (0.5, 1.0, 2.0)


@pytest.fixture(scope="module")
def comparison():
    """sigma_sci [arcsec] of each estimator on one geometry's disturbance, 30 s, seed 1, the cameras' rates (and
    jitter) scaled; kalman with the scenario's gyro (DSP-1760 class) and with an ideal one."""
    out = {}
    for geo in ("superbit", "gigabit_asym"):
        for s in RATE_SCALES:
            row = {
                "multi": derived(f"{geo}_multi", COMPARE_S, rate_scale=s),
                "rigid": derived(f"{geo}_rigid", COMPARE_S, rate_scale=s),
                "kalman": derived(f"{geo}_kalman", COMPARE_S, rate_scale=s),
                "kalman_ideal_gyro": derived(f"{geo}_kalman", COMPARE_S, rate_scale=s, gyro=IDEAL),
            }
            out[geo, s] = {k: run(sc).metrics()["sigma_sci_arcsec"] for k, sc in row.items()}
    return out


def test_estimators_across_camera_rates(comparison):
    """The comparison of issue 12 (printed). Sanity: with a good gyro (here ideal) kalman is not worse than multi,
    nor than rigid; and the scenario's real gyro costs something (its noise, x58 on the focal plane)."""
    modes = ("multi", "rigid", "kalman", "kalman_ideal_gyro")
    print(f"\nsigma_sci [arcsec], seed 1, {COMPARE_S:g} s, reference engine; camera rates x scale (FSC1 8 Hz, FSC2 20 Hz"
          f", FSC3 8 Hz at 1)")
    print(f"{'geometry':14s} {'rates':>6s} " + " ".join(f"{m:>18s}" for m in modes))
    for (geo, s), row in comparison.items():
        print(f"{geo:14s} {s:>5g}x " + " ".join(f"{row[m]:18.4f}" for m in modes))
    for (geo, s), row in comparison.items():
        assert row["kalman_ideal_gyro"] <= row["multi"], (geo, s)
        assert row["kalman_ideal_gyro"] <= row["rigid"] * (1 + 1e-3), (geo, s)
        assert row["kalman_ideal_gyro"] < row["kalman"], (geo, s)
    # where the layout puts multi-star's centre of rotation off the field (gigabit_asym), kalman fixes it like rigid
    for s in RATE_SCALES:
        row = comparison["gigabit_asym", s]
        assert row["kalman_ideal_gyro"] < 0.5 * row["multi"]


def test_scenario_gyro_block_documents_its_source():
    """A literature value is a scenario parameter with its source in a YAML comment: the gyro's noise values."""
    for name in ("superbit_kalman", "gigabit_asym_kalman"):
        text = (SC / f"{name}.yaml").read_text()
        block = yaml.safe_load(text)["gyro"]["ros__parameters"]
        assert block["noise_density_rad_per_s_per_sqrt_hz"] == pytest.approx(0.012 * np.pi / 180 / 60, rel=1e-4)
        assert block["bias_walk_rad_per_s_per_sqrt_s"] == pytest.approx(0.05 * np.pi / 180 / 3600 / 10, rel=1e-4)
        for line in text.splitlines():
            if line.strip().startswith(("noise_density", "bias_walk")):
                assert "ASSUMED" in line and "DSP-1760" in text, line


def test_kalman_on_a_still_focal_plane_is_refused_at_load():
    """empirical_gain 0 (allowed for the other estimators: the cameras then see nothing) leaves the filter's model
    singular: refused when the scenario is read, naming the key, not when the run builds the filter (found by
    tests/core/test_core_scenario_fuzz.py)."""
    with pytest.raises(ScenarioError, match=r"optics_plant\.ros__parameters\.empirical_gain: 0 moves no point"):
        derived("superbit_kalman", optics_plant={"empirical_gain": 0.0})
    sc = derived("superbit_multi", optics_plant={"empirical_gain": 0.0})   # multi-star: runs (and sees nothing)
    assert sc.nodes["optics_plant"]["empirical_gain"] == 0.0
