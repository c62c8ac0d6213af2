"""Nonlinear refinement, its covariance and determinacy evidence (gencam_cli/refine.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gencam_cli import classes
from gencam_cli import estimate as est
from gencam_cli import raypairs
from gencam_cli import refine as rf
from gencam_cli import residuals as rs
from gencam_cli import robust
from gencam_cli.errors import InputError
from gencam_cli.rays import CorrespondenceSet, Pose
from gencam_cli.simulate import simulate

#: Classes whose angular error is well posed (finite centre, axis or slits, or a rig).
ANGULAR_CLASSES = ("central", "axial", "axial_infinite", "x_slit", "x_slit_infinite",
                   "non_central")


def rotation_error_deg(R, R_true):
    return float(np.degrees(Rotation.from_matrix(R @ R_true.T).magnitude()))


def perturbed(pose: Pose, rng, angle=0.01, shift=0.01) -> Pose:
    dR = Rotation.from_rotvec(rng.normal(size=3) * angle).as_matrix()
    return Pose(dR @ pose.R_2_1, pose.t_2_1 + rng.normal(size=3) * shift)


def canonical_sim(name, **kw):
    sim = simulate(name, canonical=True, **kw)
    return sim, sim.corr


class TestResiduals:
    @given(seed=st.integers(0, 2**31 - 1))
    @settings(max_examples=20, deadline=None)
    def test_distance_matches_residuals_module(self, seed):
        """|delta| is residuals.py's ray-ray distance for any pose."""
        sim = simulate("non_central", n=40, seed=seed % 1000, noise_deg=0.2)
        rng = np.random.default_rng(seed)
        pose = perturbed(sim.truth, rng, 0.05, 0.1)
        mine = np.abs(raypairs.ray_residuals(raypairs.RayPairs.from_correspondences(sim.corr),
                                       pose.R_2_1, pose.t_2_1, "distance"))
        theirs = rs.residuals(sim.corr, pose).distance
        np.testing.assert_allclose(mine, theirs, rtol=1e-9, atol=1e-12)

    def test_batched_equals_one_by_one(self):
        sim = simulate("axial", n=30, seed=1, noise_deg=0.1)
        rays = raypairs.RayPairs.from_correspondences(sim.corr)
        rng = np.random.default_rng(2)
        poses = [perturbed(sim.truth, rng, 0.1, 0.1) for _ in range(5)]
        R = np.stack([p.R_2_1 for p in poses])
        t = np.stack([p.t_2_1 for p in poses])
        batched = raypairs.ray_residuals(rays, R, t)
        for k, p in enumerate(poses):
            np.testing.assert_allclose(batched[k], raypairs.ray_residuals(rays, p.R_2_1, p.t_2_1),
                                       rtol=1e-12, atol=1e-15)

    @pytest.mark.parametrize("kind", ["angular", "distance"])
    @pytest.mark.parametrize("name", ["x_slit", "non_central", "central"])
    def test_jacobian_matches_finite_differences(self, kind, name):
        """Away from the truth (noisy rays, a perturbed pose), weights included."""
        sim = simulate(name, n=25, seed=4, noise_deg=0.5)
        rays = raypairs.RayPairs.from_correspondences(sim.corr)
        pose = perturbed(sim.truth, np.random.default_rng(5), 0.02, 0.05)
        R, t = pose.R_2_1, pose.t_2_1
        _, J = rf.residual_jacobian(rays, R, t, kind)
        h = 1e-6
        fd = np.empty_like(J)
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            Rp = Rotation.from_rotvec(e[:3]).as_matrix() @ R
            Rm = Rotation.from_rotvec(-e[:3]).as_matrix() @ R
            fd[:, k] = (raypairs.ray_residuals(rays, Rp, t + e[3:], kind)
                        - raypairs.ray_residuals(rays, Rm, t - e[3:], kind)) / (2 * h)
        np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-8)


    @pytest.mark.parametrize("swap", [False, True])
    @pytest.mark.parametrize("kind", ["angular", "distance"])
    def test_jacobian_of_outliers_matches_finite_differences(self, kind, swap):
        """Wrong matches give rows met at infinity and behind an origin (the clamped branches
        of the columns-layout coefficients; ``swap`` exchanges the views, so that view 1's
        depths are the negative ones): every row where the residual is smooth across the
        difference step (one-sided differences agree) matches them."""
        sim = simulate("non_central", n=400, seed=6, noise_deg=0.5, outliers=0.5)
        R, t = sim.truth.R_2_1, sim.truth.t_2_1
        corr = sim.corr
        if swap:
            corr, R, t = CorrespondenceSet(corr.view2, corr.view1), R.T, -R.T @ t
        rays = raypairs.RayPairs.from_correspondences(corr)
        r0, J = rf.residual_jacobian(rays, R, t, kind)
        _, parts = raypairs.ray_residuals(rays, R, t, kind, with_parts=True)
        h = 1e-7
        smooth = np.ones(len(r0), dtype=bool)
        fd = np.empty_like(J)
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            rp = raypairs.ray_residuals(rays, Rotation.from_rotvec(e[:3]).as_matrix() @ R,
                                        t + e[3:], kind)
            rm = raypairs.ray_residuals(rays, Rotation.from_rotvec(-e[:3]).as_matrix() @ R,
                                        t - e[3:], kind)
            fd[:, k] = (rp - rm) / (2 * h)
            smooth &= np.abs((rp - r0) - (r0 - rm)) <= 1e-4 * h * (1.0 + np.abs(fd[:, k]))
        if kind == "angular":
            behind = parts["lambda2" if not swap else "lambda1"] < 0
            assert np.any(parts["at_infinity"] & smooth)
            assert np.any(behind & ~parts["at_infinity"] & smooth)
        assert smooth.mean() > 0.9
        np.testing.assert_allclose(J[smooth], fd[smooth], rtol=1e-5, atol=1e-7)


