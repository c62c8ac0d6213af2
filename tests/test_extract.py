"""R, t from a reduced essential matrix (gencam_cli/extract.py): the polish's Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gencam_cli import classes, essential, extract, rotations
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


def _scene_structure(name, n, seed, noise=0.0):
    """A seeded scene's exact structure: (struct, W (r, 1) of the true pose, truth R)."""
    sim = simulate(name, n=n, seed=seed, canonical=True)
    fit1 = classes.fit_class(sim.corr.view1, name)
    fit2 = classes.fit_class(sim.corr.view2, name)
    emap = essential.factor_map(fit1.basis, fit2.basis)
    truth = sim.corr.truth
    w = emap.Mw @ essential.pose_vector(truth.R_2_1, truth.t_2_1)
    return extract._Structure(emap), (w / np.linalg.norm(w))[:, None], truth.R_2_1


@pytest.mark.parametrize("name", ["non_central", "axial", "x_slit"])
def test_polish_converges_to_the_exact_pose(name):
    """From rotations 10 degrees off, the polish reaches the pose whose structured matrix is
    the exact estimate (misfit at rounding, R within 1e-9 rad), for m = 1 and for a 2-d
    candidate space holding it (y then finds the true combination)."""
    struct, W1, R_true = _scene_structure(name, 60, 3)
    rng = np.random.default_rng(8)
    extra = rng.normal(size=(W1.shape[0], 1))
    extra -= W1 @ (W1.T @ extra)
    W2 = np.hstack([W1, extra / np.linalg.norm(extra)])
    offs = Rotation.from_rotvec(np.radians(10.0) * Rotation.random(3, random_state=rng)
                                .as_rotvec() / np.pi).as_matrix()
    for W in (W1, W2):
        y0 = np.ones(W.shape[1]) / np.sqrt(W.shape[1])
        for R0 in offs @ R_true:
            R, y, f, jac = extract._polish(struct, W, R0, y0)
            assert f < 1e-12
            assert rotations.angle(R, R_true) < 1e-9
            assert jac.shape == (W.shape[0] + (W.shape[1] > 1), 3 + (W.shape[1] > 1) * 2)
            np.testing.assert_allclose(np.linalg.norm(y), 1.0, atol=1e-15)


@pytest.mark.parametrize("m", [1, 3])
def test_batched_polish_equals_one_start_at_a_time(m):
    """Each start of a batch ends as it would alone (the same steps; rounding aside), also
    when the starts stop after different numbers of evaluations."""
    struct, W1, _ = _scene_structure("axial", 50, 4)
    rng = np.random.default_rng(9)
    W = np.linalg.qr(np.hstack([W1, rng.normal(size=(W1.shape[0], m - 1))]))[0]
    R0s = Rotation.random(5, random_state=rng).as_matrix()
    Y0 = rng.normal(size=(5, m))
    for nfev in (3, 24, None):
        batch = extract._polishes(struct, W, R0s, Y0, max_nfev=nfev)
        for R0, y0, (R, y, f, jac) in zip(R0s, Y0, batch):
            R1, y1, f1, jac1 = extract._polish(struct, W, R0, y0, max_nfev=nfev)
            np.testing.assert_allclose(R, R1, atol=1e-9)
            np.testing.assert_allclose(f, f1, rtol=1e-7, atol=1e-12)
            np.testing.assert_allclose(np.abs(y @ y1), 1.0, atol=1e-9)


def test_angle_between_rotations_in_closed_form():
    rng = np.random.default_rng(6)
    for angle in (0.0, 1e-9, 1e-4, 0.5, 3.0, np.pi - 1e-6):
        axis = rng.normal(size=3)
        Rb = Rotation.random(random_state=rng).as_matrix()
        Ra = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix() @ Rb
        assert abs(rotations.angle(Ra, Rb) - angle) < 1e-12 + 1e-9 * angle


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


