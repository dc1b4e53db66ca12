"""The guide camera as an FGS designer sees it (issue 16): motion blur over the exposure, readout and
processing latency, and the guider's modes (ACQUIRE -> TRACK -> LOST -> ACQUIRE) with a star that dims.

Hand derivations are in the test docstrings; the scenario is ``scenarios/superbit_multi_guiding.yaml``."""
import dataclasses
import math

import numpy as np
import pytest

from fgs_nodes.core import camera as cam
from fgs_nodes.core import guiding as G
from fgs_nodes.core.engine import run
from fgs_nodes.core.model import camera_params
from fgs_nodes.core.rng import stream
from fgs_nodes.core.scenario import ScenarioError, from_document, load_scenario

from pathlib import Path

SCEN = Path(__file__).resolve().parents[2] / "scenarios"
DT = 0.01


def _camera(**over) -> cam.CameraParams:
    """SuperBIT's FSC2 as superbit_multi_photometric.yaml has it (V = 10, SNR 76), with ``over`` replaced."""
    c = {c.name: c for c in camera_params(load_scenario(SCEN / "superbit_multi_photometric.yaml"))}["fsc2"]
    return dataclasses.replace(c, **over)


# ---------------------------------------------------------------- motion blur


def test_the_centroid_is_the_mean_of_a_sinusoid_over_the_exposure():
    """x(t) = A sin(w t + p) sampled at the steps t_j = t0 + j dt, j = 0..n-1, that the shutter is open.

    Their mean has the closed form (sum of sines in arithmetic progression)
        M_s = A sin(n w dt / 2) / (n sin(w dt / 2)) * sin(w (t0 + t1) / 2 + p),   t1 = t0 + (n - 1) dt,
    and the continuous mean over [t0, t1] is  I = A (cos(w t0 + p) - cos(w t1 + p)) / (w T),  T = t1 - t0.
    With |x''| <= M = A w^2: the trapezoid rule is within M dt^2 / 12 of I, and M_s is within
    M T^2 / (4 (n - 1)) of the trapezoid rule (M_s - T_r = ((x0 + x1)/2 - M_s) / (n - 1)), so
    |M_s - I| <= M (dt^2 / 12 + T^2 / (4 (n - 1))). The instantaneous sample at readout, x(t1), is
    ~A w T / 2 away: the blur is resolved."""
    A_mm, f_hz, phase = 0.02, 1.3, 0.4
    w = 2 * math.pi * f_hz
    c = _camera(noise_model="fixed", noise_px=0.0, exposure_s=0.1, rate_hz=8.0, rate_sigma_hz=0.0,
                start_offset_s=0.5, processing_latency_s=0.0)
    state, rng = cam.initial_state(c), stream(1, "camera/test")
    seen = []
    for k in range(200):
        t = k * DT
        state = cam.integrate(c, state, t, A_mm * math.sin(w * t + phase), 0.0)
        if cam.readout_due(state, t):
            m, state = cam.read_out(c, state, t, rng)
            seen.append(m)
    assert len(seen) >= 10
    for m in seen:
        t1, T = m.stamp_s, m.exposure_s
        t0 = m.exposure_start_s
        n = int(round(T / DT)) + 1
        assert n == 11                                        # 0.1 s: the steps from t1 - 0.1 s to t1, inclusive
        closed = A_mm * math.sin(n * w * DT / 2) / (n * math.sin(w * DT / 2)) * math.sin(w * (t0 + t1) / 2 + phase)
        assert m.x_mm == pytest.approx(closed, rel=1e-12, abs=1e-15)
        cont = A_mm * (math.cos(w * t0 + phase) - math.cos(w * t1 + phase)) / (w * T)
        bound = A_mm * w * w * (DT ** 2 / 12 + T ** 2 / (4 * (n - 1)))
        assert abs(m.x_mm - cont) <= bound
        assert bound < 0.1 * A_mm * w * T / 2                     # the bound is tight against the blur itself
    shift = [abs(A_mm * math.sin(w * m.stamp_s + phase) - m.x_mm) for m in seen]
    assert max(shift) > 0.5 * A_mm * w * 0.1 / 2                  # not the instantaneous value at the readout


