"""Every class right under outliers, and no confident wrong answer (issue 10, robust half):
the cameras of the issue, the robust stage's thresholds and the nonlinear solve's gating, the
mixture's outlier test, what ``determined`` means (precision bounds, ``--strict``), and the
real stereo rig of ``../shared/data/real_stereo``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from gencam_cli import classes, io, plucker, raypairs, robust
from gencam_cli import estimate as est
from gencam_cli import refine as rf
from gencam_cli.cli import main
from gencam_cli.errors import DegenerateError
from gencam_cli.rays import Pose
from gencam_cli.simulate import simulate

#: 0.5 px at the simulator's 500 px focal length, in degrees (the issue's noise).
HALF_PIXEL_DEG = float(np.degrees(0.5 / 500.0))
#: The spherical mirror of case 3: small and close to its pinhole, so nearly central.
WEAK_MIRROR = {"radius": 0.02, "distance": 2.0}
#: The noise of bench/bench_classes_outliers.py (degrees), whose seeds some tests replay.
BENCH_NOISE_DEG = 0.057
REAL = Path(__file__).resolve().parent.parent / ".." / "shared" / "data" / "real_stereo"


def rotation_error_deg(R, R_true):
    return float(np.degrees(Rotation.from_matrix(R @ R_true.T).magnitude()))


def gencam(sim_or_corr, **options):
    """What `gencam estimate` does by default (robust when enough rows, refined)."""
    corr = getattr(sim_or_corr, "corr", sim_or_corr)
    return est.estimate(corr, robust=None, refine=True, **options)


def ml_rotation_error(corr, inliers=None) -> float:
    """The maximum-likelihood optimum: refined from the truth on the (true) inliers."""
    used = corr if inliers is None else corr.subset(np.flatnonzero(inliers))
    ref = rf.refine(used, corr.truth, residual="angular")
    return rotation_error_deg(ref.pose.R_2_1, corr.truth.R_2_1)


class TestCameras:
    def test_telecentric_scanner_is_axial_infinite(self):
        """Every ray horizontal in the body frame, tangent to no common finite line."""
        sim = simulate("axial_infinite", n=200, seed=3, model1="telecentric_scanner",
                       canonical=True)
        d = sim.corr.view1.directions
        assert np.max(np.abs(d[:, 2]) / np.linalg.norm(d, axis=1)) < 1e-12
        assert classes.classify(sim.corr.view1).name == "axial_infinite"
        assert classes.classify(sim.corr.view2).name == "axial_infinite"

    def test_telecentric_scanner_noise_free_pose(self):
        sim = simulate("axial_infinite", n=60, seed=4, model1="telecentric_scanner")
        res = est.estimate(sim.corr)
        assert res.model == {"view1": "axial_infinite", "view2": "axial_infinite"}
        assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < 1e-6
        np.testing.assert_allclose(res.pose.t_2_1, sim.truth.t_2_1, atol=1e-6)


class TestOutliers:
    """Cases 1-3 of issue 10: 200 rows, 0.5 px noise, 30 % outliers."""

    @pytest.mark.parametrize("class1,model1,seed", [
        ("axial_infinite", "telecentric_scanner", 7),      # case 1
        ("x_slit_infinite", None, 1),                      # case 2: was 70 deg off
    ])
    def test_rays_near_one_plane(self, class1, model1, seed):
        sim = simulate(class1, n=200, seed=seed, noise_deg=HALF_PIXEL_DEG, outliers=0.3,
                       model1=model1)
        res = gencam(sim)
        err = rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1)
        ml = ml_rotation_error(sim.corr, sim.inlier)
        assert err < max(3.0 * ml, 0.05), (err, ml)
        mask = np.asarray(res.robust["inlier_mask"], bool)
        assert np.mean(mask == sim.inlier) > 0.95
        out = res.to_json()
        threshold = out["robust"].get("threshold")
        assert threshold is None or threshold < 0.1 * raypairs.RayPairs.from_correspondences(
            sim.corr).size()

    def test_central_with_catadioptric(self):
        """Case 3 with outliers: a central camera and an axial spherical-mirror one. One
        wrong match fits the geometry within the noise (no test can reject it): the answer
        is the least squares of the inliers with it, converged (it was 0.062 deg off when the
        mixture rounds' few evaluations were the answer)."""
        sim = simulate("central", "axial", n=200, seed=0, noise_deg=HALF_PIXEL_DEG,
                       outliers=0.3, options2=WEAK_MIRROR)
        res = gencam(sim)
        err = rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1)
        ml = ml_rotation_error(sim.corr, sim.inlier)
        assert err < max(1.5 * ml, 0.05), (err, ml)

    def test_no_global_solve_after_a_good_hypothesis(self):
        """The 48-start nonlinear solve is for data RANSAC could not explain."""
        sim = simulate("x_slit_infinite", n=200, seed=1, noise_deg=HALF_PIXEL_DEG,
                       outliers=0.3)
        res = gencam(sim)
        assert "nonlinear_solve" not in res.to_json()
        assert robust.found_good_hypothesis(
            robust.RansacResult(Pose(np.eye(3), np.zeros(3)), np.ones(200, bool), 60, 1, 0.0,
                                "angular", 0.35, False, 0), 200)

    def test_narrow_window_keeps_the_inliers_tails(self):
        """50 % outliers, every one beyond RANSAC's window (about 3 sigmas): EM within the
        window alone took the inliers' tails for outliers (17 of 100 true inliers dropped,
        1.3x the optimum); the outliers' density beyond the window says none is inside."""
        sim = simulate("axial", n=200, seed=4, noise_deg=HALF_PIXEL_DEG, outliers=0.5)
        res = gencam(sim, seed=0)
        mask = np.asarray(res.robust["inlier_mask"], bool)
        assert np.sum(sim.inlier & ~mask) == 0 and np.sum(~sim.inlier & mask) == 0
        ml = ml_rotation_error(sim.corr, sim.inlier)
        assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < 1.05 * ml

    def test_genuine_row_of_high_leverage_is_kept(self):
        """A true inlier seen from an unusual direction carries over half of the information
        on a direction of the pose (hat diagonal 0.54) at a depth typical of the scene: it
        stays (dropping it took the error from the optimum's 0.018 to 0.029 deg)."""
        sim = simulate("axial", n=200, seed=0, noise_deg=BENCH_NOISE_DEG, outliers=0.5)
        res = gencam(sim, seed=0)
        mask = np.asarray(res.robust["inlier_mask"], bool)
        assert np.array_equal(mask, sim.inlier)
        ml = ml_rotation_error(sim.corr, sim.inlier)
        assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < 1.05 * ml

    def test_wrong_matches_near_a_camera_are_removed_one_after_another(self):
        """Five wrong matches whose rays nearly meet near the cameras (depth ~1 against the
        scene's 4-10) pull the pose onto themselves together: each one's leverage shows
        once the others are gone (removed in one round only, three stayed: 0.49 deg off,
        11x the optimum, 'determined')."""
        sim = simulate("central", "x_slit", n=200, seed=8, noise_deg=HALF_PIXEL_DEG,
                       outliers=0.5)
        res = gencam(sim, seed=0)
        mask = np.asarray(res.robust["inlier_mask"], bool)
        assert np.sum(~sim.inlier & mask) <= 1
        ml = ml_rotation_error(sim.corr, sim.inlier)
        assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < 2.0 * ml
        assert res.to_json()["refine"]["mixture"]["hidden_outliers"] >= 4

    def test_a_wrong_minimum_does_not_take_over_the_starts(self):
        """An x-slit pair at 50 % outliers (seed 17, a held-out seed of the outlier bench): a
        wrong minimum 176 deg from the truth explains 47 % of the rows at 2x the noise. When
        it became the only start besides the identity (ESSENTIAL_STARTS_UNTIL 0.25), no
        later sample reached the truth, and the answer was 176 deg off, 'determined'. With
        the direction-only essential rotations kept as starts every RANSAC seed finds it."""
        sim = simulate("x_slit", n=200, seed=17, noise_deg=BENCH_NOISE_DEG, outliers=0.5)
        ml = ml_rotation_error(sim.corr, sim.inlier)
        for seed in (0, 1):
            res = gencam(sim, seed=seed)
            assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) < 1.2 * ml

    def test_outlier_share_from_beyond_the_window(self):
        """Outliers spread far wider than the window: their count in the band beyond it
        predicts their count inside, within binomial scatter."""
        rng = np.random.default_rng(3)
        sigma, n_in, n_out, spread = 1.0, 2000, 20000, 100.0
        r = np.concatenate([rng.normal(0, sigma, n_in), rng.uniform(-spread, spread, n_out)])
        w = 3.0 * sigma
        inside_out = n_out * w / spread
        share = robust.mixture.window_outlier_share(r, w)
        expected = inside_out / np.count_nonzero(np.abs(r) <= w)
        # The band holds 3 x inside_out rows: the estimate's relative scatter ~1/sqrt(1800).
        assert abs(share - expected) < 4 * expected / np.sqrt(3 * inside_out)
        assert robust.mixture.window_outlier_share(r[np.abs(r) <= w], w) == 0.0

    def test_known_share_recovers_sigma_in_a_narrow_window(self):
        """At a known inlier share EM fits sigma alone: 3 sigmas of Gaussian residuals and no
        outliers give sigma within sampling scatter (free EM trades the tails for a uniform
        component there)."""
        rng = np.random.default_rng(5)
        r = rng.normal(0, 2.0, 20000)
        r = r[np.abs(r) <= 6.0]
        share, sigma = robust.fit_mixture(r, 6.0, share=1.0)
        assert share == 1.0
        assert abs(sigma - 2.0) < 4 * 2.0 / np.sqrt(2 * len(r))

    def test_mixture_outlier_test(self):
        """Uniform outliers in the window are recognised; a heavy-tailed inlier distribution
        (Student t, as measured corners) is not taken for outliers."""
        rng = np.random.default_rng(0)
        sigma, width = 1.0, 20.0
        gauss = rng.normal(0, sigma, 300)
        uniform = np.concatenate([gauss, rng.uniform(-width, width, 60)])
        assert robust._outliers_uniform(uniform, sigma, width)
        heavy = rng.standard_t(2, 360) * sigma
        assert not robust._outliers_uniform(heavy[np.abs(heavy) <= width], sigma, width)


