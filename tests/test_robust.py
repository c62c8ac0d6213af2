"""Minimal solver, LO-RANSAC and the nonlinear solve of degenerate rig data
(gencam_cli/minimal.py, gencam_cli/robust/)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gencam_cli import classes, minimal, plucker, raypairs, robust
from gencam_cli import estimate as est
from gencam_cli import refine as rf
from gencam_cli.errors import InputError
from gencam_cli.simulate import simulate

#: 0.5 px at the simulator's 500 px focal length, in degrees.
HALF_PIXEL_DEG = float(np.degrees(0.5 / 500.0))


def rotation_error_deg(R, R_true):
    return float(np.degrees(Rotation.from_matrix(R @ R_true.T).magnitude()))


def canonical(sim):
    """The simulation's correspondences in the canonical frames of their fitted classes."""
    corr = sim.corr
    fit1 = classes.fit_class(corr.view1, sim.camera1.name)
    fit2 = classes.fit_class(corr.view2, sim.camera2.name)
    return robust.to_canonical(corr, fit1, fit2)


def scaled_lines(corr):
    rays = raypairs.RayPairs.from_correspondences(corr)
    size = 1.0 if rays.central() else rays.size()
    return (np.concatenate([rays.a1, rays.b1 / size], axis=1),
            np.concatenate([rays.a2, rays.b2 / size], axis=1), size)


class TestMinimal:
    @given(seed=st.integers(0, 2**31 - 1))
    @settings(max_examples=25, deadline=None)
    def test_coefficients_reproduce_eq5(self, seed):
        """[g; h] . [t; 1] is the reciprocal product of ray 1 moved into view 2 and ray 2."""
        rng = np.random.default_rng(seed)
        L1 = plucker.from_origins(rng.normal(size=(10, 3)), rng.normal(size=(10, 3)))
        L2 = plucker.from_origins(rng.normal(size=(10, 3)), rng.normal(size=(10, 3)))
        R = Rotation.random(random_state=rng).as_matrix()
        t = rng.normal(size=3)
        w = minimal.constraint_coefficients(L1, L2) @ R.ravel()
        expected = plucker.reciprocal(plucker.transform(L1, R, t), L2)
        np.testing.assert_allclose(w @ np.append(t, 1.0), expected, atol=1e-12)

    @pytest.mark.parametrize("name,share", [("non_central", 0.9), ("x_slit", 0.9),
                                            ("axial", 0.3)])
    def test_noise_free_sample_gives_the_pose(self, name, share):
        """From a start 2 degrees off, noise-free 8-ray samples converge to the exact pose
        (at least ``share`` of them: 8 rays of an axial camera determine the pose only
        weakly, and a third of such samples end in a nearby local minimum), and every
        candidate that fits exactly is the truth."""
        corr = canonical(simulate(name, n=200, seed=21))
        L1, L2, size = scaled_lines(corr)
        rng = np.random.default_rng(0)
        idx = robust._draw_samples(rng, len(corr), 32, minimal.SAMPLE_SIZE)
        R_true = corr.truth.R_2_1
        start = Rotation.from_rotvec(np.radians(2.0) * np.array([0.6, -0.8, 0.0])).as_matrix()
        R, t, lam = minimal.solve(L1[idx], L2[idx], (start @ R_true)[None], best_only=False)
        errors = np.array([[rotation_error_deg(Rk, R_true) for Rk in Rs] for Rs in R])
        good = errors < 1e-9
        assert good[:, -1].mean() >= share                # from the given start
        exact = np.abs(lam) < 1e-14                      # eigh rounding on entries ~1
        assert np.all(errors[exact] < 1e-6)              # no spurious exact solution
        np.testing.assert_allclose(t[good] * size, np.broadcast_to(
            corr.truth.t_2_1, (good.sum(), 3)), atol=1e-8)

    def test_central_candidates_hold_the_truth(self):
        corr = canonical(simulate("central", n=100, seed=22))
        L1, L2, _ = scaled_lines(corr)
        assert np.all(L1[:, 3:] == 0) and np.all(L2[:, 3:] == 0)
        idx = robust._draw_samples(np.random.default_rng(1), len(corr), 16, 8)
        R, t, _ = minimal.solve(L1[idx], L2[idx], central=True)
        assert R.shape == (16, 4, 3, 3) and t.shape == (16, 4, 3)
        u = corr.truth.t_2_1 / np.linalg.norm(corr.truth.t_2_1)
        for Rs, ts in zip(R, t):
            err = [rotation_error_deg(Rk, corr.truth.R_2_1) + np.linalg.norm(tk - u)
                   for Rk, tk in zip(Rs, ts)]
            assert min(err) < 1e-7

    def test_batching_does_not_change_answers(self):
        corr = canonical(simulate("non_central", n=100, seed=23, noise_deg=0.1))
        L1, L2, _ = scaled_lines(corr)
        idx = robust._draw_samples(np.random.default_rng(2), len(corr), 6, 8)
        R_all, t_all, _ = minimal.solve(L1[idx], L2[idx])
        for k in range(6):
            R1, t1, _ = minimal.solve(L1[idx[k:k + 1]], L2[idx[k:k + 1]])
            np.testing.assert_allclose(R1[0], R_all[k], atol=1e-12)
            np.testing.assert_allclose(t1[0], t_all[k], atol=1e-10)

    def test_quadratic_forms_and_direct_residuals_agree(self):
        """The 9 x 9 quadratic-form path (many rays) minimises the same cost as the direct
        path (few rays)."""
        corr = canonical(simulate("axial", n=40, seed=24, noise_deg=0.05))
        L1, L2, _ = scaled_lines(corr)
        C = minimal.constraint_coefficients(L1, L2)[None]
        R0 = corr.truth.R_2_1[None, None]
        Ra, la, _ = minimal.minimise_eigenvalue(C, R0)
        Rb, lb, _ = minimal.minimise_eigenvalue(minimal.quadratic_forms(C), R0)
        np.testing.assert_allclose(Ra, Rb, atol=1e-9)
        np.testing.assert_allclose(la, lb, rtol=1e-6)


