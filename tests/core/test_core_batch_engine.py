"""Batched reference engine: each point of a batch is the scalar engine's run of that point.

The loop (frames, estimates, commands, FSM angles) to the bit on every CPU (the batch takes the estimator's
weights with ``math.exp`` as the scalar estimator does: numpy's own AVX-512 ``exp`` differs from it by an ulp
for about 5 % of arguments, :func:`test_the_batch_weights_exp_is_the_c_librarys`); the metrics taken on the
fly to 1e-12 relative (block-wise sums instead of numpy.std over the run); with trajectories, each point's
Result and its metrics to the bit. A few seconds of simulated time per point.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from fgs_nodes.core.batch_engine import _libm_exp, run_batch, structure_key, unsupported
from fgs_nodes.core.engine import run
from fgs_nodes.core.scenario import load_scenario

SCEN = Path(__file__).resolve().parents[2] / "scenarios"
REL = 1e-12


def _flat(d, path=""):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _flat(v, f"{path}/{k}")
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _flat(v, f"{path}[{i}]")
    else:
        yield path, d


def assert_metrics_close(got: dict, want: dict, rel: float = REL) -> None:
    g, w = dict(_flat(got)), dict(_flat(want))
    assert g.keys() == w.keys()
    for k, v in w.items():
        if isinstance(v, float) and not isinstance(v, bool):
            assert abs(g[k] - v) <= rel * max(abs(v), 1e-300), (k, g[k], v)
        else:
            assert g[k] == v, (k, g[k], v)


STEP_FIELDS = ("fsm_rad", "command_rad", "integral_mm_s", "estimate_mm", "estimate_valid", "weights", "ages_s",
               "roll_rad", "roll_valid", "camera_truth_mm", "science_truth_mm")
FRAME_FIELDS = ("stamp_s", "frame_seq", "valid", "x_px", "y_px", "x_mm", "y_mm", "step", "mode", "snr", "flux_e")


def assert_same_run(got, want) -> None:
    for f in STEP_FIELDS:
        assert np.array_equal(getattr(got, f), getattr(want, f)), f
    assert got.cameras.keys() == want.cameras.keys()
    for n, c in want.cameras.items():
        for f in FRAME_FIELDS:
            assert np.array_equal(getattr(got.cameras[n], f), getattr(c, f)), (n, f)


def test_the_batch_weights_exp_is_the_c_librarys():
    """The weights' exponentials are math.exp's bits, whatever numpy's exp gives (on AVX-512 CPUs it is numpy's
    own, an ulp off for some arguments)."""
    x = -np.linspace(0.0, 8.0, 4098).reshape(-1, 3)
    assert _libm_exp(x).tolist() == [[math.exp(v) for v in row] for row in x.tolist()]


@pytest.fixture(scope="module")
def mixed():
    """single, multi and rigid in one batch, parameters and seeds differing (SuperBIT, 4 s)."""
    scs = [load_scenario(SCEN / "superbit_single.yaml", duration_s=4.0, seed=3),
           load_scenario(SCEN / "superbit_multi.yaml", duration_s=4.0, seed=4),
           load_scenario(SCEN / "superbit_rigid.yaml", duration_s=4.0, seed=5),
           load_scenario(SCEN / "superbit_multi.yaml", {"fsc1.rate_hz": 11.0, "fsc2.noise_px": 0.2,
                                                         "optics_plant.science_extent_x_mm": 30.0,
                                                         "fsm_controller.gain_scale": 1.3}, duration_s=4.0, seed=6)]
    return scs, run_batch(scs, trajectories=True), [run(s) for s in scs]


def test_every_point_of_a_mixed_batch_is_the_scalar_run_to_the_bit(mixed):
    scs, batch, scalar = mixed
    for got, want in zip(batch.results, scalar):
        assert_same_run(got, want)
        assert got.metrics() == want.metrics()


def test_on_the_fly_metrics_equal_the_scalar_metrics(mixed):
    scs, batch, scalar = mixed
    for got, want in zip(batch.metrics, scalar):
        assert_metrics_close(got, want.metrics())
    assert batch.metrics[0]["sigma_sci_arcsec"] != batch.metrics[1]["sigma_sci_arcsec"]   # the points differ


def test_roll_sensor_uniform_projection_settle_and_star_loss():
    """An RSC (roll sensor), the uniform projection, a settle time and star-lost intervals (both modes)."""
    scs = [load_scenario(SCEN / "superbit_single_rsc.yaml", {"optics_plant.projection": "uniform",
                                                             "scenario.settle_s": 0.5}, duration_s=3.0, seed=s)
           for s in (1, 2)]
    scs.append(load_scenario(SCEN / "superbit_single_rsc.yaml", {
        "optics_plant.projection": "uniform", "fsc2.star_lost_intervals_s": [1.0, 2.0],
        "fsc2.star_lost_mode": "no_frames", "fsc1.star_lost_intervals_s": [0.5, 1.5]}, duration_s=3.0, seed=7))
    batch = run_batch(scs, trajectories=True)
    for sc, got, m in zip(scs, batch.results, batch.metrics):
        want = run(sc)
        assert_same_run(got, want)
        assert_metrics_close(m, want.metrics())
    assert len(batch.results[2].cameras["fsc2"].stamp_s) < len(batch.results[0].cameras["fsc2"].stamp_s)


def test_photometric_cameras_with_a_latency():
    """Photometric noise, the ROI readout and a processing latency: frames published steps after their readout."""
    scs = [load_scenario(SCEN / "superbit_multi_photometric.yaml", duration_s=3.0, seed=3),
           load_scenario(SCEN / "superbit_multi_photometric.yaml", {"fsc1.processing_latency_s": 0.13,
                                                                    "fsc2.guide_star_mag": 11.0}, duration_s=3.0, seed=4),
           load_scenario(SCEN / "superbit_multi_photometric.yaml", {"estimator.mode": "single",
                                                                    "fsc2.processing_latency_s": 0.3},
                         duration_s=3.0, seed=5)]
    batch = run_batch(scs, trajectories=True)
    for sc, got, m in zip(scs, batch.results, batch.metrics):
        want = run(sc)
        assert_same_run(got, want)
        assert_metrics_close(m, want.metrics())
    c = batch.results[2].cameras["fsc2"]
    assert np.all(c.step > np.round(c.stamp_s / scs[2].dt_s))    # published after the readout step


def test_guiding_modes_and_flux_events():
    """The guider's ACQUIRE/TRACK/LOST as a masked state machine (its own stream), a cloud's flux events, a jump gate."""
    scs = [load_scenario(SCEN / "superbit_multi_guiding.yaml", duration_s=8.0, seed=3),
           load_scenario(SCEN / "superbit_multi_guiding.yaml", {"fsc2.guide_star_mag": 13.5, "fsc1.jump_gate_px": 0.2},
                         duration_s=8.0, seed=4),
           load_scenario(SCEN / "superbit_multi_guiding.yaml", {"estimator.mode": "single", "fsc2.acquire_frames": 1},
                         duration_s=8.0, seed=5)]
    batch = run_batch(scs, trajectories=True)
    for sc, got, m in zip(scs, batch.results, batch.metrics):
        want = run(sc)
        assert_same_run(got, want)
        assert_metrics_close(m, want.metrics())
    modes = np.concatenate([c.mode for r in batch.results for c in r.cameras.values()])
    assert set(modes.tolist()) == {0, 1, 2}    # every mode seen


def test_structure_and_what_the_batch_leaves_to_the_scalar_engine():
    a = load_scenario(SCEN / "superbit_single.yaml", duration_s=1.0)
    assert structure_key(a) == structure_key(load_scenario(SCEN / "superbit_rigid.yaml", duration_s=1.0, seed=9))
    assert structure_key(a) != structure_key(load_scenario(SCEN / "superbit_single.yaml", duration_s=2.0))
    assert unsupported(a) is None
    kal = load_scenario(SCEN / "superbit_kalman.yaml", duration_s=1.0)
    assert unsupported(kal) is None
    assert structure_key(kal) != structure_key(load_scenario(SCEN / "superbit_multi.yaml", duration_s=1.0))
    assert structure_key(kal) != structure_key(load_scenario(SCEN / "superbit_kalman.yaml", {"gyro.rate_hz": 150.0},
                                                             duration_s=1.0))
    assert structure_key(kal) != structure_key(load_scenario(SCEN / "superbit_kalman.yaml",
                                                             {"estimator.gyro_aided": False}, duration_s=1.0))
    assert structure_key(kal) == structure_key(load_scenario(SCEN / "superbit_kalman.yaml", {"fsc1.noise_px": 0.1},
                                                             duration_s=1.0, seed=4))
    assert unsupported(load_scenario(SCEN / "superbit_single.yaml", {"fsc1.dropout_probability": 0.1},
                                     duration_s=1.0)) is None                        # dropouts are batched
    assert "roll actuator" in unsupported(load_scenario(SCEN / "gigabit_derotator.yaml", duration_s=1.0))
    with pytest.raises(ValueError, match="structure"):
        run_batch([a, load_scenario(SCEN / "superbit_single.yaml", duration_s=2.0)])


def test_rate_draws_below_the_minimum_are_redrawn_as_the_scalar_camera_does():
    """A rate jitter wide beside min_rate_hz: many interval draws are redrawn, so a frame's draws are no longer three
    a frame (the schedule made ahead walks the stream as :func:`fgs_nodes.core.camera.draw_interval_s` does)."""
    jitter = {"fsc1.rate_sigma_hz": 6.0, "fsc1.min_rate_hz": 6.0, "fsc2.rate_sigma_hz": 9.0, "fsc2.min_rate_hz": 15.0}
    scs = [load_scenario(SCEN / "superbit_multi.yaml", jitter, duration_s=4.0, seed=s) for s in (1, 2)]
    batch = run_batch(scs, trajectories=True)
    for sc, got, m in zip(scs, batch.results, batch.metrics):
        want = run(sc)
        assert_same_run(got, want)
        assert_metrics_close(m, want.metrics())
    iv = np.diff(batch.results[0].cameras["fsc1"].stamp_s)
    assert iv.max() <= 1.0 / 6.0 + 0.01 and len(iv) > 20    # every interval from a redrawn rate >= 6 Hz


def test_blocks_checked_at_their_end_are_run_again_where_a_frame_is_not_valid_or_a_command_clips():
    """Runs of several blocks of steps: a block run on the assumption that every frame is valid and no command
    clipped is run again, test by test, where a held frame is not valid (a star lost in the second block) or a
    command reaches its limit (the anti-wind-up), and each point stays the scalar run to the bit: with trajectories,
    and without them (the loop's leanest steps) its frames, which the FSM angles move."""
    plain = load_scenario(SCEN / "superbit_multi.yaml", duration_s=25.0, seed=5)
    clipped = load_scenario(SCEN / "superbit_multi.yaml", {"fsm_controller.limit_rad": 1.5e-7}, duration_s=25.0, seed=4)
    lost = load_scenario(SCEN / "superbit_multi.yaml", {"fsc2.star_lost_intervals_s": [12.0, 13.0]},
                         duration_s=25.0, seed=3)
    assert plain.n_steps > 2 * 1024                                       # more than one block of steps
    single = load_scenario(SCEN / "superbit_single.yaml", duration_s=25.0)
    for scs in ([clipped, plain], [lost, plain], [plain, single]):
        batch = run_batch(scs, trajectories=True)
        scalar = [run(sc) for sc in scs]
        for got, want, m in zip(batch.results, scalar, batch.metrics):
            assert_same_run(got, want)
            assert_metrics_close(m, want.metrics())
        lean = run_batch(scs)   # no trajectories: the loop's leanest steps; the frames (the FSM angles move them)
        for cams, m, want in zip(lean.cameras, lean.metrics, scalar):
            for n, c in want.cameras.items():
                for f in FRAME_FIELDS:
                    assert np.array_equal(getattr(cams[n], f), getattr(c, f)), (n, f)
            assert_metrics_close(m, want.metrics())
        if scs[0] is clipped:
            assert np.any(np.abs(scalar[0].command_rad) == 1.5e-7)
        elif scs[0] is lost:
            c = scalar[0].cameras["fsc2"]
            assert not np.all(c.valid[(c.stamp_s > 12.0) & (c.stamp_s < 13.0)])


def _same_as_scalar(scs):
    batch = run_batch(scs, trajectories=True)
    for sc, got, m in zip(scs, batch.results, batch.metrics):
        want = run(sc)
        assert_same_run(got, want)
        assert_metrics_close(m, want.metrics())
    return batch


def test_kalman_gyro_aided_with_exposures_a_latency_and_a_lost_star():
    """The gyro-aided Kalman filter per point (core.batch_kalman): frames whose exposure mid times lie steps in the
    past (re-filtering), a camera with a latency, a lost star; each point's run is the scalar engine's to the bit."""
    scs = [load_scenario(SCEN / "superbit_kalman.yaml", duration_s=3.0, seed=3),
           load_scenario(SCEN / "superbit_kalman.yaml", {"fsc1.rate_hz": 11.0, "fsm_controller.gain_scale": 1.3,
                                                         "gyro.noise_density_rad_per_s_per_sqrt_hz": 1e-5},
                         duration_s=3.0, seed=4),
           load_scenario(SCEN / "superbit_kalman.yaml", {"fsc2.processing_latency_s": 0.03, "fsc1.exposure_s": 0.05,
                                                         "fsc2.exposure_s": 0.02}, duration_s=3.0, seed=5),
           load_scenario(SCEN / "superbit_kalman.yaml", {
               "fsc1.star_lost_intervals_s": [1.0, 2.0],
               "estimator.kalman_translation_accel_mm_per_s2_per_sqrt_hz": 0.5}, duration_s=3.0, seed=6)]
    batch = _same_as_scalar(scs)
    c = batch.results[2].cameras["fsc2"]
    assert np.all(c.step > np.round(c.stamp_s / scs[2].dt_s))    # published after the readout step
    assert batch.results[0].estimate_valid[1:].all() and batch.results[0].roll_valid[1:].all()
    assert len({m["sigma_sci_arcsec"] for m in batch.metrics}) == 4


def test_kalman_between_gyro_samples_and_without_a_gyro():
    """A 150 Hz gyro against the 0.01 s step (sample times between steps: a frame inside a sample's interval is
    re-filtered when the sample arrives), and the constant-velocity filter (no gyro) with a star lost in no-frames
    mode (a point's checkpoint stays behind while it has no frame); GigaBIT's three inputs on one side."""
    _same_as_scalar([load_scenario(SCEN / "superbit_kalman.yaml", {"gyro.rate_hz": 150.0, "fsc2.exposure_s": 0.04,
                                                                   "fsc1.processing_latency_s": 0.021},
                                   duration_s=3.0, seed=s) for s in (1, 2)])
    _same_as_scalar([load_scenario(SCEN / "superbit_kalman.yaml", {"estimator.gyro_aided": False,
                                                                   "fsc2.exposure_s": 0.03}, duration_s=3.0, seed=1),
                     load_scenario(SCEN / "superbit_kalman.yaml", {
                         "estimator.gyro_aided": False, "fsc1.processing_latency_s": 0.05,
                         "fsc2.star_lost_intervals_s": [1.0, 2.5], "fsc2.star_lost_mode": "no_frames"},
                         duration_s=3.0, seed=3)])
    _same_as_scalar([load_scenario(SCEN / "gigabit_asym_kalman.yaml", duration_s=2.0, seed=s) for s in (1, 2)])


def test_kalman_with_guiding_modes():
    """The guider's modes (frames invalid while acquiring or lost) feeding the filter."""
    scs = [load_scenario(SCEN / "superbit_multi_guiding.yaml", {"estimator.mode": "kalman",
                                                                "estimator.gyro_aided": False}, duration_s=8.0, seed=3),
           load_scenario(SCEN / "superbit_multi_guiding.yaml", {
               "estimator.mode": "kalman", "estimator.gyro_aided": False, "fsc2.guide_star_mag": 13.5,
               "fsc1.jump_gate_px": 0.2}, duration_s=8.0, seed=4)]
    batch = _same_as_scalar(scs)
    modes = np.concatenate([c.mode for r in batch.results for c in r.cameras.values()])
    assert set(modes.tolist()) == {0, 1, 2}    # every mode seen


DROPOUT_CASES = {
    # fsc1 at 0.1 over three seeds, both cameras at 0.3 on a seed also run at 0.1 (the schedule of one seed and
    # timing is not shared across dropout probabilities), a single-star point; 12 s: several blocks of steps
    "multi": [("superbit_multi.yaml", {"fsc1.dropout_probability": 0.1}, s) for s in (1, 2, 3)]
    + [("superbit_multi.yaml", {"fsc1.dropout_probability": 0.3, "fsc2.dropout_probability": 0.3}, 1),
       ("superbit_single.yaml", {"fsc1.dropout_probability": 0.1, "fsc2.dropout_probability": 0.3}, 2)],
    # the guider's modes: a dropped frame is not usable (a miss in TRACK, a restart in ACQUIRE)
    "guiding": [("superbit_multi_guiding.yaml", {"fsc1.dropout_probability": 0.1}, 3),
                ("superbit_multi_guiding.yaml", {"fsc1.dropout_probability": 0.3, "fsc2.dropout_probability": 0.3},
                 4)],
    # star-lost intervals, both modes: the draws of a frame not sent (no_frames) are made all the same
    "star_lost": [("superbit_multi.yaml", {"fsc1.dropout_probability": 0.3, "fsc2.dropout_probability": 0.3,
                                           "fsc1.star_lost_intervals_s": [2.0, 4.0],
                                           "fsc2.star_lost_intervals_s": [3.0, 6.0],
                                           "fsc2.star_lost_mode": "no_frames"}, 5),
                  ("superbit_multi.yaml", {"fsc2.dropout_probability": 0.1, "fsc2.star_lost_intervals_s": [1.0, 2.0],
                                           "fsc2.star_lost_mode": "no_frames"}, 6)],
    # rate draws redrawn below min_rate_hz (more frames than the mean rate gives: the walk goes on past its first
    # guess)
    "redraw": [("superbit_multi.yaml", {"fsc1.rate_sigma_hz": 6.0, "fsc1.min_rate_hz": 6.0, "fsc2.rate_sigma_hz": 9.0,
                                        "fsc2.min_rate_hz": 15.0, "fsc1.dropout_probability": 0.1,
                                        "fsc2.dropout_probability": 0.3}, s) for s in (1, 2)],
    # the Kalman filter gets the valid frames only
    "kalman": [("superbit_kalman.yaml", {"fsc1.dropout_probability": 0.1}, 3),
               ("superbit_kalman.yaml", {"fsc1.dropout_probability": 0.3, "fsc2.dropout_probability": 0.3,
                                         "fsc2.processing_latency_s": 0.03}, 4)],
}


@pytest.mark.parametrize("case", sorted(DROPOUT_CASES))
def test_cameras_with_dropouts(case):
    """Cameras with ``dropout_probability > 0`` (a uniform draw between each frame's noise and its interval draws,
    core.camera.frame_draws): each point's loop is the scalar engine's to the bit, with trajectories and without,
    and its frames drop out where the scalar camera's do."""
    duration_s = {"multi": 12.0, "guiding": 8.0, "star_lost": 8.0, "redraw": 4.0, "kalman": 3.0}[case]
    scs = [load_scenario(SCEN / f, o, duration_s=duration_s, seed=s) for f, o, s in DROPOUT_CASES[case]]
    assert unsupported(scs[0]) is None
    batch = run_batch(scs, trajectories=True)
    scalar = [run(sc) for sc in scs]
    for got, want, m in zip(batch.results, scalar, batch.metrics):
        assert_same_run(got, want)
        assert_metrics_close(m, want.metrics())
    lean = run_batch(scs)   # no trajectories: the loop's leanest steps
    for cams, m, want in zip(lean.cameras, lean.metrics, scalar):
        for n, c in want.cameras.items():
            for f in FRAME_FIELDS:
                assert np.array_equal(getattr(cams[n], f), getattr(c, f)), (n, f)
        assert_metrics_close(m, want.metrics())
    for sc, want in zip(scs, scalar):   # dropouts seen: invalid frames on every camera that drops them
        for n, c in want.cameras.items():
            dropping = sc.nodes[n].get("dropout_probability", 0.0) > 0.0
            assert dropping or case != "multi" or c.valid.all(), (sc.seed, n)   # multi: nothing else invalidates
            assert not dropping or not c.valid.all(), (sc.seed, n)
