"""The ray layer (gencam_cli/raypairs.py) and the solver shape it feeds (minimal.py): paired
unit lines, the one angular residual, the one cheirality test, the generalized eigensolver as
``solve(sample) -> Candidates`` and the one essential-matrix decomposition."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gencam_cli import minimal, plucker, raypairs, refine, residuals, simulate
from gencam_cli.rays import CorrespondenceSet, Pose, RaySet


def pairs_of(kind="non_central", n=60, seed=3, **kw):
    sim = simulate.simulate(kind, n=n, seed=seed, **kw)
    return sim.corr, raypairs.RayPairs.from_correspondences(sim.corr)


class TestRayPairs:
    def test_unit_lines_and_observation_points(self):
        corr, pairs = pairs_of()
        assert len(pairs) == len(corr)
        np.testing.assert_allclose(np.linalg.norm(pairs.a1, axis=1), 1.0, rtol=1e-12)
        np.testing.assert_allclose(np.einsum("ij,ij->i", pairs.a2, pairs.b2), 0.0, atol=1e-9)
        assert pairs.o1 is corr.view1.origins and pairs.q1 is None and pairs.q2 is None

    def test_derived_points_carry_their_viewpoint_distances(self):
        corr, _ = pairs_of()
        lines = CorrespondenceSet(RaySet.from_plucker(corr.view1.plucker),
                                  RaySet.from_plucker(corr.view2.plucker), corr.truth)
        pairs = raypairs.RayPairs.from_correspondences(lines)
        assert pairs.q1.shape == (len(corr),) and np.all(pairs.q1 >= 0)

    def test_subset_keeps_rows(self):
        _, pairs = pairs_of()
        sub = pairs.subset(np.arange(5, 15))
        np.testing.assert_array_equal(sub.a1, pairs.a1[5:15])

    def test_one_set_shares_its_arrays_not_its_caches(self):
        """A second RayPairs of the same set reuses the normalised arrays (memory) but is a
        new object: tables built on the first do not change how the second evaluates."""
        corr, first = pairs_of()
        first.tables()
        second = raypairs.RayPairs.from_correspondences(corr)
        assert second is not first and second.a1 is first.a1 and second.b2 is first.b2
        assert "_tables" not in second.__dict__
        other = raypairs.RayPairs.from_correspondences(corr.subset(np.arange(10)))
        np.testing.assert_array_equal(other.a1, first.a1[:10])

    def test_central_views_in_canonical_frames(self):
        _, pairs = pairs_of("central", canonical=True)
        assert pairs.central()
        _, pairs = pairs_of("non_central")
        assert not pairs.central()


class TestAngularResidual:
    def test_zero_at_the_truth_and_in_front(self):
        corr, pairs = pairs_of()
        r, parts = raypairs.ray_residuals(pairs, corr.truth.R_2_1, corr.truth.t_2_1,
                                          with_parts=True)
        assert r.shape == (len(corr),)
        assert np.max(np.abs(r)) < 1e-9
        assert raypairs.in_front(parts, pairs).all()

    def test_batched_over_poses_equals_one_by_one(self):
        corr, pairs = pairs_of()
        rng = np.random.default_rng(0)
        R = np.stack([Rotation.from_rotvec(rng.normal(scale=0.05, size=3)).as_matrix()
                      @ corr.truth.R_2_1 for _ in range(4)])
        t = corr.truth.t_2_1 + rng.normal(scale=0.1, size=(4, 3))
        batch = raypairs.ray_residuals(pairs, R, t)
        assert batch.shape == (4, len(corr))
        for k in range(4):
            one = raypairs.ray_residuals(raypairs.RayPairs.from_correspondences(corr), R[k],
                                         t[k])
            np.testing.assert_allclose(batch[k], one, rtol=1e-9, atol=1e-13)

    def test_is_checks_angle_times_sqrt2(self):
        corr, pairs = pairs_of(noise_deg=0.2, outliers=0.2)
        pose = Pose(corr.truth.R_2_1, corr.truth.t_2_1 + 0.05)
        r = raypairs.ray_residuals(pairs, pose.R_2_1, pose.t_2_1)
        res = residuals.residuals(corr, pose)
        np.testing.assert_allclose(res.angle_deg, np.degrees(np.abs(r) / np.sqrt(2.0)),
                                   rtol=1e-9, atol=1e-12)

    @pytest.mark.parametrize("angle", [1e-3, 1e-6])
    @pytest.mark.parametrize("batched", [False, True])
    def test_nearly_parallel_rays_keep_their_distance(self, angle, batched):
        """The sine comes from the cross product: at an angle of 1e-6 rad, sqrt(1 - cos^2)
        would leave only ~4 digits of the ray-ray distance."""
        rng = np.random.default_rng(5)
        n, d = 50, 0.3
        a1 = rng.normal(size=(n, 3))
        a1 /= np.linalg.norm(a1, axis=1, keepdims=True)
        u = np.cross(a1, rng.normal(size=(n, 3)))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        w = np.cross(a1, u)
        o1 = rng.normal(size=(n, 3))
        # Ray 2: ray 1 tilted by `angle` about u, moved by d along u (their common normal).
        a2 = np.cos(angle) * a1 + np.sin(angle) * w
        o2 = o1 + d * u
        corr = CorrespondenceSet(RaySet.from_origins(o1, a1), RaySet.from_origins(o2, a2))
        pairs = raypairs.RayPairs.from_correspondences(corr)
        if batched:
            pairs.tables()
        r = raypairs.ray_residuals(pairs, np.eye(3), np.zeros(3), "distance")
        np.testing.assert_allclose(np.abs(r), d, rtol=1e-9)

    @pytest.mark.parametrize("kind", ["angular", "distance"])
    def test_columns_layout_equals_row_products(self, kind):
        """The one-pose terms (columns layout) against the same residual from the bilinear
        tables (row products, another summation order): equal to rounding."""
        corr, pairs = pairs_of(n=200, noise_deg=0.5)
        R = Rotation.from_rotvec([0.02, -0.01, 0.03]).as_matrix() @ corr.truth.R_2_1
        t = corr.truth.t_2_1 + 0.05
        one = raypairs.ray_residuals(pairs, R, t, kind)
        tabled = raypairs.RayPairs.from_correspondences(corr)
        tabled.tables()
        np.testing.assert_allclose(one, raypairs.ray_residuals(tabled, R, t, kind),
                                   rtol=1e-10, atol=1e-13 * np.abs(one).max())

    @pytest.mark.parametrize("batched", [False, True])
    def test_point_at_infinity_only_where_it_is_better(self, batched):
        """The arctangent is taken only on rows that can be at infinity: the verdict and the
        residual are those of comparing every row with ``arctan2(sine, |cos|) / sqrt(2)``."""
        corr, pairs = pairs_of(n=2000, outliers=0.5, noise_deg=1.0)
        R, t = corr.truth.R_2_1, corr.truth.t_2_1
        if batched:
            R, t = np.stack([R, R.T]), np.stack([t, -t])
        r, parts = raypairs.ray_residuals(pairs, R, t, with_parts=True)
        plain = parts["numerator"] * parts["weight"]
        r_inf = np.arctan2(parts["sine"], np.abs(parts["cosine"])) / np.sqrt(2.0)
        want = (np.abs(plain) > r_inf) | (parts["sine"] <= raypairs._MIN_SINE)
        assert 0 < want.mean() < 1
        np.testing.assert_array_equal(parts["at_infinity"], want)
        # Elementwise on a subset or on all rows: numpy's vector and scalar loops may round the
        # arctangent differently in the last bit.
        np.testing.assert_allclose(r, np.where(want, r_inf, plain), rtol=1e-14, atol=0.0)

    def test_unknown_kind_is_a_value_error(self):
        corr, pairs = pairs_of()
        with pytest.raises(ValueError, match="Expected `kind`"):
            raypairs.ray_residuals(pairs, corr.truth.R_2_1, corr.truth.t_2_1, "algebraic")


class TestCheirality:
    def test_depth_test_is_strict_with_slack(self):
        d = np.array([-1.0, 0.0, 1e-7, 2e-6, 1.0])
        np.testing.assert_array_equal(raypairs.in_front_depths(d, d, 1e-6),
                                      [False, False, False, True, True])
        # A derived point votes only on points behind it by more than its slack.
        np.testing.assert_array_equal(raypairs.in_front_depths(d, np.ones(5), 1e-6, 2.0),
                                      [True, True, True, True, True])

    def test_mirrored_translation_puts_points_behind(self):
        """The wrong sign of t of two central views meets every pair behind both cameras."""
        corr, pairs = pairs_of("central", canonical=True)
        R, t = corr.truth.R_2_1, corr.truth.t_2_1
        shares = raypairs.front_share(pairs, np.stack([R, R]), np.stack([t, -t]))
        assert shares[0] == 1.0 and shares[1] == 0.0


class TestGeneralizedEigensolver:
    def test_solve_returns_the_truth_among_its_candidates(self):
        corr, pairs = pairs_of(n=40)
        solver = minimal.GeneralizedEigensolver(pairs)
        assert solver.sample_size == minimal.SAMPLE_SIZE
        sample = np.arange(8)[None]
        found = solver.solve(sample, R_hint=corr.truth.R_2_1)
        assert found.R_2_1.shape[:2] == found.eigenvalue.shape and found.R_2_1.shape[0] == 1
        best = min(found.as_list(), key=lambda c: np.linalg.norm(c.pose.R_2_1
                                                                  - corr.truth.R_2_1))
        np.testing.assert_allclose(best.pose.R_2_1, corr.truth.R_2_1, atol=1e-8)
        np.testing.assert_allclose(best.pose.t_2_1, corr.truth.t_2_1, atol=1e-7)
        assert abs(best.eigenvalue) < 1e-12

    def test_central_candidates_come_in_fours_and_cheirality_picks_outside(self):
        corr, pairs = pairs_of("central", canonical=True, n=30)
        found = minimal.GeneralizedEigensolver(pairs).solve(np.arange(8)[None])
        R, t, _ = found.flat()
        assert len(R) % 4 == 0
        front = raypairs.front_share(pairs, R, t)
        k = int(np.argmax(front))
        np.testing.assert_allclose(R[k], corr.truth.R_2_1, atol=1e-8)
        np.testing.assert_allclose(t[k], corr.truth.t_2_1 / np.linalg.norm(corr.truth.t_2_1),
                                   atol=1e-8)


def test_essential_decomposition_recovers_the_pose():
    rng = np.random.default_rng(2)
    R = Rotation.from_rotvec(rng.normal(scale=0.4, size=3)).as_matrix()
    t = rng.normal(size=3)
    t /= np.linalg.norm(t)
    E = plucker.skew(t) @ R      # [t]x R
    R_a, R_b, t_dir, s = minimal.essential_decomposition(E)
    assert min(np.abs(R_a - R).max(), np.abs(R_b - R).max()) < 1e-9
    assert min(np.abs(t_dir - t).max(), np.abs(t_dir + t).max()) < 1e-9
    np.testing.assert_allclose(s, [1.0, 1.0, 0.0], atol=1e-9)
    batched = minimal.essential_decomposition(np.stack([E, 2.0 * E]))
    assert batched[0].shape == (2, 3, 3) and batched[2].shape == (2, 3)


class TestBlocks:
    """Evaluating block by block (bounded temporaries on large inputs) gives the numbers of
    one evaluation over the whole selection."""

    def test_residuals_and_depths_in_blocks_equal_one_evaluation(self, monkeypatch):
        corr, pairs = pairs_of(n=200, noise_deg=0.1, outliers=0.3)
        R, t = corr.truth.R_2_1, corr.truth.t_2_1 + 0.02
        r, parts = raypairs.ray_residuals(pairs, R, t, with_parts=True)
        monkeypatch.setattr(raypairs, "BLOCK_ROWS", 7)
        rb, rho = raypairs.residuals_and_depths(raypairs.RayPairs.from_correspondences(corr),
                                                R, t)
        # The same per-row arithmetic (the blocks keep the whole set's size): rounding only.
        np.testing.assert_allclose(rb, r, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(rho, parts["rho"], rtol=1e-12, atol=1e-15)
        rd, none = raypairs.residuals_and_depths(pairs, R, t, "distance")
        np.testing.assert_allclose(rd, raypairs.ray_residuals(pairs, R, t, "distance"),
                                   rtol=1e-12, atol=1e-15)
        assert none is None

    def test_blocks_of_a_selection_keep_its_size(self):
        corr, pairs = pairs_of(n=100)
        idx = np.flatnonzero(np.arange(100) % 3 == 0)
        whole = pairs.subset(idx)
        got = list(pairs.blocks(idx, rows=8))
        assert [len(b) for _, b in got] == [8] * 4 + [2]
        assert all(b.size() == whole.size() for _, b in got)
        J = np.concatenate([refine.residual_jacobian(b, corr.truth.R_2_1, corr.truth.t_2_1)[1]
                            for _, b in got])
        np.testing.assert_allclose(
            J, refine.residual_jacobian(whole, corr.truth.R_2_1, corr.truth.t_2_1)[1],
            rtol=1e-12, atol=1e-12)


def test_size_is_the_rms_distance_of_the_origins():
    """RayPairs.size: the RMS distance of both views' origins from their frames' origins
    (sums of squares, no copy of the rows), 1 when every origin is at its frame's origin."""
    rng = np.random.default_rng(5)
    o1, o2 = rng.normal(size=(300, 3)), 3.0 * rng.normal(size=(200, 3))
    rms = np.sqrt(np.mean(np.sum(np.concatenate([o1, o2]) ** 2, axis=1)))
    assert raypairs._size_of(o1, o2) == pytest.approx(rms, rel=1e-13)
    assert raypairs._size_of(np.zeros((4, 3)), np.zeros((4, 3))) == 1.0
    sim = simulate.simulate("non_central", n=50, seed=2)
    pairs = raypairs.RayPairs.from_correspondences(sim.corr)
    expected = np.sqrt(np.mean(np.sum(np.concatenate([sim.corr.view1.origins,
                                                       sim.corr.view2.origins]) ** 2, axis=1)))
    assert pairs.size() == pytest.approx(expected, rel=1e-13)