class TestRansac:
    @pytest.mark.parametrize("name", ["central", "axial", "x_slit", "non_central"])
    def test_outliers_recover_truth_and_mask(self, name):
        """RANSAC minimises the MSAC score (truncated squared residuals): its pose scores
        about as well as the truth, and lies within its threshold of it. The truth scores
        ~p sigma^2 = score p / n above the inliers' optimum (p = 6 parameters), and a pose
        within the expected scatter of the optimum (chi^2 ~ p) as much above it: so at most
        p / n above the truth. Its accuracy beyond that is the final stage's: on the x-slit
        pair three wrong matches within the 0.35 deg threshold draw the MSAC optimum 0.24
        deg from the truth (a 0.08 deg pose of an earlier sampling order scored 0.2 % lower),
        and the mixture stage then removes them (test_robust_classes)."""
        from gencam_cli.robust.loop import DEFAULT_THRESHOLD_DEG, _Scorer

        sim = simulate(name, n=400, seed=31, noise_deg=HALF_PIXEL_DEG, outliers=0.3,
                       canonical=True)
        corr = canonical(sim)
        res = robust.ransac(corr, seed=0)
        scorer = _Scorer(raypairs.RayPairs.from_correspondences(corr), res.residual,
                         np.radians(res.threshold), True)
        _, truth_score = scorer.inliers(corr.truth)
        assert res.score <= truth_score * (1.0 + 6.0 / res.n_inliers)
        assert rotation_error_deg(res.pose.R_2_1, corr.truth.R_2_1) < DEFAULT_THRESHOLD_DEG
        agree = np.mean(res.inliers == sim.inlier)
        assert agree > 0.97
        assert np.mean(res.inliers[~sim.inlier]) < 0.05   # few outliers taken as inliers
        assert res.n_inliers == int(res.inliers.sum())
        assert res.iterations >= 1 and res.lo_runs >= 1

    @pytest.mark.parametrize("name", ["axial_infinite", "x_slit_infinite"])
    def test_distance_threshold_for_classes_at_infinity(self, name):
        sim = simulate(name, n=400, seed=32, noise_deg=HALF_PIXEL_DEG, outliers=0.3,
                       canonical=True)
        corr = canonical(sim)
        res = robust.ransac(corr, threshold=0.03, seed=0)
        assert res.residual == "distance"
        assert rotation_error_deg(res.pose.R_2_1, corr.truth.R_2_1) < 0.2
        assert np.mean(res.inliers == sim.inlier) > 0.95

    def test_half_outliers(self):
        sim = simulate("non_central", n=400, seed=33, noise_deg=HALF_PIXEL_DEG,
                       outliers=0.5, canonical=True)
        corr = canonical(sim)
        res = robust.ransac(corr, seed=1)
        assert rotation_error_deg(res.pose.R_2_1, corr.truth.R_2_1) < 0.1
        assert np.mean(res.inliers == sim.inlier) > 0.97

    def test_seeded_determinism(self):
        sim = simulate("axial", n=300, seed=34, noise_deg=0.1, outliers=0.3)
        a = robust.ransac(sim.corr, seed=7)
        b = robust.ransac(sim.corr, seed=7)
        assert np.array_equal(a.pose.R_2_1, b.pose.R_2_1)
        assert np.array_equal(a.pose.t_2_1, b.pose.t_2_1)
        assert np.array_equal(a.inliers, b.inliers)
        assert a.iterations == b.iterations and a.score == b.score
        c = robust.ransac(sim.corr, seed=8)
        assert rotation_error_deg(c.pose.R_2_1, a.pose.R_2_1) < 0.1

    def test_adaptive_stopping(self):
        assert robust.required_iterations(1.0, 0.99) == 0
        assert robust.required_iterations(0.0, 0.99) == np.inf
        k = robust.required_iterations(0.5, 0.99)
        assert 1 - (1 - 0.5 ** 8) ** k == pytest.approx(0.99)
        sim = simulate("non_central", n=200, seed=35, noise_deg=0.05)
        res = robust.ransac(canonical(sim), seed=0, max_iterations=5000)
        assert res.iterations < 1000   # all inliers: stops after the first batches
        sim = simulate("non_central", n=200, seed=35, noise_deg=0.05, outliers=0.5)
        capped = robust.ransac(canonical(sim), seed=0, max_iterations=20, batch_size=8)
        assert capped.iterations == 20   # 8 + 8 + 4: the cap holds inside a batch

    def test_bad_input(self):
        sim = simulate("axial", n=7, seed=36)
        with pytest.raises(InputError, match="at least 8"):
            robust.ransac(sim.corr)
        sim = simulate("axial", n=20, seed=36)
        with pytest.raises(InputError, match="not both"):
            robust.ransac(sim.corr, threshold=0.1, threshold_deg=0.1)
        with pytest.raises(InputError, match="threshold"):
            robust.ransac(sim.corr, threshold_deg=-1.0)
        with pytest.raises(InputError, match="confidence"):
            robust.ransac(sim.corr, confidence=1.0)