class TestRefine:
    @pytest.mark.parametrize("name", ANGULAR_CLASSES)
    def test_noise_free_stays_at_truth(self, name):
        sim, corr = canonical_sim(name, n=120, seed=11)
        truth = corr.truth
        start = perturbed(truth, np.random.default_rng(0))
        if name == "central":  # the scale is undetermined: t on the sphere of |t_true|
            start = Pose(start.R_2_1, start.t_2_1 * np.linalg.norm(truth.t_2_1)
                         / np.linalg.norm(start.t_2_1))
        ref = rf.refine(corr, start)
        assert rotation_error_deg(ref.pose.R_2_1, truth.R_2_1) < 1e-9
        np.testing.assert_allclose(ref.pose.t_2_1, truth.t_2_1, atol=1e-9)
        assert ref.cost_after < 1e-20 < ref.cost_before
        assert ref.null_space_dim == 0
        assert ref.determined == {"rotation": True, "translation": True,
                                  "scale": name != "central"}

    @pytest.mark.parametrize("name", ANGULAR_CLASSES)
    def test_noisy_improves_on_linear_and_reaches_the_optimum(self, name):
        """From the linear estimate, refinement lowers the cost and lands where refining
        from the truth lands (the maximum-likelihood-like optimum)."""
        sim, corr = canonical_sim(name, n=300, seed=12, noise_deg=0.1)
        fit1, fit2 = classes.fit_class(corr.view1, name), classes.fit_class(
            corr.view2, name)
        lin = est.estimate_linear(corr, fit1, fit2)
        start = lin.pose
        if not (lin.determined["rotation"] and lin.determined["translation"]):
            # The linear estimator judged this system rank-deficient (it can, on noisy
            # data): start 1 degree off the truth instead, on the estimate's sphere.
            start = perturbed(corr.truth, np.random.default_rng(4), np.radians(0.6), 0.02)
            if name == "central":
                start = Pose(start.R_2_1, start.t_2_1 / np.linalg.norm(start.t_2_1))
        ref = rf.refine(corr, start)
        at_truth_start = corr.truth
        if name == "central":
            at_truth_start = Pose(corr.truth.R_2_1, corr.truth.t_2_1 * np.linalg.norm(
                start.t_2_1) / np.linalg.norm(corr.truth.t_2_1))
        best = rf.refine(corr, at_truth_start)
        assert ref.cost_after < ref.cost_before
        assert ref.cost_after <= best.cost_after * (1 + 1e-9)
        assert rotation_error_deg(ref.pose.R_2_1, best.pose.R_2_1) < 1e-6
        np.testing.assert_allclose(ref.pose.t_2_1, best.pose.t_2_1, atol=1e-6)
        assert rotation_error_deg(ref.pose.R_2_1, corr.truth.R_2_1) < 0.2

    def test_undetermined_scale_keeps_t_length(self):
        sim, corr = canonical_sim("central", n=200, seed=13, noise_deg=0.1)
        start = perturbed(corr.truth, np.random.default_rng(1), 0.01, 0.05)
        start = Pose(start.R_2_1, 2.5 * start.t_2_1 / np.linalg.norm(start.t_2_1))
        ref = rf.refine(corr, start)
        assert ref.scale_fixed
        assert abs(np.linalg.norm(ref.pose.t_2_1) - 2.5) < 1e-12
        assert ref.determined["scale"] is False
        assert ref.determined["rotation"] and ref.determined["translation"]
        # No variance along t itself: its length is fixed.
        u = ref.pose.t_2_1 / np.linalg.norm(ref.pose.t_2_1)
        assert abs(u @ ref.covariance[3:, 3:] @ u) < 1e-20

    def test_central_infinite_reports_its_null_space(self):
        """Two orthographic views fix neither the rotation fully nor t along the rays: the
        refinement says so with the Jacobian's null space instead of claiming a pose."""
        sim, corr = canonical_sim("central_infinite", n=100, seed=14)
        ref = rf.refine(corr, corr.truth, residual="distance")
        assert ref.cost_after < 1e-20
        assert ref.null_space_dim >= 1
        assert ref.singular_values[-1] < rf.NULL_TOL * ref.singular_values[0]
        assert not ref.determined["translation"]

    @pytest.mark.parametrize("k", [1e3, 1e-30, 1e15])
    def test_units_scale_t_and_its_deviation_only(self, k):
        """Metres -> millimetres (or units 1e-30 or 1e15 times the file's) multiplies t and
        std(t) by k, leaves the rotation. At 1e-30 and 1e15 the Jacobian's t columns are
        1e30 times its rotation columns' (or 1e-15 times): the step was once solved in
        unscaled unknowns, whose least squares cut the small columns off, and stopped at a
        higher cost."""
        sim = simulate("non_central", n=150, seed=15, noise_deg=0.1)
        corr = sim.corr
        mm = CorrespondenceSet(
            type(corr.view1).from_origins(corr.view1.origins * k, corr.view1.directions),
            type(corr.view2).from_origins(corr.view2.origins * k, corr.view2.directions))
        start = sim.truth
        a = rf.refine(corr, start)
        b = rf.refine(mm, Pose(start.R_2_1, start.t_2_1 * k))
        assert rotation_error_deg(a.pose.R_2_1, b.pose.R_2_1) < 1e-8
        np.testing.assert_allclose(b.pose.t_2_1, k * a.pose.t_2_1, rtol=1e-7)
        np.testing.assert_allclose(b.cost_after, a.cost_after, rtol=1e-9)
        np.testing.assert_allclose(b.std_t, k * a.std_t, rtol=1e-5)
        np.testing.assert_allclose(b.std_rotation_deg, a.std_rotation_deg, rtol=1e-5)

    def test_covariance_predicts_the_spread(self):
        """Over seeded noise draws, the spread of the refined rotation matches the
        predicted standard deviation (first-order, i.i.d. angular noise)."""
        errors, predicted = [], []
        for seed in range(40):
            sim = simulate("non_central", n=80, seed=100 + seed, noise_deg=0.2)
            ref = rf.refine(sim.corr, sim.truth)
            errors.append(Rotation.from_matrix(
                ref.pose.R_2_1 @ sim.truth.R_2_1.T).as_rotvec())
            predicted.append(np.radians(ref.std_rotation_deg))
        ratio = np.std(errors, axis=0) / np.mean(predicted, axis=0)
        assert np.all((ratio > 0.6) & (ratio < 1.5)), ratio

    def test_robust_loss_resists_an_outlier(self):
        sim = simulate("axial", n=200, seed=16, noise_deg=0.05, outliers=0.05)
        plain = rf.refine(sim.corr, sim.truth)
        robust_ = rf.refine(sim.corr, sim.truth, loss="soft_l1", f_scale=np.radians(0.1))
        clean = rf.refine(sim.corr.subset(sim.inlier), sim.truth)
        err_plain = rotation_error_deg(plain.pose.R_2_1, clean.pose.R_2_1)
        err_robust = rotation_error_deg(robust_.pose.R_2_1, clean.pose.R_2_1)
        assert err_robust < 0.5 * err_plain

    def test_frame_change_moves_the_pose(self):
        """Refining in rigidly moved view frames gives the correspondingly moved pose."""
        sim = simulate("x_slit", n=150, seed=17, noise_deg=0.1)
        corr = sim.corr
        rng = np.random.default_rng(3)
        A, a = Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)
        B, b = Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)
        moved = CorrespondenceSet(corr.view1.transformed(A, a), corr.view2.transformed(B, b))
        ref = rf.refine(corr, sim.truth)
        R, t = ref.pose.R_2_1, ref.pose.t_2_1
        # X_2' = B X_2 + b, X_1 = A^T (X_1' - a): R' = B R A^T, t' = B (t - R A^T a) + b
        start = Pose(B @ sim.truth.R_2_1 @ A.T,
                     B @ (sim.truth.t_2_1 - sim.truth.R_2_1 @ A.T @ a) + b)
        ref2 = rf.refine(moved, start)
        assert rotation_error_deg(ref2.pose.R_2_1, B @ R @ A.T) < 1e-8
        np.testing.assert_allclose(ref2.pose.t_2_1, B @ (t - R @ A.T @ a) + b, atol=1e-8)
        assert abs(ref2.cost_after - ref.cost_after) < 1e-9 * ref.cost_after

    def test_empty_input_is_an_input_error(self):
        sim = simulate("axial", n=10, seed=1)
        with pytest.raises(InputError, match="no correspondences"):
            rf.refine(sim.corr.subset(np.zeros(10, bool)), sim.truth)

    def test_zero_t_on_the_sphere_is_an_input_error(self):
        sim, corr = canonical_sim("central", n=20, seed=1)
        with pytest.raises(InputError, match="starting t is zero"):
            rf.refine(corr, Pose(corr.truth.R_2_1, np.zeros(3)))


