"""R, t from a reduced essential matrix (gencam_cli/extract.py): the polish's Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gencam_cli import classes, essential, extract
from gencam_cli.simulate import simulate


@pytest.mark.parametrize("name,m", [("non_central", 1), ("axial", 2), ("central", 1),
                                    ("x_slit", 3)])
def test_residual_jacobian_matches_finite_differences(name, m):
    """The exact derivative of the projected residual (I - P(R)) W y, in R and in y."""
    sim = simulate(name, n=60, seed=3, canonical=True)
    fit1 = classes.fit_class(sim.corr.view1, name)
    fit2 = classes.fit_class(sim.corr.view2, name)
    struct = extract._Structure(essential.factor_map(fit1.basis, fit2.basis))
    rng = np.random.default_rng(4)
    r = struct.Mw.shape[0]
    W, y = rng.normal(size=(r, m)), rng.normal(size=m)
    R = Rotation.random(random_state=rng).as_matrix()
    res, D_w, D_y = struct.residual_jacobian(R, W, y)
    np.testing.assert_allclose(res, struct.residual(R, W, y), atol=1e-12)
    h = 1e-6
    fd_w = np.column_stack([
        (struct.residual(Rotation.from_rotvec(h * e).as_matrix() @ R, W, y)
         - struct.residual(Rotation.from_rotvec(-h * e).as_matrix() @ R, W, y)) / (2 * h)
        for e in np.eye(3)])
    fd_y = np.column_stack([(struct.residual(R, W, y + h * e)
                             - struct.residual(R, W, y - h * e)) / (2 * h) for e in np.eye(m)])
    np.testing.assert_allclose(D_w, fd_w, atol=1e-7 * max(1.0, np.abs(fd_w).max()))
    np.testing.assert_allclose(D_y, fd_y, atol=1e-7 * max(1.0, np.abs(fd_y).max()))


def test_left_jacobian_composes_rotation_vectors():
    rng = np.random.default_rng(5)
    w, dw = rng.normal(size=3), 1e-7 * rng.normal(size=3)
    lhs = Rotation.from_rotvec(w + dw).as_matrix()
    rhs = Rotation.from_rotvec(extract._left_jacobian(w) @ dw).as_matrix() @ \
        Rotation.from_rotvec(w).as_matrix()
    np.testing.assert_allclose(lhs, rhs, atol=1e-13)


def test_angle_between_rotations_in_closed_form():
    rng = np.random.default_rng(6)
    for angle in (0.0, 1e-9, 1e-4, 0.5, 3.0, np.pi - 1e-6):
        axis = rng.normal(size=3)
        Rb = Rotation.random(random_state=rng).as_matrix()
        Ra = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix() @ Rb
        assert abs(extract._angle(Ra, Rb) - angle) < 1e-12 + 1e-9 * angle


@pytest.mark.parametrize("name", ["non_central", "axial", "x_slit"])
def test_batched_translations_and_fronts_equal_one_pose_at_a_time(name):
    """The grid's cheirality sort takes its rough translations and front shares for all
    starts at once: the same as one start at a time (rounding aside)."""
    sim = simulate(name, n=80, seed=6, canonical=True)
    c = sim.corr
    fit1, fit2 = classes.fit_class(c.view1, name), classes.fit_class(c.view2, name)
    struct = extract._Structure(essential.factor_map(fit1.basis, fit2.basis))
    rng = np.random.default_rng(2)
    r = struct.Mw.shape[0]
    W = rng.normal(size=(r, 2))
    Rs = Rotation.random(12, random_state=rng).as_matrix()
    Rs[0] = sim.corr.truth.R_2_1
    Y = rng.normal(size=(12, 2))
    ts = struct.translations(Rs, W, Y)
    for R, y, t in zip(Rs, Y, ts):
        np.testing.assert_allclose(t, struct.translation(R, W, y), rtol=1e-8, atol=1e-10)
    cheir = extract.Cheirality(c.view1.plucker, c.view1.origins, c.view2.plucker,
                               c.view2.origins)
    ts[0] = sim.corr.truth.t_2_1
    d1, d2 = cheir.depths(Rs, ts)
    for R, t, e1, e2 in zip(Rs, ts, d1, d2):
        one1, one2 = cheir.depths(R, t)
        np.testing.assert_allclose(e1, one1, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(e2, one2, rtol=1e-10, atol=1e-12)
    fronts = cheir.fronts(Rs, ts)
    assert fronts.shape == (12,) and fronts[0] == 1.0          # all of them, at the truth
    # Shares of the same depths: equal unless a depth lies within rounding of the bound.
    np.testing.assert_allclose(fronts, [cheir.front(R, t) for R, t in zip(Rs, ts)],
                               atol=1.0 / len(c) + 1e-12)
