"""The cheaper forms of the robust stage's computations: the eigensolver's Levenberg-Marquardt
step (gencam_cli/minimal.py), the ray layer's coefficient tables (gencam_cli/raypairs.py) and
the scoring in chunks (gencam_cli/robust/loop.py), each against the plain computation it
replaces, on seeded data."""

from __future__ import annotations

import numpy as np
import pytest

from gencam_cli import minimal, raypairs, robust, rotations
from gencam_cli.simulate import simulate


def random_rotations(rng, n):
    return rotations.exp(rng.normal(size=(n, 3)))


def random_problems(rng, P, n, d):
    """P problems of n random unit lines per view (d = 4) or lines through the origins
    (d = 3); their coefficients (P, n d, 9) in the direct model's layout."""
    a1 = rng.normal(size=(P, n, 3))
    a2 = rng.normal(size=(P, n, 3))
    a1 /= np.linalg.norm(a1, axis=-1, keepdims=True)
    a2 /= np.linalg.norm(a2, axis=-1, keepdims=True)
    scale = 1.0 if d == 4 else 0.0
    b1 = scale * np.cross(a1, rng.normal(size=(P, n, 3)))
    b2 = scale * np.cross(a2, rng.normal(size=(P, n, 3)))
    L1 = np.concatenate([a1, b1], axis=-1)
    L2 = np.concatenate([a2, b2], axis=-1)
    return minimal.constraint_coefficients(L1, L2)[..., :d, :]


def test_rotation_derivatives_are_the_generators_times_R():
    """``vec([e_l]x R)`` by copied rows equals the products with the generators (exactly:
    each entry is one entry of R, negated or not) and the derivative of exp([w]x) R."""
    rng = np.random.default_rng(5)
    R = random_rotations(rng, 7)
    fast = minimal._rotation_derivatives(R)
    generators = minimal.skew(np.eye(3))          # [e_l]x, l = 0, 1, 2
    plain = (generators[None] @ R[:, None]).reshape(-1, 3, 9)
    np.testing.assert_array_equal(fast, plain)
    h = 1e-6
    for l in range(3):
        w = np.zeros(3)
        w[l] = h
        numeric = ((rotations.exp(w) @ R - rotations.exp(-w) @ R) / (2 * h)).reshape(-1, 9)
        # Central difference: error O(h^2) ~ 1e-12, rounding ~ 1e-16 / h = 1e-10.
        np.testing.assert_allclose(fast[:, l], numeric, atol=1e-9)


@pytest.mark.parametrize("d", [4, 3])
def test_direct_normal_equations_equal_the_plain_products(d):
    """The one-product normal equations ([J e]^T [J e]) against J^T J and J^T e formed
    column by column from their definitions, and against the quadratic forms' model."""
    rng = np.random.default_rng(6 + d)
    P, n = 9, 8
    C = random_problems(rng, P, n, d)                      # (P, n, d, 9)
    R = random_rotations(rng, P)
    y = rng.normal(size=(P, d))
    if d == 3:
        y /= np.linalg.norm(y, axis=-1, keepdims=True)
    basis = np.broadcast_to(np.eye(4)[:, :3], (P, 4, 3)) if d == 4 else minimal.tangent_basis(y)
    dr = minimal._rotation_derivatives(R)
    model = minimal._DirectModel(np.ascontiguousarray(C.reshape(P, n * d, 9)), d)
    H, grad = model.normal_equations(R, y, dr, basis)
    # The plain Jacobian: e_i = y . C_i r; d e_i / d w_l = y . C_i dr_l; d e_i / d y_q =
    # (C_i r) . basis_q.
    r = R.reshape(P, 9)
    w = np.einsum("pndk,pk->pnd", C, r)
    e = np.einsum("pnd,pd->pn", w, y)
    J = np.concatenate([np.einsum("pd,pndk,plk->pnl", y, C, dr),
                        np.einsum("pnd,pdq->pnq", w, basis)], axis=-1)
    H_plain = np.einsum("pni,pnj->pij", J, J)
    grad_plain = np.einsum("pni,pn->pi", J, e)
    # Sums of 8 products of O(1) terms: rounding ~ 1e-15 of the largest entry.
    np.testing.assert_allclose(H, H_plain, rtol=0, atol=1e-12 * np.abs(H_plain).max())
    np.testing.assert_allclose(grad, grad_plain, rtol=0, atol=1e-12 * np.abs(grad_plain).max())
    forms = minimal._FormModel(minimal.quadratic_forms(C.reshape(P, n, d, 9), d))
    H_f, grad_f = forms.normal_equations(R, y, dr, basis)
    np.testing.assert_allclose(H, H_f, rtol=0, atol=1e-10 * np.abs(H_f).max())
    np.testing.assert_allclose(grad, grad_f, rtol=0, atol=1e-10 * np.abs(grad_f).max())