def test_to_canonical_round_trip():
    sim = simulate("axial", n=50, seed=18)
    fit1 = classes.fit_class(sim.corr.view1, "axial")
    fit2 = classes.fit_class(sim.corr.view2, "axial")
    c = robust.to_canonical(sim.corr, fit1, fit2)
    back = robust.view_pose(c.truth.R_2_1, c.truth.t_2_1, fit1, fit2)
    np.testing.assert_allclose(back.R_2_1, sim.truth.R_2_1, atol=1e-12)
    np.testing.assert_allclose(back.t_2_1, sim.truth.t_2_1, atol=1e-12)
    assert rs.residuals(c, c.truth).distance.max() < 1e-9


class TestChunkedOptimizer:
    """The chunked Levenberg-Marquardt (lm.py) reaches least_squares' optimum."""

    @staticmethod
    def reference(rays, pose, kind, rho, f_scale):
        """scipy's least_squares on the same robustified residuals, from the same start, in
        the same local coordinates (R = exp([w]x) R0, t = t0 + tau)."""
        from scipy.optimize import least_squares

        R0, t0 = pose.R_2_1, pose.t_2_1

        def fun(x):
            R = Rotation.from_rotvec(x[:3]).as_matrix() @ R0
            r = raypairs.ray_residuals(rays, R, t0 + x[3:], kind)
            return rf._robustified(r, None, rho, f_scale)[0]

        sol = least_squares(fun, np.zeros(6), method="lm", x_scale="jac", xtol=1e-14,
                            ftol=1e-14, gtol=1e-14)
        return Pose(Rotation.from_rotvec(sol.x[:3]).as_matrix() @ R0, t0 + sol.x[3:]), sol.cost

    @pytest.mark.parametrize("name,loss", [("non_central", "linear"), ("axial", "soft_l1"),
                                           ("x_slit", "cauchy"), ("non_central", "mixture")])
    def test_same_optimum_as_least_squares(self, name, loss):
        sim = simulate(name, n=200, seed=21, noise_deg=0.1, outliers=0.1)
        rays = raypairs.RayPairs.from_correspondences(sim.corr)
        start = perturbed(sim.truth, np.random.default_rng(6), 0.01, 0.02)
        f_scale = np.radians(0.2)
        rho = (robust.mixture_loss(0.9, np.radians(0.1), np.radians(2.0)) if loss == "mixture"
               else rf._LOSSES[loss])
        ours = rf.refine(rays, start, loss=rho, f_scale=f_scale, fix_scale=False)
        pose, cost = self.reference(rays, start, "angular", rho, f_scale)
        assert ours.status > 0
        assert ours.cost_after <= cost * (1 + 1e-10)
        # The same point to far within the noise: 1e-4 of the pose's standard deviation.
        assert rotation_error_deg(ours.pose.R_2_1, pose.R_2_1) < 1e-4 * min(
            ours.std_rotation_deg)
        assert np.all(np.abs(ours.pose.t_2_1 - pose.t_2_1) < 1e-4 * ours.std_t)

    @pytest.mark.parametrize("name", ["central", "non_central"])
    def test_blocks_do_not_change_the_result(self, name, monkeypatch):
        """Rows folded in blocks of 7 (some smaller than the 6 unknowns) give the result of
        one block: pose, cost, covariance and the singular values of the evidence."""
        sim, corr = canonical_sim(name, n=100, seed=22, noise_deg=0.1)
        start = perturbed(corr.truth, np.random.default_rng(7), 0.01, 0.02)
        if name == "central":
            start = Pose(start.R_2_1, start.t_2_1 / np.linalg.norm(start.t_2_1))
        # A loss with one parameter per row (the mixture's outlier odds) follows the blocks.
        odds = np.random.default_rng(8).uniform(0.5, 2.0, len(corr))
        loss = robust.mixture_loss(0.9, np.radians(0.1), np.radians(1.0), odds)
        one = rf.refine(corr, start, loss=loss, f_scale=np.radians(0.1))
        monkeypatch.setattr(rf, "CHUNK_ROWS", 7)
        many = rf.refine(corr, start, loss=loss, f_scale=np.radians(0.1))
        assert rotation_error_deg(one.pose.R_2_1, many.pose.R_2_1) < 1e-9
        np.testing.assert_allclose(many.pose.t_2_1, one.pose.t_2_1, atol=1e-9)
        np.testing.assert_allclose(many.cost_after, one.cost_after, rtol=1e-9)
        np.testing.assert_allclose(many.covariance, one.covariance, rtol=1e-6,
                                   atol=1e-12 * np.abs(one.covariance).max())
        np.testing.assert_allclose(many.singular_values, one.singular_values, rtol=1e-8)

    def test_exact_invariance_stays_at_rounding_level(self):
        """The QR factor keeps an exact null direction near 1e-15 of the largest singular
        value (normal equations squared would put it near 1e-8, beside NULL_TOL)."""
        sim, corr = canonical_sim("central_infinite", n=5000, seed=14)
        ref = rf.refine(corr, corr.truth, residual="distance")
        assert ref.singular_values[-1] < 1e-12 * ref.singular_values[0]

    def test_max_nfev_bounds_the_passes(self):
        sim = simulate("non_central", n=100, seed=23, noise_deg=0.1)
        start = perturbed(sim.truth, np.random.default_rng(8), 0.01, 0.02)
        ref = rf.refine(sim.corr, start, max_nfev=3)
        assert ref.nfev <= 3
        assert ref.cost_after < ref.cost_before