# ---------------------------------------------------------------- latency


@pytest.mark.parametrize("latency_s,steps", [(0.0, 0), (0.004, 1), (0.01, 1), (0.025, 3), (0.05, 5)])
def test_a_centroid_is_published_its_latency_after_its_stamp(latency_s, steps):
    """Published at the first step at or after stamp + latency (the stamp is the end of the exposure, a
    step time): ceil(latency / dt) steps later; the estimator holds it with its stamp, so its age at
    publication is that delay."""
    doc = load_scenario(SCEN / "superbit_multi.yaml", duration_s=5.0).to_document()
    for c in ("fsc1", "fsc2"):
        doc[c]["ros__parameters"]["processing_latency_s"] = latency_s
    r = run(from_document(doc))
    for i, (name, rec) in enumerate(r.cameras.items()):
        readout = np.round(rec.stamp_s / DT).astype(int)
        assert len(rec.step) > 20 and (rec.step - readout == steps).all(), name
        assert r.ages_s[rec.step, i] == pytest.approx(steps * DT, abs=1e-12)    # its age when it is first held


def test_latency_costs_pointing_and_the_photometric_readout_is_latency():
    base = load_scenario(SCEN / "superbit_multi.yaml", duration_s=30.0)
    sig = {}
    for lat in (0.0, 0.05, 0.1):
        doc = base.to_document()
        for c in ("fsc1", "fsc2"):
            doc[c]["ros__parameters"]["processing_latency_s"] = lat
        sig[lat] = run(from_document(doc)).metrics()["sigma_sci_arcsec"]
    assert sig[0.0] < sig[0.05] < sig[0.1], sig                 # a later centroid is an older one
    c = _camera()
    assert c.latency_s == pytest.approx(64 * 64 / 5.0e7 + 0.001, rel=1e-12)   # ROI / pixel rate + overhead
    assert _camera(processing_latency_s=0.002).latency_s == pytest.approx(c.latency_s + 0.002, rel=1e-12)
    assert _camera(noise_model="fixed", noise_px=0.07).latency_s == 0.0        # no photometric budget: none


# ---------------------------------------------------------------- the guider, state by state


def _params(**over) -> G.GuidingParams:
    p = dict(guiding_modes=True, acquire_frames=3, acquire_snr_min=10.0, track_snr_min=5.0, flux_change_max=0.5,
             jump_gate_px=0.0, lost_after_frames=3)
    return G.GuidingParams(**{**p, **over})


def _feed(p, frames, state=None):
    """``frames``: (usable, snr, flux_e, x_px); returns [(mode, valid)] and the last state."""
    s = G.initial_state(p) if state is None else state
    out = []
    for usable, snr, flux, x in frames:
        mode, valid, s = G.update(p, s, usable=usable, snr=snr, flux_e=flux, x_px=x, y_px=0.0)
        out.append((mode, valid))
    return out, s


@pytest.mark.parametrize("snrs,found_at", [
    ([6.0, 6.0, 6.0], 2),                   # 18 / sqrt 3 = 10.39 >= 10: found at the third frame
    ([5.7, 5.7, 5.7], None),                # 17.1 / sqrt 3 = 9.87 < 10: not found, starts over
    ([5.7, 5.7, 5.7, 6.0, 6.0, 6.0], 5),    # the second block of three
    ([20.0, 20.0, 20.0], 2),                # however bright: N frames are co-added first
])
def test_acquire_co_adds_n_frames_against_the_threshold(snrs, found_at):
    out, _ = _feed(_params(), [(True, s, 1000.0, 0.0) for s in snrs])
    modes = [m for m, _ in out]
    if found_at is None:
        assert modes == ["acquire"] * len(snrs) and not any(v for _, v in out)
    else:
        assert modes[:found_at] == ["acquire"] * found_at and out[found_at] == ("track", True)