class TestRigDegeneracies:
    """A rig whose correspondences are all within its cameras (locally central) or all
    across them, possibly above a plane: the linear system is rank-deficient, the pose is
    unique, and the nonlinear solve finds it."""

    @pytest.mark.parametrize("model,pairs,scene", [
        ("stereo", "same", "random"), ("stereo", "cross", "planar"),
        ("stereo", "same", "planar"), ("rig", "same", "random"), ("rig", "same", "planar")])
    def test_unique_pose_from_rank_deficient_data(self, model, pairs, scene):
        name = "axial" if model == "stereo" else "non_central"
        sim = simulate(name, n=120, seed=41, model1=model, rig_pairs=pairs, scene=scene)
        corr = sim.corr
        fit1, fit2 = classes.fit_class(corr.view1, name), classes.fit_class(corr.view2, name)
        lin = est.estimate_linear(corr, fit1, fit2)
        assert lin.null_dim > 1                        # the linear method cannot work
        sol = robust.solve_global(robust.to_canonical(corr, fit1, fit2))
        assert sol.unique
        pose = robust.view_pose(sol.refinement.pose.R_2_1, sol.refinement.pose.t_2_1,
                                fit1, fit2)
        assert rotation_error_deg(pose.R_2_1, sim.truth.R_2_1) < 1e-8
        np.testing.assert_allclose(pose.t_2_1, sim.truth.t_2_1, atol=1e-8)
        assert all(sol.refinement.determined.values())

    def test_central_views_of_a_plane_are_ambiguous(self):
        """Two pinhole views of a plane have two exact poses: reported, not hidden."""
        sim = simulate("central", n=100, seed=5, scene="planar", canonical=True)
        sol = robust.solve_global(canonical(sim))
        assert not sol.unique
        assert sol.alternatives
        poses = [sol.refinement] + sol.alternatives
        errors = [rotation_error_deg(p.pose.R_2_1, sim.truth.R_2_1) for p in poses]
        assert min(errors) < 1e-8
        assert all(p.rms_after < 1e-9 for p in poses)
        assert sol.to_json()["unique"] is False


