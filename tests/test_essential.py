"""Reduced essential matrices (essential.py): Table 3 falls out of the bases, the matrices are
the paper's, conditioning is a similarity undone exactly, the chunked solve is the SVD."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gencam_cli import classes, essential, plucker

TABLE_3 = {"non_central": 17, "axial": 16, "axial_infinite": 11, "x_slit": 13,
           "x_slit_infinite": 10, "central": 8, "central_infinite": 4}


def generic_fit(name, rng):
    """A class in a random view frame, with generic (random) parameters."""
    p, u = rng.normal(size=3), rng.normal(size=3)
    if name == "central":
        return classes.central(p)
    if name == "central_infinite":
        return classes.central_infinite(u)
    if name == "axial":
        return classes.axial(p, u)
    if name == "axial_infinite":
        return classes.axial_infinite(u)
    if name == "x_slit":
        return classes.x_slit((p, u), (rng.normal(size=3) * 2, rng.normal(size=3)))
    if name == "x_slit_infinite":
        return classes.x_slit_infinite((p, u), rng.normal(size=3))
    if name == "linear_complex":
        return classes.linear_complex(rng.normal(size=6))
    return classes.non_central()


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("name", list(TABLE_3))
def test_table_3_minimal_counts_come_out_of_the_bases(name, seed):
    fit = generic_fit(name, np.random.default_rng(seed))
    emap = essential.factor_map(fit.basis, fit.basis)
    assert emap.n_min == TABLE_3[name]
    assert emap.rank + emap.null.shape[1] == 18


def test_linear_complex_and_mixed_pairs():
    rng = np.random.default_rng(1)
    lc = generic_fit("linear_complex", rng)
    assert essential.factor_map(lc.basis, lc.basis).n_min == 16  # as axial
    c, a, nc = (generic_fit(n, rng) for n in ("central", "axial", "non_central"))
    # The paper's conclusion: a central and an axial view, a 3 x 5 (view 2 axial) matrix.
    assert essential.factor_map(c.basis, a.basis).shape == (5, 3)
    assert essential.factor_map(c.basis, a.basis).n_min == 14
    assert essential.factor_map(a.basis, c.basis).n_min == 14
    assert essential.factor_map(c.basis, nc.basis).n_min == 17


def random_pose(rng):
    return Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)


def test_reduced_matrices_are_the_papers():
    rng = np.random.default_rng(2)
    R, t = random_pose(rng)
    En = essential.essential_full(R, t)
    np.testing.assert_allclose(En[:3, :3], -plucker.skew(t) @ R)
    ax = classes.axial([0, 0, 0], [0, 0, 1])
    np.testing.assert_allclose(essential.reduced_essential(R, t, ax.basis, ax.basis), En[:5, :5])
    (R11, R12, R13), (R21, R22, R23), (R31, R32, R33) = R
    t1, t2, t3 = t
    ai = classes.axial_infinite([1, 0, 0])
    E_ai = np.array([[t1 * R32 - t3 * R12, t1 * R33 - t3 * R13, R21, R22, R23],
                     [t2 * R12 - t1 * R22, t2 * R13 - t1 * R23, R31, R32, R33],
                     [R12, R13, 0, 0, 0], [R22, R23, 0, 0, 0], [R32, R33, 0, 0, 0]])
    np.testing.assert_allclose(essential.reduced_essential(R, t, ai.basis, ai.basis), E_ai,
                               atol=1e-15)
    ci = classes.central_infinite([0, 0, 1])
    E_ci = np.array([[t2 * R13 - t1 * R23, R31, R32], [R13, 0, 0], [R23, 0, 0]])
    np.testing.assert_allclose(essential.reduced_essential(R, t, ci.basis, ci.basis), E_ci,
                               atol=1e-15)
    central = classes.central([0, 0, 0])
    np.testing.assert_allclose(essential.reduced_essential(R, t, central.basis, central.basis),
                               -plucker.skew(t) @ R)


def test_x_slit_matrix_is_the_papers_section_6_3():
    rng = np.random.default_rng(3)
    R, t = random_pose(rng)
    (R11, R12, R13), (R21, R22, R23), (R31, R32, R33) = R
    f1 = classes.x_slit(([0, 0, 0], [0, 0, 1]), ([0.3, 1.0, 0.2], [0.8, 0.0, 0.5]))
    f2 = classes.x_slit(([0, 0, 0], [0, 0, 1]), ([-0.2, 2.0, 0.1], [0.4, 0.0, -0.9]))
    W1, Y1, W2, Y2 = f1.params["W"], f1.params["Y"], f2.params["W"], f2.params["Y"]
    # The canonical frames are the view frames here (slit 1 on Z, slit 2 through the Y axis)
    # only up to a translation along Z; use the pose between the canonical frames.
    Rc, tc = essential.canonical_pose(R, t, f1, f2)
    (R11, R12, R13), (R21, R22, R23), (R31, R32, R33) = Rc
    A = np.zeros((4, 4))
    A[:3, :3] = -plucker.skew(tc) @ Rc
    E_xff = A + np.array([
        [R11 * (W1 + W2), R12 * W2, R13 * W2 - R11 * Y1, R12],
        [R21 * W1, 0, -R21 * Y1, R22],
        [R31 * W1 - R11 * Y2, -R12 * Y2, -R13 * Y2 - R31 * Y1, R32],
        [R21, R22, R23, 0]])
    np.testing.assert_allclose(essential.reduced_essential(Rc, tc, f1.basis, f2.basis), E_xff,
                               atol=1e-14)


def test_essential_map_is_linear_in_the_pose_vector():
    rng = np.random.default_rng(4)
    for name in TABLE_3:
        f1, f2 = generic_fit(name, rng), generic_fit(name, rng)
        R, t = random_pose(rng)
        E = essential.reduced_essential(R, t, f1.basis, f2.basis)
        np.testing.assert_allclose(essential.essential_map(f1.basis, f2.basis)
                                   @ essential.pose_vector(R, t), E.ravel(), atol=1e-14)
        emap = essential.factor_map(f1.basis, f2.basis)
        np.testing.assert_allclose(emap.U @ (emap.Mw @ essential.pose_vector(R, t)), E.ravel(),
                                   atol=1e-13)


@pytest.mark.parametrize("name,dim", [("non_central", 3), ("axial", 1), ("central", 0),
                                      ("central_infinite", 3), ("axial_infinite", 3),
                                      ("x_slit", 0), ("x_slit_infinite", 1),
                                      ("linear_complex", 1)])
def test_allowed_translations_keep_the_canonical_form(name, dim):
    rng = np.random.default_rng(5)
    fit = generic_fit(name, rng)
    T = essential.allowed_translations(fit.basis)
    assert T.shape == (3, dim)
    if dim:
        delta = T @ rng.normal(size=dim)
        L = fit.basis @ rng.normal(size=(fit.dim, 20))
        moved = plucker.transform(L.T, np.eye(3), delta)
        Q, _ = np.linalg.qr(fit.basis)
        assert np.abs(moved - moved @ Q @ Q.T).max() < 1e-12


def test_conditioning_is_a_similarity_undone_exactly():
    rng = np.random.default_rng(6)
    f1, f2 = generic_fit("x_slit", rng), generic_fit("non_central", rng)
    L1 = plucker.from_origins(rng.normal(size=(30, 3)) * 100, rng.normal(size=(30, 3)))
    L2 = plucker.from_origins(rng.normal(size=(30, 3)) * 100 + 500, rng.normal(size=(30, 3)))
    c1, c2 = essential.conditioning(f1, f2, L1, L2)
    L1n = c1.lines(L1)
    # The normalised lines are the view's lines moved by the similarity X_n = (R X + t') / s.
    o, d = plucker.to_origins(L1)
    np.testing.assert_allclose(plucker.normalize(L1n),
                               plucker.normalize(plucker.from_origins(c1.points(o), d @ f1.R_c_v.T)),
                               atol=1e-12)
    assert c1.scale == c2.scale > 1  # one common length, of the data's size
    np.testing.assert_allclose(c1.basis[list(c1.coords)], np.eye(4), atol=1e-15)
    R, t = random_pose(rng)
    Rn, tn = essential.normalised_pose(R, t, f1, c1, f2, c2)
    R2, t2 = essential.similarity_pose(Rn, tn, f1, c1, f2, c2)
    np.testing.assert_allclose(R2, R, atol=1e-14)
    np.testing.assert_allclose(t2, t, atol=1e-12)


def test_chunked_solve_matches_the_svd_of_the_whole_design_matrix():
    rng = np.random.default_rng(7)
    f = generic_fit("axial", rng)
    emap = essential.factor_map(f.basis, f.basis)
    l1, l2 = rng.normal(size=(1000, 5)), rng.normal(size=(1000, 5))
    sol = essential.solve_linear(l1, l2, emap, chunk_rows=137)
    _, s, Vt = np.linalg.svd(essential.design_rows(l1, l2, emap.U), full_matrices=False)
    np.testing.assert_allclose(sol.singular_values, s, rtol=1e-12)
    assert abs(abs(sol.vectors[:, -1] @ Vt[-1]) - 1) < 1e-12
    # From the rays, chunk by chunk: the same system.
    L1, L2 = rng.normal(size=(1000, 6)), rng.normal(size=(1000, 6))
    c1, c2 = essential.conditioning(f, f, L1, L2)
    em = essential.factor_map(c1.basis, c2.basis)
    rays = essential.solve_rays(L1, L2, c1, c2, em, chunk_rows=97)
    ref = essential.solve_linear(c1.reduce(L1), c2.reduce(L2), em)
    np.testing.assert_allclose(rays.singular_values, ref.singular_values, rtol=1e-12)
    # Through the normal matrix: the same null vector, singular values down to ~sqrt(eps).
    big = essential.solve_linear(l1, l2, emap, chunk_rows=137, qr_max_rows=10)
    np.testing.assert_allclose(big.singular_values, s, rtol=1e-8)
    assert abs(abs(big.vectors[:, -1] @ Vt[-1]) - 1) < 1e-10
    # Fewer rows than unknowns: zeros make up the missing singular values.
    few = essential.solve_linear(l1[:5], l2[:5], emap)
    assert len(few.singular_values) == emap.rank and few.singular_values[-1] == 0
