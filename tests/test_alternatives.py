"""A pose that rests on one unverified row is not determined (issue 10, "never a confident
wrong answer"): when a final inlier holds over half of a direction of the pose alone and
wrong matches are present, the rows are explained again with it as a wrong match
(:mod:`gencam_cli.robust.alternatives`); an explanation about as likely whose pose is more
than ``APART_SIGMAS`` standard deviations away leaves the parts it moves undetermined."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gencam_cli import estimate as est
from gencam_cli import io, raypairs
from gencam_cli import refine as rf
from gencam_cli.cli import main
from gencam_cli.rays import CorrespondenceSet, Pose, RaySet
from gencam_cli.robust import alternatives as alt
from gencam_cli.robust import precision
from gencam_cli.simulate import simulate

#: The noise of bench/bench_classes_outliers.py (degrees), whose seeds these tests replay.
BENCH_NOISE_DEG = 0.057


def rotation_error_deg(R, R_true):
    return float(np.degrees(Rotation.from_matrix(R @ R_true.T).magnitude()))


def telecentric_seed_2():
    """The outlier bench's one confident wrong answer before this check: a telecentric
    scanner at 50 % outliers, seed 2 (0.204 deg off against the optimum's 0.065, reported std
    0.035 deg, "determined")."""
    return simulate("axial_infinite", n=200, seed=2, noise_deg=BENCH_NOISE_DEG, outliers=0.5,
                    model1="telecentric_scanner")


@pytest.fixture(scope="module")
def held():
    sim = telecentric_seed_2()
    return sim, est.estimate(sim.corr, robust=None, refine=True, seed=0)


class TestOneRowHoldsADirection:
    def test_rotation_not_determined_with_the_evidence(self, held):
        """The wrong match (row 147, leverage 0.75) that holds a direction of the pose is
        taken as one; the true row it pushed out (144) fits again; that explanation is about
        as likely and its pose is over 2 std away: the rotation is not determined, and the
        JSON says why."""
        sim, res = held
        assert not sim.inlier[147] and sim.inlier[144]
        out = res.to_json()
        assert out["determined"]["rotation"] is False
        assert out["refine"]["mixture"]["holding_rows"] == [147]
        (other,) = out["refine"]["precision"]["alternatives"]
        assert other["row"] == 147 and other["leverage"] > 0.5
        assert 144 in other["admitted"]
        assert other["log_odds"] >= -alt.AS_LIKELY_LOG and other["as_likely"] is True
        assert other["sigmas"]["rotation"] > alt.APART_SIGMAS
        assert "rotation" in other["undetermines"]
        assert any("row 147 holds" in w for w in out["warnings"])

    def test_the_alternative_is_the_other_explanation(self, held):
        """The alternative's pose is the least squares of its own inliers (refined there it
        stays), and nearer the truth than the estimate here: the data hold both."""
        sim, res = held
        other = res.to_json()["refine"]["precision"]["alternatives"][0]
        R_alt = np.array(other["R"])
        err = rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1)
        assert rotation_error_deg(R_alt, sim.truth.R_2_1) < err
        assert other["rotation_deg"] == pytest.approx(
            rotation_error_deg(R_alt, res.pose.R_2_1), rel=1e-6)

    def test_strict_exits_1_naming_the_final_verdict(self, held, tmp_path):
        """``--strict``: exit 1, the message naming the parts the final verdict leaves free
        (not the linear system's, which the refinement fixed)."""
        sim, _ = held
        path = tmp_path / "held.h5"
        io.write_correspondences(str(path), sim.corr)
        out = CliRunner().invoke(main, ["estimate", str(path), "--strict"])
        assert out.exit_code == 1, out.output
        assert "do not determine the rotation" in out.stderr.splitlines()[-1]

    def test_units_and_frames(self, held):
        """Millimetres: the same verdict, the alternative's t scaled by 1000; view 2's frame
        moved rigidly: the same verdict, the alternative moved with it."""
        sim, res = held
        base = res.to_json()["refine"]["precision"]["alternatives"][0]
        mm = CorrespondenceSet(*(RaySet.from_origins(1e3 * v.origins, v.directions)
                                 for v in (sim.corr.view1, sim.corr.view2)))
        got = est.estimate(mm, robust=None, refine=True, seed=0).to_json()
        assert got["determined"] == res.to_json()["determined"]
        (scaled,) = got["refine"]["precision"]["alternatives"]
        np.testing.assert_allclose(scaled["t"], 1e3 * np.array(base["t"]), rtol=1e-6,
                                   atol=1e-6 * 1e3 * np.linalg.norm(base["t"]))
        np.testing.assert_allclose(scaled["R"], base["R"], atol=1e-8)
        Q = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix()
        s = np.array([0.5, 1.0, -2.0])
        moved = CorrespondenceSet(sim.corr.view1, sim.corr.view2.transformed(Q, s))
        got = est.estimate(moved, robust=None, refine=True, seed=0).to_json()
        assert got["determined"] == res.to_json()["determined"]
        (other,) = got["refine"]["precision"]["alternatives"]
        # X2' = Q X2 + s: R' = Q R, t' = Q t + s.
        np.testing.assert_allclose(other["R"], Q @ np.array(base["R"]), atol=1e-8)
        np.testing.assert_allclose(other["t"], Q @ np.array(base["t"]) + s, atol=1e-6)


    @settings(max_examples=3, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(w=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
           s=st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3))
    def test_a_rigid_change_of_view_1_moves_the_alternative(self, held, w, s):
        """X1' = Q X1 + s: the same verdict, the alternative's pose R' = R Q^T,
        t' = t - R' s."""
        sim, res = held
        base = res.to_json()["refine"]["precision"]["alternatives"][0]
        Q, s = Rotation.from_rotvec(w).as_matrix(), np.array(s)
        moved = CorrespondenceSet(sim.corr.view1.transformed(Q, s), sim.corr.view2)
        got = est.estimate(moved, robust=None, refine=True, seed=0).to_json()
        assert got["determined"] == res.to_json()["determined"]
        (other,) = got["refine"]["precision"]["alternatives"]
        R_new = np.array(base["R"]) @ Q.T
        np.testing.assert_allclose(other["R"], R_new, atol=1e-8)
        np.testing.assert_allclose(other["t"], np.array(base["t"]) - R_new @ s, atol=1e-6)
        assert other["sigmas"]["rotation"] == pytest.approx(base["sigmas"]["rotation"],
                                                            rel=1e-4)


def test_a_true_row_that_holds_a_direction_keeps_the_verdict():
    """A spherical-mirror camera at 50 % outliers (seed 3 of the bench): a true row holds
    over half of a direction of the pose. Taken as a wrong match, the rows are explained far
    worse (odds beyond 1 to 20): listed as evidence, the verdict stays determined, and the
    estimate is at the optimum."""
    sim = simulate("axial", n=200, seed=3, noise_deg=BENCH_NOISE_DEG, outliers=0.5)
    res = est.estimate(sim.corr, robust=None, refine=True, seed=0)
    out = res.to_json()
    optimum = rf.refine(sim.corr.subset(np.flatnonzero(sim.inlier)), sim.truth).pose
    assert rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1) <= 1.05 * rotation_error_deg(
        optimum.R_2_1, sim.truth.R_2_1)
    (other,) = out["refine"]["precision"]["alternatives"]
    assert sim.inlier[other["row"]] and other["leverage"] > 0.5
    assert other["log_odds"] < -alt.AS_LIKELY_LOG and other["as_likely"] is False
    assert other["undetermines"] == []
    assert out["determined"] == {"rotation": True, "translation": True, "scale": True}
    assert not any("holds" in w for w in out["warnings"])