def test_problems_finishing_early_keep_their_answers():
    """Problems that converge at different iterations (the model is gathered again only when
    some finish) give what each gives alone: exact samples converge fast, noisy ones late."""
    rng = np.random.default_rng(8)
    S, n = 6, 8
    R_true = random_rotations(rng, 1)[0]
    t_true = np.array([0.3, -0.2, 0.5])
    o1 = rng.normal(size=(S, n, 3))
    X = o1 + rng.uniform(2, 5, size=(S, n, 1)) * rng.normal(size=(S, n, 3))
    o2 = rng.normal(size=(S, n, 3))
    a1 = X - o1
    a2 = X @ R_true.T + t_true - o2
    a2[1::2] += 0.05 * rng.normal(size=a2[1::2].shape)      # odd samples: noisy
    a1 /= np.linalg.norm(a1, axis=-1, keepdims=True)
    a2 /= np.linalg.norm(a2, axis=-1, keepdims=True)
    L1 = np.concatenate([a1, np.cross(a1, o1)], axis=-1)
    L2 = np.concatenate([a2, np.cross(a2, o2)], axis=-1)
    starts = np.stack([R_true @ rotations.exp(0.1 * rng.normal(size=3)) for _ in range(3)])
    R_all, t_all, lam_all = minimal.solve(L1, L2, starts, best_only=False)
    for k in range(S):
        R1, t1, lam1 = minimal.solve(L1[k:k + 1], L2[k:k + 1], starts, best_only=False)
        np.testing.assert_allclose(R1[0], R_all[k], atol=1e-12)
        np.testing.assert_allclose(t1[0], t_all[k], atol=1e-10)
        np.testing.assert_allclose(lam1[0], lam_all[k], rtol=1e-8, atol=1e-24)
    # The exact samples reach the true pose from each of the given starts (the last three,
    # after the essential matrix's two and the identity), about 0.1 rad per axis away.
    assert np.abs(R_all[0::2, -3:] - R_true).max() < 1e-8


def test_tables_are_the_outer_products():
    """The tables written in place into one stacked array equal their definitions (the same
    single products and one sum: bit for bit), and the stack holds them column by column."""
    corr = simulate("non_central", n=50, seed=9, noise_deg=0.1, outliers=0.2).corr
    pairs = raypairs.RayPairs.from_correspondences(corr)
    T = pairs.tables()

    def outer(u, v):
        return (u[:, :, None] * v[:, None, :]).reshape(len(u), 9)
    g = (minimal.skew(pairs.a2)[:, :, :, None] * pairs.a1[:, None, None, :]).reshape(-1, 3, 9)
    np.testing.assert_array_equal(T["g"], g)
    np.testing.assert_array_equal(T["h"], outer(pairs.a2, pairs.b1) + outer(pairs.b2, pairs.a1))
    np.testing.assert_array_equal(T["cos"], outer(pairs.a2, pairs.a1))
    np.testing.assert_array_equal(T["po2"], outer(pairs.o2, pairs.a1))
    np.testing.assert_array_equal(T["o1a2"], outer(pairs.a2, pairs.o1))
    stack = T["stack"].reshape(9, 7, len(pairs))
    np.testing.assert_array_equal(stack[:, :3], g.transpose(2, 1, 0))
    np.testing.assert_array_equal(stack[:, 6], outer(pairs.a2, pairs.o1).T)


def test_scores_in_chunks_equal_one_chunk(monkeypatch):
    """MSAC scores and counts of many hypotheses in chunks of a few hypotheses equal those of
    one chunk (each hypothesis' row sum is the same sum of the same terms)."""
    corr = simulate("non_central", n=120, seed=10, noise_deg=0.1, outliers=0.3).corr
    pairs = raypairs.RayPairs.from_correspondences(corr)
    rng = np.random.default_rng(11)
    H = 37
    R = rotations.exp(0.02 * rng.normal(size=(H, 3))) @ corr.truth.R_2_1
    t = corr.truth.t_2_1 + 0.02 * rng.normal(size=(H, 3))
    scorer = robust.loop._Scorer(pairs, "angular", np.radians(0.35), True)
    monkeypatch.setattr(robust.loop, "_CHUNK", 10 ** 9)
    whole = scorer.scores(R, t)
    monkeypatch.setattr(robust.loop, "_CHUNK", 5 * len(pairs))   # chunks of 5 hypotheses
    chunked = scorer.scores(R, t)
    np.testing.assert_allclose(chunked[0], whole[0], rtol=1e-13)
    np.testing.assert_array_equal(chunked[1], whole[1])
    # Hypotheses good and poor (70 % inliers at best): the counts are not all alike.
    assert whole[1].max() > 0.6 * len(pairs) > whole[1].min()