def test_acquire_starts_over_on_an_unusable_frame_or_a_flux_change():
    p = _params()
    out, _ = _feed(p, [(True, 20, 1000, 0), (False, 20, 1000, 0), (True, 20, 1000, 0), (True, 20, 1000, 0),
                       (True, 20, 1000, 0)])
    assert [m for m, _ in out] == ["acquire"] * 4 + ["track"]        # the unusable second frame restarted it
    out, s = _feed(p, [(True, 20, 10, 0), (True, 20, 10, 0), (True, 20, 1000, 0), (True, 20, 1000, 0),
                       (True, 20, 1000, 0)])
    assert [m for m, _ in out] == ["acquire"] * 4 + ["track"]        # 10 -> 1000 e-: from the third frame
    assert s.flux_ref_e == 1000.0                                      # the reference: the found block's mean


@pytest.mark.parametrize("miss", [
    (False, 20.0, 1000.0, 0.0),     # no usable star (dropout, saturated, off the detector, star lost)
    (True, 4.9, 1000.0, 0.0),       # SNR below track_snr_min
    (True, 20.0, 1501.0, 0.0),      # flux 50.1 % above the reference
    (True, 20.0, 499.0, 0.0),       # 50.1 % below
    (True, 20.0, 1000.0, 2.01),     # beyond the 2 px jump gate
])
def test_k_misses_in_a_row_lose_the_star_and_fewer_do_not(miss):
    p = _params(jump_gate_px=2.0)
    good = (True, 20.0, 1000.0, 0.0)
    _, s = _feed(p, [good] * 3)
    assert s.mode == "track"
    out, s2 = _feed(p, [miss, miss, good, miss, miss, miss, good, good, good], s)
    assert out == [("track", False), ("track", False), ("track", True),       # two misses: still tracking
                   ("track", False), ("track", False), ("lost", False),       # the third in a row: LOST
                   ("acquire", False), ("acquire", False), ("track", True)]   # then acquired again
    edge = _feed(p, [(True, 20.0, 1500.0, 1.99)] * 3, s)[0]
    assert edge == [("track", True)] * 3                                      # 50 % and 1.99 px are inside


def test_without_guiding_modes_every_frame_is_track_with_the_camera_s_validity():
    p = _params(guiding_modes=False)
    out, s = _feed(p, [(True, 0.1, -5.0, 100.0), (False, 50.0, 1.0, 0.0)])
    assert out == [("track", True), ("track", False)] and s == G.initial_state(p)


# ---------------------------------------------------------------- the scenario: a satellite trail and a cloud


@pytest.fixture(scope="module")
def dimmed():
    sc = load_scenario(SCEN / "superbit_multi_guiding.yaml", duration_s=10.0)
    return sc, run(sc)


def _frames_from(rec, t0):
    return [j for j in range(len(rec.stamp_s)) if rec.stamp_s[j] >= t0 - 1e-9]


def test_a_cloud_loses_both_stars_at_the_k_th_frame_and_they_are_reacquired_at_the_n_th(dimmed):
    sc, r = dimmed
    K, N = sc.nodes["fsc1"]["lost_after_frames"], sc.nodes["fsc1"]["acquire_frames"]
    lost_mode, track_mode = G.MODE_CODES["lost"], G.MODE_CODES["track"]
    for name, rec in r.cameras.items():
        cloud = [j for j in _frames_from(rec, 4.0) if rec.stamp_s[j] < 6.0 - 1e-9]
        assert len(cloud) > K + N, name
        assert list(rec.mode[cloud[:K]]) == [track_mode] * (K - 1) + [lost_mode], name     # LOST at the K-th
        assert not rec.valid[cloud].any()                                                    # no frame used
        assert (rec.mode[cloud[K:]] == G.MODE_CODES["acquire"]).all()                       # no star to find
        after = _frames_from(rec, 6.0)
        assert not rec.valid[after[:N - 1]].any() and rec.valid[after[N - 1]], name          # TRACK at the N-th
        assert rec.mode[after[N - 1]] == track_mode and rec.snr[after[N - 1]] > 50