@pytest.fixture(scope="module")
def weak():
    """Case 3 without outliers: a central camera and a nearly central mirror."""
    return simulate("central", "axial", n=200, seed=0, noise_deg=HALF_PIXEL_DEG,
                    options2=WEAK_MIRROR)


class TestDetermined:
    """`determined` means usable: the algebra and the refined covariance within bounds."""

    def test_weak_scale_is_not_determined(self, weak):
        """Case 3 without outliers: the nearly central mirror fixes the scale only to ~30 %."""
        out = gencam(weak).to_json()
        precision = out["refine"]["precision"]
        assert out["model"] == {"view1": "central", "view2": "axial"}
        assert precision["algebra"]["scale"] is True
        assert precision["t_std_along"] > 0.2 * precision["displacement_norm"]
        assert out["determined"] == {"rotation": True, "translation": True, "scale": False}
        assert out["refine"]["std"]["t"]                 # the deviations stay in the JSON
        assert any("only loosely" in w for w in out["warnings"])

    def test_bounds_are_options(self, weak):
        loose = gencam(weak, max_t_std=0.5)
        assert loose.determined["scale"] is True
        tight = gencam(weak, max_rotation_std_deg=1e-3)
        assert tight.determined["rotation"] is False

    def test_strict_exits_1(self, weak, tmp_path):
        path = tmp_path / "weak.h5"
        io.write_correspondences(str(path), weak.corr)
        runner = CliRunner()
        strict = runner.invoke(main, ["estimate", str(path), "--strict"])
        assert strict.exit_code == 1, strict.output
        loose = runner.invoke(main, ["estimate", str(path), "--strict", "--max-t-std", "0.5"])
        assert loose.exit_code == 0, loose.output
        assert json.loads(loose.stdout)["determined"]["scale"] is True

    def test_well_determined_stays_determined(self):
        sim = simulate("non_central", n=200, seed=5, noise_deg=HALF_PIXEL_DEG, outliers=0.3)
        res = gencam(sim)
        assert res.determined == {"rotation": True, "translation": True, "scale": True}

    def test_unrefined_linear_pose_pulled_by_wrong_matches_is_not_determined(self):
        """``--no-robust --no-refine`` on an axial camera with 30 % wrong matches: the linear
        pose is several degrees off. Its precision, taken at the pose from its own residuals,
        is several degrees too: the rotation is not determined (it was, by the algebra
        alone), with the evidence, and ``--strict`` raises."""
        sim = simulate("axial", n=300, seed=408, noise=1e-3, noise_deg=HALF_PIXEL_DEG,
                       outliers=0.3)
        res = est.estimate(sim.corr)                    # the library default: linear only
        error = rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1)
        precision = res.to_json()["precision"]
        assert error > 1.0
        assert precision["algebra"]["rotation"] is True
        assert precision["rotation_std_deg"] > 1.0
        assert res.determined["rotation"] is False
        assert any("at the unrefined pose" in w and "only loosely" in w for w in res.warnings)
        with pytest.raises(DegenerateError) as failed:
            est.estimate(sim.corr, strict=True)
        assert failed.value.result["determined"]["rotation"] is False
        # RANSAC's pose, unrefined, is judged on its inliers: everything determined there,
        # although the linear system of every row (wrong matches included) left t free.
        assert res.linear.determined["translation"] is False
        robust_only = est.estimate(sim.corr, robust=True, refine=False)
        assert robust_only.determined == {"rotation": True, "translation": True,
                                          "scale": True}
        assert rotation_error_deg(robust_only.pose.R_2_1, sim.truth.R_2_1) < 0.2
        assert any("judged on its" in w for w in robust_only.warnings)

    def test_unrefined_pose_of_clean_rows_stays_determined(self):
        """Without wrong matches (and after RANSAC's rejection of them), the unrefined pose's
        precision is that of the noise: determined, with deviations that shrink as the noise
        does (noise-free: rounding)."""
        noisy = simulate("non_central", n=300, seed=5, noise_deg=HALF_PIXEL_DEG)
        exact = simulate("non_central", n=300, seed=5)
        p_noisy = est.estimate(noisy.corr).to_json()
        p_exact = est.estimate(exact.corr).to_json()
        assert p_noisy["determined"] == p_exact["determined"] == {
            "rotation": True, "translation": True, "scale": True}
        assert 1e-4 < p_noisy["precision"]["rotation_std_deg"] < 0.1
        assert p_exact["precision"]["rotation_std_deg"] < 1e-9
        with pytest.raises(DegenerateError, match="required precision"):   # bounds apply
            est.estimate(noisy.corr, strict=True, max_rotation_std_deg=1e-6)
        wrong = simulate("non_central", n=300, seed=5, noise_deg=HALF_PIXEL_DEG, outliers=0.3)
        robust_only = est.estimate(wrong.corr, robust=True, refine=False)
        assert robust_only.determined["rotation"] is True
        assert robust_only.to_json()["precision"]["rotation_std_deg"] < 0.1

    def test_unrefined_precision_unavailable_keeps_the_algebra(self):
        """Two central views and a pose whose canonical t is 0: no least squares on the
        sphere |t| = |t0| exists there, so the algebra's verdict stands, and the precision
        and a note say why (an answer, not an input error)."""
        from gencam_cli.essential import canonical_pose

        sim = simulate("central", n=50, seed=1)
        fits = [classes.classify(v, None).fit for v in (sim.corr.view1, sim.corr.view2)]
        R_c, _ = canonical_pose(sim.truth.R_2_1, np.zeros(3), *fits)
        pose = robust.view_pose(R_c, np.zeros(3), *fits)
        algebra = {"rotation": True, "translation": True, "scale": False}
        det, precision, notes = robust.unrefined_precision(sim.corr, *fits, pose, algebra)
        assert det == algebra
        assert "starting t is zero" in precision["unavailable"]
        assert notes and "not assessed" in notes[0]

    def test_unrefined_precision_of_a_sample_matches_all_rows(self, monkeypatch):
        """Beyond ``UNREFINED_ROWS`` inliers the deviations come from a seeded sample scaled
        to every row: within the sampling scatter of the whole set's."""
        sim = simulate("non_central", n=4000, seed=7, noise_deg=HALF_PIXEL_DEG)
        lin = est.estimate(sim.corr).linear
        det = dict(lin.determined)
        _, whole, _ = robust.unrefined_precision(sim.corr, lin.fit1, lin.fit2, lin.pose, det)
        monkeypatch.setattr(robust.precision, "UNREFINED_ROWS", 1000)
        _, sample, _ = robust.unrefined_precision(sim.corr, lin.fit1, lin.fit2, lin.pose, det)
        assert sample["rows"] == 1000 and whole["rows"] == 4000
        # 1,000 rows estimate sigma and the information to ~5 %: 25 % is far outside.
        assert sample["rotation_std_deg"] == pytest.approx(whole["rotation_std_deg"], rel=0.25)
        assert sample["t_std_along"] == pytest.approx(whole["t_std_along"], rel=0.25)

    def test_verdict_units_and_frames(self):
        """Metres -> millimetres scales t and its deviations alike: same verdict; a rigid
        change of view 1's frame moves the pose and covariance but not the displacement."""
        rng = np.random.default_rng(1)
        A = rng.normal(size=(6, 6))
        cov = 1e-4 * A @ A.T
        R = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
        pose, c1, c2 = Pose(R, np.array([0.5, 0.1, -0.2])), rng.normal(size=3), np.zeros(3)
        alg = {"rotation": True, "translation": True, "scale": True}
        v, e = robust.precision_verdict(alg, cov, pose, None, c1, c2)
        S = np.diag([1, 1, 1, 1e3, 1e3, 1e3])
        v_mm, e_mm = robust.precision_verdict(alg, S @ cov @ S, Pose(R, 1e3 * pose.t_2_1),
                                              None, 1e3 * c1, c2)
        assert v == v_mm
        assert e_mm["t_std_along"] == pytest.approx(1e3 * e["t_std_along"], rel=1e-9)
        assert e_mm["rotation_std_deg"] == pytest.approx(e["rotation_std_deg"], rel=1e-12)
        # View 1's frame moved by (Q, s): X1' = Q X1 + s; then R' = R Q^T, t' = t - R' s.
        Q = Rotation.from_rotvec([0.3, 0.2, -0.1]).as_matrix()
        s = np.array([1.0, -2.0, 0.5])
        R_new = R @ Q.T
        moved = Pose(R_new, pose.t_2_1 - R_new @ s)
        J = np.eye(6)                       # (w, t) -> (w, t'): dt' = dt + [R' s]x w
        J[3:, :3] = plucker.skew(R_new @ s)
        _, e_moved = robust.precision_verdict(alg, J @ cov @ J.T, moved, None, Q @ c1 + s, c2)
        assert e_moved["displacement_norm"] == pytest.approx(e["displacement_norm"], rel=1e-9)
        assert e_moved["t_std_along"] == pytest.approx(e["t_std_along"], rel=1e-9)


