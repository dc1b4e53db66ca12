"""Ray trace against hand-derived cases (spec §3)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from fgs_nodes.core.optics import OpticsParams, OpticsPlant, mirror_normal_m, mount_matrix, reflect
from fgs_nodes.core.model import scenario_plant_model
from fgs_nodes.core.scenario import load_scenario
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]

D_MM = 180.0


def plant(points, **kw):
    p = {"fsm_to_focal_plane_mm": D_MM, "fold_alpha_deg": 45.0, "empirical_gain": kw.pop("gain", 1.0), **kw}
    return OpticsPlant(OpticsParams.from_params(p), points)


@pytest.mark.parametrize("point", [(0.0, 20.3), (0.0, -20.3), (18.0, 12.0), (-18.0, 0.0), (5.0, -7.0)])
def test_pure_roll_moves_a_point_at_radius_r_by_r_dtheta(point):
    dtheta = 4.85e-6  # 1 arcsec
    d = plant([point]).displacement_mm([0.0, 0.0, dtheta], 0.0, 0.0)[0]
    r = np.hypot(*point)
    # |d| = r dθ to first order; the neglected terms are O(r dθ²) ~ 1e-10 relative
    assert np.hypot(*d) == pytest.approx(r * dtheta, rel=1e-6)
    # and the motion is tangential (perpendicular to the radius)
    assert abs(np.dot(d, point)) / (r * np.hypot(*d)) < 1e-4


def test_roll_about_the_boresight_leaves_the_boresight_still():
    d = plant([(0.0, 0.0)]).displacement_mm([0.0, 0.0, 1e-4], 0.0, 0.0)
    assert_allclose(d, 0.0, atol=1e-12)


@pytest.mark.parametrize("angle", [1e-6, 1e-4, 1e-2])
def test_in_plane_mirror_tip_deflects_the_reflected_ray_by_twice_the_tip(angle):
    c = mount_matrix(np.radians(45.0), 0.0)
    r_in = np.array([0.0, 0.0, 1.0])
    r0 = reflect(r_in, c @ mirror_normal_m(0.0, 0.0))
    r1 = reflect(r_in, c @ mirror_normal_m(angle, 0.0))
    deflection = np.arctan2(np.linalg.norm(np.cross(r0, r1)), r0 @ r1)  # well-conditioned for tiny angles
    assert deflection == pytest.approx(2 * angle, rel=1e-9)


def test_boresight_sensitivities_are_2d_in_plane_and_sqrt2_d_out_of_plane():
    j = plant([(0.0, 0.0)]).jacobian_mm_per_rad()[0]
    # [[dx/dtip, dx/dtilt], [dy/dtip, dy/dtilt]]
    assert abs(j[1, 0]) == pytest.approx(2 * D_MM, rel=1e-6)
    assert abs(j[0, 1]) == pytest.approx(np.sqrt(2) * D_MM, rel=1e-6)
    assert abs(j[0, 0]) < 1e-6 and abs(j[1, 1]) < 1e-6


def test_out_of_plane_sensitivity_is_field_dependent_about_25_percent_across_the_fscs():
    j = plant([(0.0, 20.3), (0.0, -20.3)]).jacobian_mm_per_rad()
    ratio = j[0, 0, 1] / j[1, 0, 1]
    # cos(45° - 6.43°) / cos(45° + 6.43°) = 1.255 (spec §3: "about 25 %")
    expected = np.cos(np.radians(45) - np.arctan(20.3 / D_MM)) / np.cos(np.radians(45) + np.arctan(20.3 / D_MM))
    assert ratio == pytest.approx(expected, rel=0.02)


def test_uniform_projection_moves_every_point_by_the_boresight_jacobian():
    pts = [(0.0, 20.3), (0.0, -20.3), (18.0, 12.0)]
    p = plant(pts, projection="uniform", gain=58.39)
    d = p.displacement_mm([0.0, 0.0, 0.0], 1e-5, -2e-5)
    assert_allclose(d, np.tile(p.boresight_jacobian_mm_per_rad @ [1e-5, -2e-5], (3, 1)), rtol=1e-12)


@pytest.mark.parametrize("name", ["superbit_single", "gigabit_single"])
def test_jacobian_sign_matches_the_controller_convention(name):
    """θ = +κp,y ĉ_y and φ = −κp,x ĉ_x close a negative-feedback loop only if
    dy/dθ < 0 and dx/dφ > 0 at the active camera; the trace must give that."""
    s = load_scenario(f"{REPO_ROOT}/scenarios/{name}.yaml")
    m = scenario_plant_model(s)
    j = m.camera_optics.jacobian_mm_per_rad()
    for jc in j:
        assert jc[1, 0] < 0, "dy/dtip must be negative"
        assert jc[0, 1] > 0, "dx/dtilt must be positive"


def test_empirical_gain_scales_every_displacement():
    pts = [(0.0, 20.3), (18.0, -12.0)]
    a = plant(pts).displacement_mm([1e-6, 2e-6, 3e-6], 1e-5, 1e-5)
    b = plant(pts, gain=58.39).displacement_mm([1e-6, 2e-6, 3e-6], 1e-5, 1e-5)
    assert_allclose(b, 58.39 * a, rtol=1e-12)


@pytest.mark.parametrize("projection", ["exact", "uniform"])
def test_scalar_fast_path_equals_the_vectorised_trace(projection):
    rng = np.random.default_rng(1)
    p = plant(rng.uniform(-25, 25, (8, 2)), projection=projection, gain=58.39)
    for _ in range(50):
        att = rng.normal(0, 3e-5, 3)
        tip, tilt = rng.normal(0, 1e-4, 2)
        # 1e-10 mm = 1e-13 m: rounding of ~1000 mm ray origins times the gain
        assert_allclose(np.array(p.displacement_fast_mm(att, tip, tilt)), p.displacement_mm(att, tip, tilt),
                        rtol=0, atol=1e-10)


def test_time_series_trace_equals_step_by_step():
    rng = np.random.default_rng(2)
    p = plant([(0.0, 20.3), (3.0, 4.0)], gain=58.39)
    att = rng.normal(0, 3e-5, (20, 3))
    u = rng.normal(0, 1e-4, (20, 2))
    series = p.displacement_series_mm(att, u[:, 0], u[:, 1])
    steps = np.stack([p.displacement_mm(a, *uu) for a, uu in zip(att, u)])
    assert_allclose(series, steps, rtol=0, atol=1e-12)