class TestEstimateRobust:
    """The pipeline behind estimate(..., robust=..., refine=...), in the view frames."""

    def _fits(self, sim, name):
        return (classes.fit_class(sim.corr.view1, name),
                classes.fit_class(sim.corr.view2, name))

    @pytest.mark.parametrize("name", ["non_central", "axial", "central"])
    def test_outliers_in_view_frames(self, name):
        sim = simulate(name, n=300, seed=51, noise_deg=HALF_PIXEL_DEG, outliers=0.3)
        fit1, fit2 = self._fits(sim, name)
        res = robust.estimate_robust(sim.corr, fit1, fit2, seed=0)
        assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < 0.1
        assert np.mean(res.inliers == sim.inlier) > 0.97
        assert res.determined == {"rotation": True, "translation": True,
                                  "scale": name != "central"}
        std = np.sqrt(np.diag(res.covariance))
        assert np.all(std[:3] > 0) and np.all(np.isfinite(std))
        out = res.to_json()
        assert out["n_inliers"] == int(res.inliers.sum())
        assert len(out["inlier_mask"]) == 300
        assert out["refine"]["cost_after"] <= out["refine"]["cost_before"]
        assert set(out["refine"]["std"]) >= {"rotation_deg", "t"}
        if name == "central":  # the baseline between the centres keeps unit length
            _, t_c = robust.canonical_pose(res.pose.R_2_1, res.pose.t_2_1, fit1, fit2)
            assert abs(np.linalg.norm(t_c) - 1.0) < 1e-12

    def test_view_covariance_matches_canonical_spread(self):
        """The view-frame covariance is the canonical one moved with the frames: its
        predicted rotation deviations match the spread over seeded noise draws."""
        errors, predicted = [], []
        for seed in range(25):
            sim = simulate("axial", n=80, seed=200 + seed, noise_deg=0.2)
            fit1, fit2 = self._fits(sim, "axial")
            res = robust.estimate_robust(sim.corr, fit1, fit2, start=sim.truth, robust=False)
            errors.append(Rotation.from_matrix(res.pose.R_2_1 @ sim.truth.R_2_1.T).as_rotvec())
            predicted.append(np.sqrt(np.diag(res.covariance)[:3]))
        ratio = np.std(errors, axis=0) / np.mean(predicted, axis=0)
        assert np.all((ratio > 0.6) & (ratio < 1.5)), ratio

    def test_refinement_only_improves_the_linear_estimate(self):
        sim = simulate("x_slit", n=300, seed=52, noise_deg=0.1)
        fit1, fit2 = self._fits(sim, "x_slit")
        lin = est.estimate_linear(sim.corr, fit1, fit2)
        res = robust.estimate_robust(sim.corr, fit1, fit2, start=lin.pose, robust=False)
        assert res.ransac is None and res.inliers.all()
        assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < rotation_error_deg(
            lin.pose.R_2_1, sim.truth.R_2_1)

    def test_rank_deficient_linear_system_goes_nonlinear(self):
        sim = simulate("axial", n=120, seed=41, model1="stereo", rig_pairs="same")
        fit1, fit2 = self._fits(sim, "axial")
        lin = est.estimate_linear(sim.corr, fit1, fit2)
        assert lin.null_dim > 1
        res = robust.estimate_robust(sim.corr, fit1, fit2, start=lin.pose, robust=False,
                                     rank_deficient=True)
        assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < 1e-8
        assert res.global_solution is not None and res.global_solution.unique
        assert any("rank-deficient" in note for note in res.notes)

    def test_rays_near_one_plane_are_judged_by_distance(self):
        """Push-broom rays fitted as a general non-central camera (as noisy rays classify):
        the angular error's valley at huge translations is avoided all the same."""
        sim = simulate("x_slit_infinite", n=300, seed=53, noise_deg=HALF_PIXEL_DEG,
                       outliers=0.3)
        fit = classes.non_central()
        res = robust.estimate_robust(sim.corr, fit, fit, seed=0)
        assert res.ransac.residual == "distance"
        assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < 0.2
        assert any("nearly parallel" in note for note in res.notes)