def test_no_holding_row_no_alternative():
    """Rows of ordinary leverage (a rig, 30 % outliers): no row holds a direction, nothing
    is asked, the verdict is the precision bounds'."""
    sim = simulate("non_central", n=200, seed=1, noise_deg=BENCH_NOISE_DEG, outliers=0.3)
    out = est.estimate(sim.corr, robust=None, refine=True, seed=0).to_json()
    assert out["refine"]["mixture"]["holding_rows"] == []
    assert "alternatives" not in out["refine"]["precision"]
    assert out["determined"] == {"rotation": True, "translation": True, "scale": True}


class TestApart:
    """:func:`precision.apart`: the step to the other pose in standard deviations along it."""

    def setup_method(self):
        rng = np.random.default_rng(3)
        A = rng.normal(size=(6, 6))
        self.cov = 1e-6 * (A @ A.T + 0.5 * np.eye(6))
        self.pose = Pose(Rotation.from_rotvec([0.1, 0.2, -0.3]).as_matrix(),
                         np.array([1.0, 0.2, -0.1]))
        self.c1, self.c2 = np.array([0.1, 0.0, 0.2]), np.array([-0.2, 0.1, 0.0])

    def test_rotation_step_in_sigmas(self):
        u = np.array([0.6, 0.0, 0.8])
        std = np.sqrt(u @ self.cov[:3, :3] @ u)
        other = Pose(Rotation.from_rotvec(2.5 * std * u).as_matrix() @ self.pose.R_2_1,
                     self.pose.t_2_1)
        got = precision.apart(self.pose, other, self.cov, self.c1, self.c2)
        assert got["rotation"] == pytest.approx(2.5, rel=1e-5)

    def test_scale_and_translation_steps_in_sigmas(self):
        d, C_d = precision.displacement(self.pose, self.cov, self.c1, self.c2)
        u = d / np.linalg.norm(d)
        v = np.cross(u, [0.0, 0.0, 1.0])
        v /= np.linalg.norm(v)
        along = Pose(self.pose.R_2_1, self.pose.t_2_1 + 3.0 * np.sqrt(u @ C_d @ u) * u)
        across = Pose(self.pose.R_2_1, self.pose.t_2_1 + 1.5 * np.sqrt(v @ C_d @ v) * v)
        a = precision.apart(self.pose, along, self.cov, self.c1, self.c2)
        b = precision.apart(self.pose, across, self.cov, self.c1, self.c2)
        assert a["scale"] == pytest.approx(3.0, rel=1e-9) and a["translation"] < 1e-6
        assert b["translation"] == pytest.approx(1.5, rel=1e-9) and b["scale"] < 1e-6
        assert a["rotation"] < 1e-6 and b["rotation"] < 1e-6     # the same rotation


def test_explained_cost_caps_each_row_at_its_bound():
    """Each row costs min(r^2, bound^2) / (2 sigma^2): a row far beyond its bound costs the
    bound, whatever its residual."""
    sim = simulate("non_central", n=50, seed=2, noise_deg=0.1)
    rays = raypairs.RayPairs.from_correspondences(sim.corr)
    r = raypairs.ray_residuals(rays, sim.truth.R_2_1, sim.truth.t_2_1, "angular").reshape(-1)
    sigma = float(np.std(r))
    bound = np.full(len(r), 2.0 * sigma)
    want = 0.5 * np.sum(np.minimum(r ** 2, (2.0 * sigma) ** 2)) / sigma ** 2
    got = alt.explained_cost(rays, sim.truth, "angular", sigma, bound)
    assert got == pytest.approx(want, rel=1e-12)
    assert got < 0.5 * np.sum(r ** 2) / sigma ** 2
