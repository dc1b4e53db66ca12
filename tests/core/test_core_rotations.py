"""Exponential map: exact, orthogonal, and equal to the matrix exponential series."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from fgs_nodes.core.rotations import expm_so3, skew


def _expm_series(k, terms=40):
    out, term = np.eye(3), np.eye(3)
    for n in range(1, terms):
        term = term @ k / n
        out = out + term
    return out


@pytest.mark.parametrize("theta", [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 4.85e-6],        # 1 arcsec roll
    [1e-5, -2e-5, 3e-5],        # small-angle branch
    [2e-4, 1e-4, -3e-4],        # closed-form branch just above the switch
    [0.3, -0.2, 1.1],           # large angle
    [np.pi / 2, 0.0, 0.0],
])
def test_expm_matches_series_and_is_a_rotation(theta):
    r = expm_so3(theta)
    assert_allclose(r, _expm_series(skew(theta)), rtol=0, atol=1e-14)
    assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)


def test_expm_keeps_its_axis_and_turns_by_its_angle():
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    r = expm_so3(0.7 * axis)
    assert_allclose(r @ axis, axis, atol=1e-15)
    assert np.arccos((np.trace(r) - 1) / 2) == pytest.approx(0.7, abs=1e-12)


def test_expm_is_vectorised_over_leading_dims():
    th = np.random.default_rng(0).normal(0, 1e-3, (5, 4, 3))
    r = expm_so3(th)
    assert r.shape == (5, 4, 3, 3)
    assert_allclose(r[2, 3], expm_so3(th[2, 3]), atol=0)


@pytest.mark.parametrize("angles_rad", [
    [1e-6, 2e-5, 9e-5],                  # every angle in the series' range
    [2e-4, 0.3, np.pi / 2],              # every angle in the closed form's
    [1e-6, 0.3, 5e-5, 2e-4, 0.0, 1.1],   # both, and zero
])
def test_expm_of_a_batch_is_bit_equal_to_one_at_a_time(angles_rad):
    """Each branch (all small, none small, mixed) gives every rotation exactly as alone (the graph's plant traces
    a block of steps at once and must stay bit-equal to the engine, which traces its run in chunks)."""
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(len(angles_rad), 3))
    th = axes / np.linalg.norm(axes, axis=1, keepdims=True) * np.asarray(angles_rad)[:, None]
    batch = expm_so3(th)
    for i in range(len(th)):
        assert np.array_equal(batch[i], expm_so3(th[i])), f"rotation {i} ({angles_rad[i]} rad)"


def test_skew_is_the_cross_product_matrix():
    rng = np.random.default_rng(4)
    v, w = rng.normal(size=(2, 7, 3))
    assert_allclose(np.einsum('nij,nj->ni', skew(v), w), np.cross(v, w), rtol=0, atol=1e-15)
    assert skew(v[0]).shape == (3, 3)
    assert_allclose(skew(v) + np.swapaxes(skew(v), -1, -2), 0.0, atol=0)