class TestEstimateCommand:
    """`gencam estimate` with the robust and refinement flags."""

    @pytest.fixture()
    def pair(self, tmp_path):
        from gencam_cli import io
        sim = simulate("non_central", n=200, seed=61, noise_deg=HALF_PIXEL_DEG, outliers=0.3)
        path = tmp_path / "pair.h5"
        io.write_correspondences(str(path), sim.corr)
        return sim, str(path)

    def run(self, *args):
        from click.testing import CliRunner
        from gencam_cli.cli import main
        return CliRunner().invoke(main, ["estimate", *map(str, args)])

    def test_default_is_robust_and_refined(self, pair):
        import json
        sim, path = pair
        result = self.run(path, "--model", "non_central")
        assert result.exit_code == 0, result.output
        out = json.loads(result.stdout)
        assert rotation_error_deg(np.array(out["R"]), sim.truth.R_2_1) < 0.1
        assert out["n_inliers"] == sum(out["inlier_mask"])
        assert np.mean(np.array(out["inlier_mask"], bool) == sim.inlier) > 0.97
        assert out["robust"]["iterations"] >= 1
        assert out["refine"]["cost_after"] <= out["refine"]["cost_before"]
        assert len(out["refine"]["std"]["rotation_deg"]) == 3

    def test_no_robust_no_refine_is_the_linear_estimate(self, pair):
        import json
        sim, path = pair
        out = json.loads(self.run(path, "--model", "non_central", "--no-robust",
                                  "--no-refine").stdout)
        lin = est.estimate(sim.corr, model="non_central")
        np.testing.assert_allclose(np.array(out["R"]), lin.pose.R_2_1, atol=1e-12)
        assert "robust" not in out and "refine" not in out

    def test_seed_is_deterministic_and_inliers_out(self, pair, tmp_path):
        import json
        sim, path = pair
        a = self.run(path, "--model", "non_central", "--seed", 3)
        b = self.run(path, "--model", "non_central", "--seed", 3)
        assert a.stdout == b.stdout
        mask_file = tmp_path / "inliers.csv"
        c = self.run(path, "--model", "non_central", "--seed", 3, "--inliers-out", mask_file)
        assert c.exit_code == 0, c.output
        out = json.loads(c.stdout)
        assert "inlier_mask" not in out
        lines = mask_file.read_text().strip().splitlines()
        assert lines[0] == "index,inlier" and len(lines) == 201
        mask = [int(line.split(",")[1]) for line in lines[1:]]
        assert mask == json.loads(a.stdout)["inlier_mask"]

    def test_thresholds(self, pair):
        import json
        sim, path = pair
        out = json.loads(self.run(path, "--model", "non_central", "--threshold-deg", 0.5,
                                  "--confidence", 0.99, "--max-iterations", 500).stdout)
        assert out["robust"]["threshold_deg"] == 0.5
        both = self.run(path, "--threshold", 0.01, "--threshold-deg", 0.5)
        assert both.exit_code == 2 and "Traceback" not in both.stderr
        assert len(both.stderr.strip().splitlines()) == 1


class TestLargeN:
    """Above SCORE_ROWS / REFINE_ROWS rows, RANSAC scores and the mixture rounds run on seeded
    samples and one refinement on all rows finishes (robust module docstrings)."""

    @pytest.mark.parametrize("name", ["non_central", "central"])
    def test_subsampled_path_gives_the_full_pose(self, name, monkeypatch):
        sim = simulate(name, n=12_000, seed=71, noise_deg=HALF_PIXEL_DEG, outliers=0.2)
        fit1, fit2 = (classes.fit_class(sim.corr.view1, name),
                      classes.fit_class(sim.corr.view2, name))
        full = robust.estimate_robust(sim.corr, fit1, fit2, seed=3)
        assert full.ransac.scored_on == 12_000 and full.mixture["fitted_on"] < 12_000 + 1
        monkeypatch.setattr(robust.loop, "SCORE_ROWS", 3_000)
        monkeypatch.setattr(robust.mixture, "REFINE_ROWS", 6_000)
        sub = robust.estimate_robust(sim.corr, fit1, fit2, seed=3)
        out = sub.to_json()
        assert out["robust"]["scored_on"] == 3_000
        assert out["refine"]["mixture"]["fitted_on"] == 6_000
        assert out["refine"]["n_used"] > 0.75 * 12_000    # the final refinement: all rows
        # Same pose to 2.5 of the full estimate's own standard deviations: RANSAC's pose and
        # the mixture's (share, sigma, window) come from samples, so the two minimise slightly
        # different likelihoods from different starts.
        std_rot = float(np.max(np.sqrt(np.diag(full.covariance))[:3]))
        diff = np.linalg.norm(Rotation.from_matrix(sub.pose.R_2_1 @ full.pose.R_2_1.T)
                              .as_rotvec())
        assert diff < 2.5 * std_rot
        std_t = np.sqrt(np.diag(full.covariance))[3:]
        assert np.all(np.abs(sub.pose.t_2_1 - full.pose.t_2_1) < 2.5 * std_t + 1e-12)
        assert np.mean(sub.inliers == full.inliers) > 0.99
        # Seeded: the sampled path repeats bit for bit.
        again = robust.estimate_robust(sim.corr, fit1, fit2, seed=3)
        assert np.array_equal(again.pose.R_2_1, sub.pose.R_2_1)
        assert np.array_equal(again.inliers, sub.inliers)