#: Every pair of the real rig (all, cross, same): a refinement start that puts every ray
#: behind its camera fits some of them better than the truth does (04_05_cross, 08_11_cross).
REAL_FILES = (tuple(sorted(p.stem[len("pair_"):] for p in REAL.glob("pair_*.csv")))
              if REAL.is_dir() else ("none",))


@pytest.mark.skipif(not REAL.is_dir(), reason=f"no real stereo data at {REAL}")
class TestRealStereo:
    """Case 8: gencam was up to 7x the optimum (refined from the truth over all rows; the
    corners have no wrong matches) on some files; every file is within 1.2x of it."""

    @pytest.mark.parametrize("name", REAL_FILES)
    def test_within_the_optimum(self, name):
        corr = io.read_correspondences(str(REAL / f"pair_{name}.csv"))
        res = gencam(corr)
        err = rotation_error_deg(res.pose.R_2_1, corr.truth.R_2_1)
        ml = ml_rotation_error(corr)
        assert err <= 1.2 * ml, (err, ml)

    @pytest.mark.parametrize("name", REAL_FILES)
    def test_linear_rotation_determined_only_where_it_is_near(self, name):
        """The plain linear estimate (no robust stage, no refinement) of the real pairs: the
        locally central and planar subsets leave its system rank-deficient (rank 12), and it
        was off by up to 58 deg while calling the rotation determined. Judged by its mean
        squared error (covariance plus the step to the data's optimum), a rotation it calls
        determined is within 2x the error scale it reports and within the 1 deg bound."""
        corr = io.read_correspondences(str(REAL / f"pair_{name}.csv"))
        res = est.estimate(corr)
        err = rotation_error_deg(res.pose.R_2_1, corr.truth.R_2_1)
        scale = res.to_json()["precision"]["rotation_std_deg"]
        if res.determined["rotation"]:
            assert err <= max(2.0 * scale, 0.05) and err < 1.0, (err, scale)
        else:
            assert scale > 1.0



