"""plucker.py: the paper's (a, b) convention, transforms, meet test and distances."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from gencam_cli import plucker


def _rays(rng, n):
    return rng.normal(size=(n, 3)) * 3, rng.normal(size=(n, 3))


def test_paper_convention_from_two_points():
    # Eq. 1 with A, B affine: a = B - A, b = B x A; as a ray o = A, d = B - A.
    A, B = np.array([1.0, 2.0, 3.0]), np.array([-2.0, 0.5, 4.0])
    L = plucker.from_origins(A[None], (B - A)[None])[0]
    np.testing.assert_allclose(L[:3], B - A)
    np.testing.assert_allclose(L[3:], np.cross(B, A))
    # The usual moment o x d is the negative of the paper's b.
    np.testing.assert_allclose(L[3:], -np.cross(A, B - A))


def test_origins_round_trip_gives_the_same_line():
    rng = np.random.default_rng(0)
    o, d = _rays(rng, 100)
    L = plucker.from_origins(o, d)
    o2, d2 = plucker.to_origins(L)
    np.testing.assert_array_equal(d2, d)
    assert np.abs(np.cross(o2 - o, d)).max() < 1e-12  # o2 is on the same line
    assert np.abs(np.einsum("ij,ij->i", o2, d)).max() < 1e-12  # and closest to the origin
    np.testing.assert_allclose(plucker.from_origins(o2, d2), L, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_transform_of_lines_matches_transform_of_points(seed):
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    t = rng.normal(size=3) * 10
    o, d = _rays(rng, 20)
    moved = plucker.transform(plucker.from_origins(o, d), R, t)
    expected = plucker.from_origins(o @ R.T + t, d @ R.T)
    np.testing.assert_allclose(moved, expected, atol=1e-10)
    np.testing.assert_allclose(plucker.from_origins(o, d) @ plucker.line_motion(R, t).T,
                               expected, atol=1e-10)


def test_meet_test_of_eq_2():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(50, 3))
    L1 = plucker.from_origins(X, rng.normal(size=(50, 3)))
    L2 = plucker.from_origins(X, rng.normal(size=(50, 3)))
    assert np.abs(plucker.reciprocal(L1, L2)).max() < 1e-12
    np.testing.assert_allclose(np.einsum("ij,jk,ik->i", L2, plucker.OMEGA, L1),
                               plucker.reciprocal(L1, L2), atol=1e-12)
    L3 = plucker.from_origins(X + rng.normal(size=(50, 3)), rng.normal(size=(50, 3)))
    assert np.abs(plucker.reciprocal(L1, L3)).min() > 0


def test_distance_skew_lines_against_closest_points():
    rng = np.random.default_rng(2)
    L1 = plucker.from_origins(*_rays(rng, 200))
    L2 = plucker.from_origins(*_rays(rng, 200))
    p1, p2 = plucker.closest_points(L1, L2)
    np.testing.assert_allclose(plucker.distance(L1, L2), np.linalg.norm(p1 - p2, axis=1),
                               rtol=1e-9, atol=1e-12)
    # The closest points are on their lines and their join is orthogonal to both.
    o1, d1 = plucker.to_origins(L1)
    assert np.abs(np.cross(p1 - o1, d1)).max() < 1e-9
    assert np.abs(np.einsum("ij,ij->i", p2 - p1, d1)).max() < 1e-9


def test_distance_units_and_invariance():
    rng = np.random.default_rng(3)
    o1, d1 = _rays(rng, 50)
    o2, d2 = _rays(rng, 50)
    dist = plucker.distance(plucker.from_origins(o1, d1), plucker.from_origins(o2, d2))
    mm = plucker.distance(plucker.from_origins(1000 * o1, d1), plucker.from_origins(1000 * o2, d2))
    np.testing.assert_allclose(mm, 1000 * dist, rtol=1e-12)
    R, t = Rotation.random(random_state=3).as_matrix(), rng.normal(size=3)
    moved = plucker.distance(plucker.transform(plucker.from_origins(o1, d1), R, t),
                             plucker.transform(plucker.from_origins(o2, d2), R, t))
    np.testing.assert_allclose(moved, dist, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-14, 1e-9, 1e-6, 1e-3])
def test_distance_parallel_and_nearly_parallel(angle):
    # Line 1 is the X axis (plane y = 0); line 2 lies in the plane y = 2.5, tilted by `angle`
    # about Y through (0, 2.5, 0): whatever the angle, parallel or not, the distance is 2.5.
    L1 = plucker.from_origins(np.array([[0.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    d2 = np.array([[np.cos(angle), 0.0, np.sin(angle)]])
    L2 = plucker.from_origins(np.array([[7.0 - 7.0 * np.cos(angle), 2.5, -7.0 * np.sin(angle)]]),
                              d2)
    assert plucker.distance(L1, L2)[0] == pytest.approx(2.5, rel=1e-6)


def test_normalize_and_plucker_residual():
    rng = np.random.default_rng(4)
    L = plucker.from_origins(*_rays(rng, 10)) * rng.uniform(0.1, 10, size=(10, 1))
    n = plucker.normalize(L)
    np.testing.assert_allclose(np.linalg.norm(n[:, :3], axis=1), 1.0)
    assert np.abs(plucker.plucker_residual(L)).max() < 1e-12
    at_infinity = np.array([[0, 0, 0, 0, 3.0, 4.0]])
    np.testing.assert_allclose(plucker.normalize(at_infinity), [[0, 0, 0, 0, 0.6, 0.8]])


def test_transform_of_a_stack_of_poses_is_each_pose_in_turn():
    rng = np.random.default_rng(11)
    L = plucker.from_origins(rng.normal(size=(7, 3)), rng.normal(size=(7, 3)))
    R = Rotation.random(4, random_state=rng).as_matrix()
    t = rng.normal(size=(4, 3))
    stacked = plucker.transform(L, R, t)
    assert stacked.shape == (4, 7, 6)
    for k in range(4):
        np.testing.assert_allclose(stacked[k], plucker.transform(L, R[k], t[k]),
                                   rtol=1e-13, atol=1e-14)
    one = plucker.transform(L[0], R[0], t[0])          # a single line keeps its shape
    assert one.shape == (6,)