def test_grid_misfit_is_the_misfit_of_the_grid_and_the_structure_is_reused():
    struct, W1, _ = _scene_structure("x_slit", 40, 5)
    rng = np.random.default_rng(3)
    W = np.linalg.qr(np.hstack([W1, rng.normal(size=(W1.shape[0], 1))]))[0]
    f, Y = struct.misfit(extract._grid(), W)
    for _ in range(2):                       # the cached bases, for another W too
        fg, Yg = struct.grid_misfit(W)
        np.testing.assert_allclose(fg, f, rtol=1e-9, atol=1e-13)
        np.testing.assert_allclose(np.abs(np.einsum("nm,nm->n", Yg, Y)), 1.0, atol=1e-7)
        W = W[:, :1]
        f, Y = struct.misfit(extract._grid(), W)
    emap = essential.factor_map(np.eye(6), np.eye(6))
    # Equal bases (each class pair's fits of every estimate) give one map and one structure.
    assert essential.factor_map(np.eye(6), np.eye(6)) is emap
    assert extract._structure(emap) is extract._structure(emap)
    other = essential.factor_map(np.eye(6)[:, :5], np.eye(6))
    assert other is not emap and extract._structure(other) is not extract._structure(emap)
    with pytest.raises(ValueError, match="read-only"):
        emap.Mw[0, 0] = 1.0                  # shared, so it cannot be changed by one user


def test_polish_does_not_walk_along_an_undetermined_rotation():
    """Two central_infinite views fix R only up to a one-parameter family (a null direction
    of the polish's Jacobian): polishing a polished pose again leaves it where it is, under
    noise too (the steps have no component along that direction)."""
    struct, W, R_true = _scene_structure("central_infinite", 40, 2)
    rng = np.random.default_rng(12)
    W = W + 1e-4 * rng.normal(size=W.shape)
    W /= np.linalg.norm(W)
    R0 = Rotation.from_rotvec(0.2 * rng.normal(size=3)).as_matrix() @ R_true
    R1, y1, f1, jac = extract._polish(struct, W, R0, np.ones(1))
    sv = np.linalg.svd(jac, compute_uv=False)
    assert sv[-1] < 1e-12 * sv[0]                       # the family is there
    R2, _, f2, _ = extract._polish(struct, W, R1, y1)
    assert rotations.angle(R1, R2) < 1e-10
    assert f2 <= f1 * (1 + 1e-9) + 1e-15


def test_lm_steps_have_no_component_along_null_directions():
    """A Jacobian with an exact null direction (and one at rounding level): at any damping,
    even none, the step is the damped least-squares step on the other directions only (a
    plain damped solve would amplify rounding along the null direction by 1 / mu)."""
    rng = np.random.default_rng(13)
    J = rng.normal(size=(2, 8, 4))
    null = rng.normal(size=(2, 4))
    null /= np.linalg.norm(null, axis=1, keepdims=True)
    J -= np.einsum("nkp,np,nq->nkq", J, null, null)                 # J null = 0
    J += 1e-17 * rng.normal(size=J.shape)                           # rounding
    r = rng.normal(size=(2, 8))
    scale = np.linalg.norm(J, axis=1)
    for mu in (1e-3, 1e-30, 0.0):
        step = extract._lm_steps(J, r, scale, np.full(2, mu))
        for k in range(2):
            Js = J[k] / scale[k]
            Us, ss, Vs = np.linalg.svd(Js, full_matrices=False)
            keep = ss > 1e-7 * ss[0]
            expect = -Vs[keep].T @ (ss[keep] / (ss[keep] ** 2 + mu) * (Us[:, keep].T @ r[k]))
            np.testing.assert_allclose(step[k] * scale[k], expect, rtol=1e-9, atol=1e-12)
            assert abs((step[k] * scale[k]) @ Vs[~keep].T).max() < 1e-12


@pytest.mark.parametrize("chosen", [[], [0, 1]])
def test_distinct_starts_equal_the_greedy_choice_one_pair_at_a_time(chosen):
    """The chunked choice of distinct starts is the plain greedy one: rotations clustered in
    a few places, so that most candidates are refused and the choice runs over several
    chunks."""
    rng = np.random.default_rng(14)
    centres = Rotation.random(6, random_state=rng).as_matrix()
    jitter = Rotation.from_rotvec(0.3 * rng.normal(size=(300, 3))).as_matrix()
    Rs = jitter @ centres[rng.integers(0, 6, size=300)]
    order = [int(i) for i in rng.permutation(300) if i not in chosen]
    for limit in (len(chosen) + 15, len(chosen) + 3):
        expect = list(chosen)
        for i in order:
            if len(expect) >= limit:
                break
            if all(rotations.angle(Rs[i], Rs[j]) > extract._DISTINCT_START for j in expect):
                expect.append(i)
        assert extract._distinct(Rs, order, chosen, limit) == expect
    assert len(expect) > len(chosen) + 1
    angles = rotations.angles(Rs[:5, None], Rs[None, :7])
    np.testing.assert_allclose(angles, [[rotations.angle(a, b) for b in Rs[:7]] for a in Rs[:5]],
                               atol=1e-15)