class TestMixtureRows:
    """The mixture stage's one pass over every row (robust/mixture.py): residuals, depths and
    Jacobian together, and the leverage test reading that Jacobian."""

    def test_rows_jacobian_equals_separate_passes(self, monkeypatch):
        from gencam_cli.robust import mixture

        monkeypatch.setattr(raypairs, "BLOCK_ROWS", 64)     # several blocks
        sim = simulate("non_central", n=300, seed=8, noise_deg=0.2, outliers=0.3)
        rays = raypairs.RayPairs.from_correspondences(sim.corr)
        r, parts, J = mixture._rows_jacobian(rays, sim.truth, "angular")
        r0, parts0 = mixture._rows_residuals(rays, sim.truth, "angular")
        np.testing.assert_allclose(r, r0, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(parts["rho"], parts0["rho"], rtol=1e-12)
        _, J0 = rf.residual_jacobian(rays, sim.truth.R_2_1, sim.truth.t_2_1)
        np.testing.assert_allclose(J, J0, rtol=1e-10, atol=1e-12 * np.abs(J0).max())

    def test_leverages_do_not_depend_on_units(self):
        """The hat diagonal is the same whether t is in metres or millimetres (the
        pseudo-inverse cut on raw columns dropped a direction in millimetres, where the
        information on t is 1e-6 of that in metres: a row holding 75 % of a direction read 16 %
        and the diagonal summed to 5) and sums to the rank."""
        from gencam_cli.robust import mixture

        sim = simulate("non_central", n=40, seed=3, noise_deg=0.1)
        rays = raypairs.RayPairs.from_correspondences(sim.corr)
        _, J = rf.residual_jacobian(rays, sim.truth.R_2_1, sim.truth.t_2_1)
        h = mixture.leverages(J, J)
        for k in (1e-3, 1e-6):
            Jk = J * np.array([1, 1, 1, k, k, k])
            np.testing.assert_allclose(mixture.leverages(Jk, Jk), h, atol=1e-9)
        assert h.sum() == pytest.approx(6.0, rel=1e-9)

    def test_leverage_test_from_the_shared_jacobian(self):
        from gencam_cli.robust import mixture

        sim = simulate("non_central", n=300, seed=9, noise_deg=0.2, outliers=0.3)
        rays = raypairs.RayPairs.from_correspondences(sim.corr)
        r, _, J = mixture._rows_jacobian(rays, sim.truth, "angular")
        mask = np.abs(r) < 0.02
        sigma = float(np.std(r[mask]))
        # A small sigma flags some rows, so that the two paths are compared on a verdict.
        got, _ = mixture._hidden_outliers(rays, sim.truth, mask, "angular", sigma / 3,
                                          jacobian=(r, J))
        want, _ = mixture._hidden_outliers(rays, sim.truth, mask, "angular", sigma / 3)
        assert len(want) > 0
        np.testing.assert_array_equal(got, want)


def test_step_points_to_the_optimum():
    """``Refinement.step``: about 0 at a converged solution; from a perturbed pose of
    noise-free rays, the Gauss-Newton step, which undoes the perturbation but for a second
    order remainder (what the precision of an unrefined pose adds to its covariance)."""
    from gencam_cli import rotations
    from gencam_cli.rays import Pose
    from gencam_cli.simulate import simulate

    sim = simulate("non_central", n=200, seed=3)
    done = rf.refine(sim.corr, sim.truth, max_nfev=50)
    assert np.linalg.norm(done.step) < 1e-9
    left = []
    for size in (0.1, 0.01):
        w, dt = size * np.array([2e-3, -1e-3, 1.5e-3]), size * np.array([1e-3, 0.0, -2e-3])
        off = Pose(rotations.exp(w) @ sim.truth.R_2_1, sim.truth.t_2_1 + dt)
        at_off = rf.refine(sim.corr, off, max_nfev=1)
        np.testing.assert_allclose(at_off.pose.R_2_1, off.R_2_1, atol=1e-12)   # not moved
        R = rotations.exp(at_off.step[:3]) @ off.R_2_1
        t = off.t_2_1 + at_off.step[3:]
        left.append((Rotation.from_matrix(R @ sim.truth.R_2_1.T).magnitude()
                     / np.linalg.norm(w), np.linalg.norm(t - sim.truth.t_2_1)
                     / np.linalg.norm(dt)))
    assert max(left[0]) < 0.1                       # most of the way back
    # The share left shrinks with the perturbation (second order: 10x here, 5x asked).
    assert left[1][0] < 0.2 * left[0][0] and left[1][1] < 0.2 * left[0][1]