def test_threshold_below_every_residual_after_refinement_warns_nothing(tmp_path):
    """Found by `make fuzz` (its Plücker base file, --threshold 1e-6): when the refined pose
    keeps no inlier, the precision verdict took the mean of an empty set (numpy warnings)."""
    import sys
    import warnings

    sys.path.insert(0, str(Path(__file__).parent))
    import _fuzz

    path = _fuzz.write_bases(tmp_path)["corr_plucker_csv"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = CliRunner().invoke(main, ["estimate", str(path), "--threshold", "1e-6"])
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        repr(result.exception)
    assert result.exit_code == 0, result.output


class TestSecondStart:
    """Without outliers the final inliers are refined from the linear estimate's pose too,
    and the lower minimum of the angular cost is kept (robust.pipeline._lower_minimum)."""

    def test_a_local_minimum_from_ransacs_start_is_left(self):
        """An x-slit pair at 1 px: its angular cost has a second minimum 1.4 % above the
        optimum, at 2.3x its rotation error, which RANSAC's pose once led the refinement to
        (and most starts within a degree of the truth do). From there the refinement from
        the linear estimate's pose reaches the optimum, and is kept. Started at that minimum
        itself, so that the test does not hang on where one RANSAC run lands."""
        from gencam_cli import rotations
        from gencam_cli.robust import pipeline as robust_pipeline

        sim = simulate("x_slit", n=300, seed=1, noise_deg=float(np.degrees(1.0 / 500.0)))
        fit1, fit2 = (classes.fit_class(sim.corr.view1, "x_slit"),
                      classes.fit_class(sim.corr.view2, "x_slit"))
        lin = est.estimate_linear(sim.corr, fit1, fit2)
        ml = ml_rotation_error(sim.corr)
        used = raypairs.RayPairs.from_correspondences(sim.corr)
        truth = sim.truth
        start = Pose(rotations.exp(np.radians([-0.054, -0.153, 0.139])) @ truth.R_2_1,
                     truth.t_2_1 + [0.0584, -0.0401, 0.0133])
        stuck = rf.refine(used, start, residual="angular")
        assert rotation_error_deg(stuck.pose.R_2_1, truth.R_2_1) > 2.0 * ml
        notes = []
        kept = robust_pipeline._lower_minimum(used, stuck, lin.pose, "angular", notes)
        assert rotation_error_deg(kept.pose.R_2_1, truth.R_2_1) < 1.01 * ml
        assert any("lower minimum" in note for note in notes)
        # And the whole robust stage ends at the optimum.
        res = robust.estimate_robust(sim.corr, fit1, fit2, start=lin.pose, seed=1)
        assert rotation_error_deg(res.pose.R_2_1, truth.R_2_1) < 1.01 * ml

    def test_two_minima_within_the_confidence_region(self):
        """Central / x-slit at 50 % outliers (bench seed 1): the least squares of the true
        inliers has two minima 0.6 % apart in cost, and RANSAC's pose once led to the higher
        (0.096 deg off against the optimum's 0.030, with a reported std of 0.047 deg,
        'determined'). Restarted from the edges of its confidence region
        (robust.pipeline._edge_restarts), the refinement stuck there reaches the lower one.
        The default pipeline's answer is within the 1.2x of issue 10's bench (1.06x today:
        it keeps all but one true inlier, no wrong one)."""
        from gencam_cli import rotations
        from gencam_cli.robust import pipeline as robust_pipeline

        sim = simulate("central", "x_slit", n=200, seed=1, noise_deg=BENCH_NOISE_DEG,
                       outliers=0.5)
        ml = ml_rotation_error(sim.corr, sim.inlier)
        truth = sim.truth
        used = raypairs.RayPairs.from_correspondences(
            sim.corr.subset(np.flatnonzero(sim.inlier)))
        start = Pose(rotations.exp(np.radians([0.047, 0.059, 0.051])) @ truth.R_2_1,
                     truth.t_2_1)
        stuck = rf.refine(used, start, residual="angular")
        assert rotation_error_deg(stuck.pose.R_2_1, truth.R_2_1) > 3.0 * ml
        notes = []
        best = robust_pipeline._edge_restarts(used, stuck, "angular", notes)
        assert rotation_error_deg(best.pose.R_2_1, truth.R_2_1) < 1.01 * ml
        assert any("lower minimum" in note for note in notes)
        res = gencam(sim, seed=0)
        mask = np.asarray(res.robust["inlier_mask"], bool)
        assert not (mask & ~sim.inlier).any()
        assert rotation_error_deg(res.pose.R_2_1, truth.R_2_1) < 1.2 * ml

    def test_noise_free_costs_at_rounding_tie(self):
        """Both starts reach the exact pose: costs of ~1e-29 differ by rounding, which is no
        reason to switch or to say anything (a warning on stderr)."""
        sim = simulate("axial", n=120, seed=1)
        out = gencam(sim).to_json()
        said = out.get("warnings", []) + out.get("notes", [])
        assert not any("lower minimum" in w for w in said)   # neither start nor restarts
        assert rotation_error_deg(np.asarray(out["R"]), sim.truth.R_2_1) < 1e-8
