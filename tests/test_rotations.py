"""gencam_cli.rotations against scipy's Rotation, to rounding: the estimate path's rotations
without importing scipy.spatial."""

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gencam_cli import rotations


def test_exp_is_from_rotvec_batched_and_alone():
    """exp([w]x) in closed form, for a stack of rotation vectors (small ones and near a half
    turn too)."""
    rng = np.random.default_rng(5)
    w = rng.normal(size=(7, 3)) * np.array([[1.0], [1e-3], [1e-9], [0.0], [3.0], [1e-7],
                                            [1.0]])
    w[-1] *= (np.pi - 1e-9) / np.linalg.norm(w[-1])
    Rs = rotations.exp(w)
    np.testing.assert_allclose(Rs, Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
    for wi, Ri in zip(w, Rs):
        np.testing.assert_allclose(rotations.exp(wi), Ri, atol=1e-15)


def test_log_is_as_rotvec_and_inverts_exp():
    """The rotation vector back from the matrix, at small angles, ordinary ones and within
    1e-6 of a half turn (where the skew part vanishes), as scipy's as_rotvec."""
    rng = np.random.default_rng(6)
    axes = rng.normal(size=(7, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    for u, theta in zip(axes, (1e-12, 1e-6, 0.3, 2.0, np.pi - 1e-3, np.pi - 1e-6, 1.0)):
        R = Rotation.from_rotvec(theta * u).as_matrix()
        w = rotations.log(R)
        np.testing.assert_allclose(w, Rotation.from_matrix(R).as_rotvec(), atol=1e-9)
        np.testing.assert_allclose(rotations.exp(w), R, atol=1e-14)


def test_random_is_scipys():
    """The same draws and matrices as scipy's Rotation.random (rounding aside), orthonormal
    with determinant 1, and the generator left where scipy leaves it."""
    rng_a, rng_b = np.random.default_rng(11), np.random.default_rng(11)
    Rs = rotations.random(50, rng_a)
    np.testing.assert_allclose(Rs, Rotation.random(50, random_state=rng_b).as_matrix(),
                               atol=1e-15)
    np.testing.assert_allclose(Rs @ np.swapaxes(Rs, 1, 2), np.broadcast_to(np.eye(3), Rs.shape),
                               atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(Rs), 1.0, atol=1e-14)
    assert rng_a.normal() == rng_b.normal()


@pytest.mark.parametrize("target", [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
def test_aligning_is_scipys_align_vectors(target):
    """The smallest rotation taking u onto the target is scipy's ``align_vectors`` (to
    rounding), for generic directions, near and exactly at the target and its opposite (the
    half-turn branch and its axis), so that canonical frames do not move."""
    t = np.array(target)
    rng = np.random.default_rng(3)
    us = list(rng.normal(size=(200, 3)))
    us += [t, -t, t + 1e-9 * rng.normal(size=3), -t + 1e-12 * rng.normal(size=3),
           -t + 5e-4 * rng.normal(size=3), -t + 2e-3 * rng.normal(size=3),
           np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, -1.0]), np.array([-1.0, 0.0, 0.0])]
    for u in us:
        u = u / np.linalg.norm(u)
        R = rotations.aligning(u, t)
        np.testing.assert_allclose(R, Rotation.align_vectors([t], [u])[0].as_matrix(),
                                   atol=1e-12)
        np.testing.assert_allclose(R @ u, t, atol=1e-14)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    for angle in rng.uniform(-7, 7, 20):
        np.testing.assert_allclose(rotations.about_z(angle),
                                   Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix(),
                                   atol=1e-15)


def test_nearest_reorthonormalises_as_scipy_and_fixes_the_sign():
    rng = np.random.default_rng(8)
    R = Rotation.random(random_state=rng).as_matrix()
    noisy = R + 1e-9 * rng.normal(size=(3, 3))
    np.testing.assert_allclose(rotations.nearest(noisy), Rotation.from_matrix(noisy).as_matrix(),
                               atol=1e-15)
    np.testing.assert_allclose(rotations.nearest(-2.5 * R), R, atol=1e-14)


def test_estimate_does_not_import_scipy_spatial():
    """A default estimate (robust and refined) runs without scipy.spatial (its import is
    ~0.2 s of every process); only the rare global solve's octahedral starts need it."""
    code = ("import sys; from gencam_cli import io, estimate; "
            "c = io.read_correspondences('sample_data/non_central.csv'); "
            "estimate.estimate(c, robust=True, refine=True); "
            "print('scipy.spatial' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=__import__("pathlib").Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
