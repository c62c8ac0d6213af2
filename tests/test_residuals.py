"""Residuals of a pose on ray correspondences (gencam_cli/residuals.py).

The geometric tests build small seeded scenes by hand, because each needs to control where
the rays are observed and where they meet; the per-class test at the truth uses simulate/.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gencam_cli import residuals as rs
from gencam_cli.errors import InputError
from gencam_cli.rays import CorrespondenceSet, Pose, RaySet

seeds = st.integers(0, 2**32 - 1)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def scene(rng, n=50, spread=0.3, baseline=1.0):
    """Noise-free non-central correspondences: scene points X (view-1 frame) 2 to 8 units in
    front, each seen from a random origin near each view's origin. Ray directions get random
    positive lengths, so nothing relies on unit directions.

    Returns (corr, X_1 (n, 3), pose)."""
    X_1 = _unit(rng.normal([0, 0, 1], 0.4, (n, 3))) * rng.uniform(2, 8, (n, 1))
    o1_1 = rng.uniform(-spread, spread, (n, 3))
    R_2_1 = Rotation.random(random_state=rng).as_matrix()
    t_2_1 = baseline * _unit(rng.normal(size=3))
    X_2 = X_1 @ R_2_1.T + t_2_1
    o2_2 = X_2 - _unit(rng.normal(size=(n, 3)) * 0.3 + _unit(X_2)) * rng.uniform(2, 8, (n, 1))
    view1 = RaySet.from_origins(o1_1, (X_1 - o1_1) * rng.uniform(0.1, 10, (n, 1)))
    view2 = RaySet.from_origins(o2_2, (X_2 - o2_2) * rng.uniform(0.1, 10, (n, 1)))
    pose = Pose(R_2_1, t_2_1)
    return CorrespondenceSet(view1, view2, truth=pose, name="scene"), X_1, pose


def moved_ray1(corr, pose):
    """Unit directions and origins of ray 1 in view 2, and of ray 2."""
    a1 = _unit(corr.view1.directions @ pose.R_2_1.T)
    o1 = corr.view1.origins @ pose.R_2_1.T + pose.t_2_1
    return a1, o1, _unit(corr.view2.directions), corr.view2.origins


class TestAtTruth:
    def test_noise_free_scene_is_zero(self):
        corr, _, pose = scene(np.random.default_rng(0), n=200)
        res = rs.residuals(corr, pose)
        assert np.abs(res.algebraic).max() < 1e-12
        assert res.distance.max() < 1e-12
        assert res.angle_deg.max() < 1e-12
        assert not res.behind.any()

    def test_every_simulated_class_is_zero(self):
        simulate = pytest.importorskip("gencam_cli.simulate")
        for name in ("central", "central_infinite", "axial", "axial_infinite", "x_slit",
                     "x_slit_infinite", "non_central"):
            sim = simulate.simulate(name, n=100, seed=3)
            res = rs.residuals(sim.corr, sim.corr.truth)
            scale = np.abs(sim.points1).max()
            assert res.distance.max() < 1e-11 * scale, name
            assert np.abs(res.algebraic).max() < 1e-11 * scale, name
            assert res.angle_deg.max() < 1e-9, name


class TestPredictedOffsets:
    @settings(max_examples=40, deadline=None, derandomize=True)
    @given(seed=seeds, scale=st.floats(1e-6, 1.0))
    def test_translation_offset(self, seed, scale):
        """Moving ray 1 by v shifts each pair of meeting lines apart by v's component along
        their common normal n = a1' x a2: distance |v . n| / |n|, algebraic -v . n."""
        rng = np.random.default_rng(seed)
        corr, _, pose = scene(rng)
        v = scale * rng.normal(size=3)
        res = rs.residuals(corr, Pose(pose.R_2_1, pose.t_2_1 + v))
        a1, _, a2, _ = moved_ray1(corr, pose)
        n = np.cross(a1, a2)
        np.testing.assert_allclose(res.distance, np.abs(n @ v) / np.linalg.norm(n, axis=1),
                                   rtol=1e-7, atol=1e-13)
        np.testing.assert_allclose(res.algebraic, -(n @ v), rtol=1e-7, atol=1e-13)

    @settings(max_examples=40, deadline=None, derandomize=True)
    @given(seed=seeds, delta=st.floats(1e-7, 0.5))
    def test_shift_along_common_normal(self, seed, delta):
        """Ray 1 moved by delta along the common normal at the scene point X: the feet of the
        common perpendicular are X and X + delta n, at depths lambda_i = |X - o_i| from the
        origins, so the optimal point is missed by theta_i = delta lambda_i / rho^2
        (rho^2 = lambda_1^2 + lambda_2^2), the angular residual is their RMS
        delta / (rho sqrt 2), and the distance is delta."""
        rng = np.random.default_rng(seed)
        corr, X_1, pose = scene(rng)
        a1, o1, a2, o2 = moved_ray1(corr, pose)
        n = _unit(np.cross(a1, a2))
        shifted_o1_2 = o1 + delta * n
        shifted = RaySet.from_origins((shifted_o1_2 - pose.t_2_1) @ pose.R_2_1,
                                      corr.view1.directions)
        res = rs.residuals(CorrespondenceSet(shifted, corr.view2), pose)
        X_2 = X_1 @ pose.R_2_1.T + pose.t_2_1
        lam1, lam2 = np.linalg.norm(X_2 - o1, axis=1), np.linalg.norm(X_2 - o2, axis=1)
        rho2 = lam1 ** 2 + lam2 ** 2
        expect1 = np.degrees(delta * lam1 / rho2)
        expect2 = np.degrees(delta * lam2 / rho2)
        expect = np.degrees(delta / np.sqrt(2 * rho2))
        # Where the rays are so close to parallel that half their angle is smaller still, the
        # point at infinity on the bisector is the better meeting point.
        half_phi = np.degrees(np.arccos(np.abs(np.sum(a1 * a2, axis=1)))) / 2
        at_infinity = half_phi < expect
        expect1 = np.where(at_infinity, half_phi, expect1)
        expect2 = np.where(at_infinity, half_phi, expect2)
        expect = np.where(at_infinity, half_phi, expect)
        np.testing.assert_array_equal(res.at_infinity, at_infinity)
        # Absolute tolerances: rounding at the scene's scale (~10 units) is ~1e-15.
        np.testing.assert_allclose(res.distance, delta, rtol=1e-8, atol=1e-13)
        np.testing.assert_allclose(res.angle1_deg, expect1, rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(res.angle2_deg, expect2, rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(res.angle_deg, expect, rtol=1e-7, atol=1e-12)

    def test_perpendicular_rays_by_hand(self):
        """Ray 2 along +z from (0, 0, -4), ray 1 along +x from (-1, 0.2, 0): they miss by 0.2
        between the feet (0, 0.2, 0) and (0, 0, 0), at depths 1 and 4: rho^2 = 17, the rays
        miss the optimal point by 0.2 / 17 and 0.8 / 17, RMS 0.2 / sqrt(34)."""
        view1 = RaySet.from_origins([[-1.0, 0.2, 0.0]], [[3.0, 0.0, 0.0]])
        view2 = RaySet.from_origins([[0.0, 0.0, -4.0]], [[0.0, 0.0, 0.5]])
        res = rs.residuals(CorrespondenceSet(view1, view2), Pose(np.eye(3), np.zeros(3)))
        assert res.distance[0] == pytest.approx(0.2, rel=1e-14)
        assert abs(res.algebraic[0]) == pytest.approx(0.2, rel=1e-14)
        assert res.angle1_deg[0] == pytest.approx(math.degrees(0.2 / 17), rel=1e-13)
        assert res.angle2_deg[0] == pytest.approx(math.degrees(0.8 / 17), rel=1e-13)
        assert res.angle_deg[0] == pytest.approx(math.degrees(0.2 / math.sqrt(34)), rel=1e-13)


class TestInvariance:
    @settings(max_examples=30, deadline=None, derandomize=True)
    @given(seed=seeds, s=st.floats(1e-3, 1e3))
    def test_scaling_scene_and_t(self, seed, s):
        """Scene, origins and t scaled by s (metres -> millimetres): lengths scale by s,
        angles do not change."""
        rng = np.random.default_rng(seed)
        corr, _, pose = scene(rng)
        wrong = Pose(Rotation.from_rotvec(0.01 * rng.normal(size=3)).as_matrix() @ pose.R_2_1,
                     pose.t_2_1 + 0.05 * rng.normal(size=3))
        scaled = CorrespondenceSet(
            RaySet.from_origins(s * corr.view1.origins, corr.view1.directions),
            RaySet.from_origins(s * corr.view2.origins, corr.view2.directions))
        base = rs.residuals(corr, wrong)
        res = rs.residuals(scaled, Pose(wrong.R_2_1, s * wrong.t_2_1))
        np.testing.assert_allclose(res.distance, s * base.distance, rtol=1e-8)
        np.testing.assert_allclose(res.algebraic, s * base.algebraic, rtol=1e-7, atol=1e-12 * s)
        np.testing.assert_allclose(res.angle_deg, base.angle_deg, rtol=1e-8)

    @settings(max_examples=30, deadline=None, derandomize=True)
    @given(seed=seeds)
    def test_rigid_change_of_view2_frame(self, seed):
        """View 2 re-expressed in another frame (and the pose with it): nothing changes."""
        rng = np.random.default_rng(seed)
        corr, _, pose = scene(rng)
        wrong = Pose(pose.R_2_1, pose.t_2_1 + 0.05 * rng.normal(size=3))
        R_b_2 = Rotation.random(random_state=rng).as_matrix()
        t_b_2 = rng.normal(size=3)
        moved = CorrespondenceSet(corr.view1, corr.view2.transformed(R_b_2, t_b_2))
        res = rs.residuals(moved, Pose(R_b_2 @ wrong.R_2_1, R_b_2 @ wrong.t_2_1 + t_b_2))
        base = rs.residuals(corr, wrong)
        for name in ("algebraic", "distance", "angle1_deg", "angle2_deg"):
            np.testing.assert_allclose(getattr(res, name), getattr(base, name), rtol=1e-7,
                                       atol=1e-13, err_msg=name)

    def test_central_angles_do_not_see_the_baseline_length(self):
        """Two central views whose ray origins are their centres c1, c2: every pose
        ``t = c2 - R c1 + lambda b`` (the family two central views cannot tell apart; an
        estimate reports lambda = 1) gives the same angles, so they judge such poses."""
        rng = np.random.default_rng(9)
        n = 100
        c1, c2 = rng.normal(size=3), rng.normal(size=3)
        X_1 = c1 + _unit(rng.normal([0, 0, 1], 0.3, (n, 3))) * rng.uniform(2, 8, (n, 1))
        R = Rotation.random(random_state=rng).as_matrix()
        b = 0.7 * _unit(rng.normal(size=3))
        t = c2 - R @ c1 + b
        X_2 = X_1 @ R.T + t

        def noisy(d):
            return d + 0.002 * rng.normal(size=d.shape)

        corr = CorrespondenceSet(
            RaySet.from_origins(np.tile(c1, (n, 1)), noisy(X_1 - c1)),
            RaySet.from_origins(np.tile(c2, (n, 1)), noisy(X_2 - c2)))
        wrong_R = Rotation.from_rotvec(0.003 * rng.normal(size=3)).as_matrix() @ R
        base = rs.residuals(corr, Pose(wrong_R, c2 - wrong_R @ c1 + b))
        for lam in (1 / 0.7, 1e-3, 50.0):
            res = rs.residuals(corr, Pose(wrong_R, c2 - wrong_R @ c1 + lam * b))
            # rtol: the feet's depths lose ~1e-8 relative to cancellation at lam = 1e-3.
            np.testing.assert_allclose(res.angle_deg, base.angle_deg, rtol=1e-7)
            # rounding at the scene's scale (~10 units) is ~1e-15, whatever lambda
            np.testing.assert_allclose(res.distance, lam * base.distance, rtol=1e-8,
                                       atol=1e-13)

    def test_plucker_input_same_lines(self):
        """Given as Plücker lines (any scale), the distance and algebraic residuals are
        those of the origin form (the angles depend on where rays are observed)."""
        rng = np.random.default_rng(5)
        corr, _, pose = scene(rng)
        wrong = Pose(pose.R_2_1, pose.t_2_1 + 0.05 * rng.normal(size=3))
        k = rng.uniform(0.1, 10, (len(corr), 1))
        lines = CorrespondenceSet(RaySet.from_plucker(k * corr.view1.plucker),
                                  RaySet.from_plucker(corr.view2.plucker))
        a, b = rs.residuals(lines, wrong), rs.residuals(corr, wrong)
        np.testing.assert_allclose(a.distance, b.distance, rtol=1e-9)
        np.testing.assert_allclose(a.algebraic, b.algebraic, rtol=1e-9, atol=1e-15)


class TestSpecialConfigurations:
    def test_parallel_rays_meet_at_infinity(self):
        """Corresponding rays with the same direction (a far point) meet at infinity:
        angle 0, algebraic 0 (eq. 2), distance the separation of the two lines."""
        rng = np.random.default_rng(1)
        d = _unit(rng.normal(size=(20, 3)))
        o1 = rng.normal(size=(20, 3))
        offset = np.cross(d, _unit(rng.normal(size=(20, 3))))  # orthogonal to d
        corr = CorrespondenceSet(RaySet.from_origins(o1, d),
                                 RaySet.from_origins(o1 + offset, 2 * d))
        res = rs.residuals(corr, Pose(np.eye(3), np.zeros(3)))
        assert res.at_infinity.all()
        assert res.angle_deg.max() == 0.0
        assert np.abs(res.algebraic).max() < 1e-14
        np.testing.assert_allclose(res.distance, np.linalg.norm(offset, axis=1), rtol=1e-12)

    def test_nearly_parallel_rays_judged_at_infinity(self):
        """Rays 1e-4 rad apart that miss by 0.01 near their origins: the bisector's point at
        infinity (each ray 0.5e-4 rad off) fits better than the midpoint right beside them."""
        view1 = RaySet.from_origins([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
        view2 = RaySet.from_origins([[0.01, 0.0, 0.0]], [[0.0, math.sin(1e-4), math.cos(1e-4)]])
        res = rs.residuals(CorrespondenceSet(view1, view2), Pose(np.eye(3), np.zeros(3)))
        assert res.at_infinity[0]
        assert res.angle_deg[0] == pytest.approx(math.degrees(0.5e-4), rel=1e-9)
        assert res.distance[0] == pytest.approx(0.01, rel=1e-6)

    def test_flipped_ray_is_behind_not_worse(self):
        """Eq. 5 and the distance are undirected: reversing ray 2 changes only the sign of
        the algebraic residual, and flags every meeting point as behind a ray; the angle
        counts depths in front only (as refinement and robust scoring do), so without ray 2's
        depth it is at least as large."""
        rng = np.random.default_rng(2)
        corr, _, pose = scene(rng)
        wrong = Pose(pose.R_2_1, pose.t_2_1 + 0.05 * rng.normal(size=3))
        flipped = CorrespondenceSet(corr.view1, RaySet.from_origins(corr.view2.origins,
                                                                    -corr.view2.directions))
        a, b = rs.residuals(flipped, wrong), rs.residuals(corr, wrong)
        np.testing.assert_allclose(a.algebraic, -b.algebraic, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a.distance, b.distance, rtol=1e-12)
        assert np.all(a.angle_deg >= b.angle_deg)
        assert a.behind.all() and not b.behind.any()

    def test_chunks_agree_with_one_pass(self):
        rng = np.random.default_rng(4)
        corr, _, pose = scene(rng, n=2 * rs._CHUNK_ROWS + 17)
        wrong = Pose(pose.R_2_1, pose.t_2_1 + 0.05 * rng.normal(size=3))
        res = rs.residuals(corr, wrong)
        whole = rs.line_residuals(corr.view1.plucker, corr.view1.origins, corr.view2.plucker,
                                  corr.view2.origins, wrong.R_2_1, wrong.t_2_1)
        for got, expect in zip((res.algebraic, res.distance, res.angle1_deg, res.angle2_deg,
                                res.angle_deg, res.at_infinity, res.behind), whole):
            np.testing.assert_array_equal(got, expect)


class TestSummarize:
    def test_statistics_of_known_values(self):
        values = np.arange(101.0)
        s = rs.summarize(values)
        assert list(s) == ["rms", "median", "p90", "p99", "max"]
        assert s["rms"] == pytest.approx(math.sqrt(np.mean(values ** 2)))
        assert (s["median"], s["p90"], s["p99"], s["max"]) == (50.0, 90.0, 99.0, 100.0)

    def test_custom_percentiles(self):
        assert list(rs.summarize(np.ones(3), percentiles=(95, 99.9))) == [
            "rms", "median", "p95", "p99.9", "max"]


def noisy_scene(seed=0, n=300, sigma=1e-3):
    """A scene whose ray 2 origins are moved by Gaussian noise of sigma per axis."""
    rng = np.random.default_rng(seed)
    corr, _, pose = scene(rng, n=n)
    o2 = corr.view2.origins + sigma * rng.normal(size=(n, 3))
    view2 = RaySet.from_origins(o2, corr.view2.directions)
    return CorrespondenceSet(corr.view1, view2, truth=pose, name="noisy"), pose


class TestCheck:
    def test_keys_and_statistics(self):
        corr, pose = noisy_scene()
        result = rs.check(corr, pose)
        res = rs.residuals(corr, pose)
        assert result["n_correspondences"] == 300
        assert result["pass"] is True and result["limits"] == {}
        assert result["distance"] == rs.summarize(res.distance)
        assert result["angle_deg"] == rs.summarize(res.angle_deg)
        assert result["algebraic"] == rs.summarize(np.abs(res.algebraic))
        assert result["pose"] == pose.to_json()
        assert result["determined"] == {"rotation": True, "translation": True, "scale": True}
        assert result["notes"] == []
        # Origins moved by sigma = 1e-3 per axis: the lines miss by about sigma.
        assert 3e-4 < result["distance"]["median"] < 3e-3

    def test_limits_pass_and_fail(self):
        corr, pose = noisy_scene()
        res = rs.residuals(corr, pose)
        d_max, a_max = res.distance.max(), res.angle_deg.max()
        d_rms = math.sqrt(np.mean(res.distance ** 2))
        a_rms = math.sqrt(np.mean(res.angle_deg ** 2))
        ok = rs.check(corr, pose, max_rms=d_rms, max_distance=d_max, max_angle_deg=a_max,
                      max_rms_angle_deg=a_rms)
        assert ok["pass"] is True and ok["inliers"] == 300
        assert all(v["pass"] for v in ok["limits"].values())
        assert ok["limits"]["max_distance"]["within"] == 300

        median = float(np.median(res.distance))
        bad = rs.check(corr, pose, max_distance=median)
        assert bad["pass"] is False
        assert bad["limits"]["max_distance"]["within"] == np.count_nonzero(
            res.distance <= median)
        assert bad["inliers"] == bad["limits"]["max_distance"]["within"]
        assert rs.check(corr, pose, max_rms=0.9 * d_rms)["pass"] is False
        assert rs.check(corr, pose, max_angle_deg=0.9 * a_max)["pass"] is False
        assert rs.check(corr, pose, max_rms_angle_deg=0.9 * a_rms)["pass"] is False

    def test_min_inliers(self):
        """Data with wrong matches: the per-correspondence limits hold for a share of them."""
        corr, pose = noisy_scene()
        res = rs.residuals(corr, pose)
        limit = float(np.quantile(res.distance, 0.8))
        within = int(np.count_nonzero(res.distance <= limit))
        share = within / len(corr)
        ok = rs.check(corr, pose, max_distance=limit, min_inliers=share)
        assert ok["pass"] is True
        assert ok["limits"]["min_inliers"] == {"limit": share, "value": share, "within": within,
                                               "pass": True}
        bad = rs.check(corr, pose, max_distance=limit, min_inliers=share + 0.01)
        assert bad["pass"] is False and bad["limits"]["max_distance"]["pass"] is False
        assert rs.check(corr, pose, max_distance=limit)["pass"] is False
        with pytest.raises(InputError, match="min_inliers needs a per-correspondence limit"):
            rs.check(corr, pose, max_rms=1.0, min_inliers=0.5)
        with pytest.raises(InputError, match=r"min_inliers must be a share in \(0, 1\]"):
            rs.check(corr, pose, max_distance=1.0, min_inliers=1.5)

    def test_per_ray_table(self):
        corr, pose = noisy_scene()
        result, table = rs.check(corr, pose, max_distance=1e-3, max_angle_deg=0.02,
                                 return_per_ray=True)
        res = rs.residuals(corr, pose)
        assert list(table) == ["index", "algebraic", "distance", "angle1_deg", "angle2_deg",
                               "angle_deg", "at_infinity", "behind", "inlier"]
        inlier = (res.distance <= 1e-3) & (res.angle_deg <= 0.02)
        np.testing.assert_array_equal(table["inlier"], inlier.astype(int))
        np.testing.assert_array_equal(table["index"], np.arange(300))
        assert result["inliers"] == inlier.sum()
        assert 0 < inlier.sum() < 300

    def test_undetermined_scale(self):
        corr, pose = noisy_scene()
        unit = Pose(pose.R_2_1, pose.t_2_1 / np.linalg.norm(pose.t_2_1))
        result, table = rs.check(corr, unit, max_angle_deg=90.0,
                                 determined={"scale": False}, return_per_ray=True)
        assert result["distance"] is None
        assert result["determined"] == {"rotation": True, "translation": True, "scale": False}
        assert "undetermined" in result["notes"][0]
        assert "distance" not in table
        assert result["pass"] is True
        for limit in ({"max_rms": 1.0}, {"max_distance": 1.0}):
            with pytest.raises(InputError, match="scale is undetermined"):
                rs.check(corr, unit, determined={"scale": False}, **limit)

    def test_determined_must_be_a_dict(self):
        corr, pose = noisy_scene(n=20)
        with pytest.raises(InputError, match="noisy: the pose's \"determined\" must be a dict"):
            rs.check(corr, pose, determined=True)

    def test_undetermined_rotation_is_noted(self):
        corr, pose = noisy_scene(n=20)
        result = rs.check(corr, pose, determined={"rotation": False})
        assert result["distance"] is not None
        assert any("rotation is undetermined" in note for note in result["notes"])

    def test_truth(self):
        corr, pose = noisy_scene(n=20)
        assert rs.check(corr, "truth") == rs.check(corr, pose)
        bare = CorrespondenceSet(corr.view1, corr.view2, name="bare.csv")
        with pytest.raises(InputError, match="bare.csv: no truth"):
            rs.check(bare, "truth")

    @pytest.mark.parametrize("value", [-1.0, math.nan, math.inf])
    def test_bad_limit(self, value):
        corr, pose = noisy_scene(n=20)
        with pytest.raises(InputError, match="max_angle_deg must be a finite number >= 0"):
            rs.check(corr, pose, max_angle_deg=value)

    def test_empty(self):
        empty = RaySet.from_origins(np.zeros((0, 3)), np.zeros((0, 3)))
        with pytest.raises(InputError, match="x.csv: no correspondences"):
            rs.check(CorrespondenceSet(empty, empty, name="x.csv"), Pose(np.eye(3), np.zeros(3)))

    def test_nan_residual_fails_every_limit(self):
        corr, pose = noisy_scene(n=20)
        o = corr.view1.origins.copy()
        o[3] = np.nan
        bad = CorrespondenceSet(RaySet.from_origins(o, corr.view1.directions), corr.view2)
        result = rs.check(bad, pose, max_distance=1.0, max_angle_deg=90.0)
        assert result["pass"] is False
        assert result["limits"]["max_distance"]["within"] == 19