def test_the_command_holds_while_no_camera_tracks(dimmed):
    _, r = dimmed
    last_valid = {n: rec.step[np.where(rec.valid & (rec.stamp_s < 4.0))[0][-1]] for n, rec in r.cameras.items()}
    first_back = {n: rec.step[np.where(rec.valid & (rec.stamp_s >= 6.0))[0][0]] for n, rec in r.cameras.items()}
    # no estimate from the step both inputs' latest frames are misses (the first miss of the later camera)
    first_miss = {n: rec.step[_frames_from(rec, 4.0)[0]] for n, rec in r.cameras.items()}
    dark = np.arange(max(first_miss.values()), min(first_back.values()))
    assert len(dark) > 150 and not r.estimate_valid[dark].any()
    assert (r.command_rad[dark] == r.command_rad[dark[0] - 1]).all()                 # held, bit for bit
    assert (r.integral_mm_s[dark] == r.integral_mm_s[dark[0] - 1]).all()
    assert r.estimate_valid[max(last_valid.values()):max(first_miss.values())].all()
    assert r.estimate_valid[min(first_back.values())]                                 # closed again
    assert not r.command_rad[:min(rec.step[np.where(rec.valid)[0][0]] for rec in r.cameras.values())].any()


def test_a_satellite_trail_shorter_than_k_frames_is_missed_not_lost(dimmed):
    _, r = dimmed
    rec = r.cameras["fsc1"]
    trail = [j for j in _frames_from(rec, 2.0) if rec.stamp_s[j] < 2.2 - 1e-9]
    assert 1 <= len(trail) < 3
    assert not rec.valid[trail].any() and (rec.mode[trail] == G.MODE_CODES["track"]).all()
    assert rec.snr[trail].min() > 3 * 122                             # measured bright (30x flux: ~670, not 122)
    nxt = trail[-1] + 1
    assert rec.valid[nxt] and rec.mode[nxt] == G.MODE_CODES["track"]   # the next frame is used again


def test_the_guider_draws_from_its_own_stream(dimmed):
    """The guider's SNR draws come from camera/<name>/guiding: with the modes off the same scenario gives the
    same centroid noise (the camera's stream is unchanged), only the validity differs."""
    sc, r = dimmed
    doc = sc.to_document()
    for c in ("fsc1", "fsc2"):
        doc[c]["ros__parameters"]["guiding_modes"] = False
    off = run(from_document(doc))
    for name in r.cameras:
        a, b = r.cameras[name], off.cameras[name]
        assert (a.stamp_s == b.stamp_s).all() and (a.frame_seq == b.frame_seq).all()
        assert (b.mode == 0).all() and not (a.mode == 0).all()
    # the first frame, before any FSM motion differs: the same centroid noise draw
    assert r.cameras["fsc2"].x_px[0] == off.cameras["fsc2"].x_px[0]


@pytest.mark.parametrize("key,value,fragment", [
    ("guiding_modes", True, "fsc1.ros__parameters.guiding_modes: needs noise_model: photometric"),
    ("flux_events", [1.0, 2.0, 0.5], "fsc1.ros__parameters.flux_events: needs noise_model: photometric"),
])
def test_modes_and_flux_events_need_a_photometric_camera(key, value, fragment):
    doc = load_scenario(SCEN / "superbit_multi.yaml").to_document()
    doc["fsc1"]["ros__parameters"][key] = value
    with pytest.raises(ScenarioError, match=fragment.replace(".", r"\.")):
        from_document(doc)


@pytest.mark.parametrize("events", [[1.0, 2.0], [2.0, 1.0, 0.5], [1.0, 3.0, 0.5, 2.0, 4.0, 0.5],
                                    [1.0, 2.0, 0.0], [1.0, 2.0, -1.0], [1.0, 2.0, float("nan")]])
def test_bad_flux_events_are_refused_naming_the_key(events):
    doc = load_scenario(SCEN / "superbit_multi_photometric.yaml").to_document()
    doc["fsc2"]["ros__parameters"]["flux_events"] = events
    with pytest.raises(ScenarioError, match=r"fsc2\.ros__parameters\.flux_events: expected "):
        from_document(doc)
