"""``gencam check``: exit status by limits, JSON keys, --pose truth / file / stdin, --per-ray,
and bad poses (one line on stderr, exit 2, no traceback)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from gencam_cli import io, residuals
from gencam_cli.cli import main
from gencam_cli.rays import CorrespondenceSet
from gencam_cli.simulate import simulate
from _cli import one_line_error

N = 150


@pytest.fixture(scope="module")
def noisy():
    """A non-central set with ~1e-3 ray noise and its truth."""
    return simulate("non_central", n=N, noise=1e-3, seed=11).corr


@pytest.fixture()
def files(tmp_path, noisy):
    """The set as HDF5 (truth group), as CSV (with NAME.truth.json) and the truth as a
    POSE.json; also a CSV without truth."""
    h5, csv, bare = tmp_path / "pair.h5", tmp_path / "pair.csv", tmp_path / "bare.csv"
    io.write_correspondences(str(h5), noisy)
    io.write_correspondences(str(csv), noisy)
    io.write_correspondences(str(bare), CorrespondenceSet(noisy.view1, noisy.view2))
    pose = tmp_path / "pose.json"
    pose.write_text(json.dumps(noisy.truth.to_json()))
    return {"h5": str(h5), "csv": str(csv), "bare": str(bare), "pose": str(pose),
            "dir": tmp_path}


def run(*args, input=None):
    return CliRunner().invoke(main, ["check", *map(str, args)], input=input)


def expected(noisy, **limits):
    return residuals.check(noisy, noisy.truth, **limits)


class TestVerdict:
    def test_truth_within_limits_exits_0(self, files, noisy):
        res = residuals.residuals(noisy, noisy.truth)
        limit = float(res.distance.max()) * 1.01
        result = run(files["h5"], "--pose", "truth", "--max-distance", limit)
        assert result.exit_code == 0, result.output
        out = json.loads(result.stdout)
        assert out["pass"] is True and out["input"] == files["h5"]
        assert out["pose_source"] == "truth"
        # CONVENTIONS' keys
        assert {"rms", "median", "max"} <= set(out["distance"])
        assert out["distance"] == expected(noisy)["distance"]
        assert out["limits"]["max_distance"]["within"] == N

    def test_over_a_limit_exits_1_and_still_prints(self, files, noisy):
        res = residuals.residuals(noisy, noisy.truth)
        median = float(np.median(res.distance))
        result = run(files["csv"], "--pose", "truth", "--max-distance", median,
                     "--max-angle", 90)
        assert result.exit_code == 1
        out = json.loads(result.stdout)
        assert out["pass"] is False
        assert out["limits"]["max_angle_deg"]["pass"] is True
        over = N - out["limits"]["max_distance"]["within"]
        assert over == np.count_nonzero(res.distance > median)
        line, = result.stderr.strip().splitlines()
        assert line.startswith("gencam: check failed: ") and f"{over} of {N} over" in line

    @pytest.mark.parametrize("option,key", [("--max-rms", "max_rms"),
                                            ("--max-rms-angle", "max_rms_angle_deg")])
    def test_rms_limits(self, files, noisy, option, key):
        stats = expected(noisy)
        rms = stats["distance" if key == "max_rms" else "angle_deg"]["rms"]
        assert run(files["h5"], "--pose", "truth", option, 1.01 * rms).exit_code == 0
        result = run(files["h5"], "--pose", "truth", option, 0.99 * rms)
        assert result.exit_code == 1
        assert json.loads(result.stdout)["limits"][key]["pass"] is False

    def test_min_inliers(self, files, noisy):
        res = residuals.residuals(noisy, noisy.truth)
        limit = float(np.quantile(res.angle_deg, 0.9))
        share = np.count_nonzero(res.angle_deg <= limit) / N
        args = [files["h5"], "--pose", "truth", "--max-angle", limit]
        assert run(*args).exit_code == 1
        result = run(*args, "--min-inliers", share)
        assert result.exit_code == 0, result.output
        assert json.loads(result.stdout)["limits"]["min_inliers"]["value"] == share
        assert run(*args, "--min-inliers", share + 0.02).exit_code == 1
        one_line_error(run(files["h5"], "--pose", "truth", "--min-inliers", 0.5),
                       "min_inliers needs a per-correspondence limit")

    def test_no_limit_passes(self, files):
        result = run(files["h5"], "--pose", "truth")
        assert result.exit_code == 0 and json.loads(result.stdout)["pass"] is True

    def test_output_file(self, files, noisy):
        out = files["dir"] / "check.json"
        result = run(files["h5"], "--pose", "truth", "-o", out)
        assert result.exit_code == 0 and result.stdout == ""
        assert json.loads(out.read_text())["angle_deg"] == expected(noisy)["angle_deg"]


class TestPoses:
    def test_pose_file_equals_truth(self, files):
        a = json.loads(run(files["h5"], "--pose", "truth").stdout)
        b = json.loads(run(files["h5"], "--pose", files["pose"]).stdout)
        assert b["pose_source"] == files["pose"]
        del a["pose_source"], b["pose_source"]
        assert a == b

    def test_pose_on_stdin(self, files, noisy):
        pose = json.dumps({**noisy.truth.to_json(), "model": {"view1": "non_central"}})
        result = run(files["h5"], "--pose", "-", "--max-angle", 90, input=pose)
        assert result.exit_code == 0, result.output
        assert json.loads(result.stdout)["angle_deg"] == expected(noisy)["angle_deg"]

    def test_correspondences_on_stdin(self, files, noisy):
        with open(files["csv"]) as f:
            text = f.read()
        result = run("-", "--pose", files["pose"], input=text)
        assert result.exit_code == 0, result.output
        assert json.loads(result.stdout)["distance"] == expected(noisy)["distance"]

    def test_both_on_stdin_is_usage_error(self, files):
        one_line_error(run("-", "--pose", "-", input="{}"), "both read standard input")

    def test_undetermined_scale(self, files, noisy):
        t = noisy.truth.t_2_1
        pose = files["dir"] / "central.json"
        pose.write_text(json.dumps({"R": noisy.truth.R_2_1.tolist(),
                                    "t": (t / np.linalg.norm(t)).tolist(),
                                    "determined": {"rotation": True, "translation": True,
                                                   "scale": False}}))
        result = run(files["h5"], "--pose", pose, "--max-angle", 90)
        assert result.exit_code == 0, result.output
        out = json.loads(result.stdout)
        assert out["distance"] is None and out["determined"]["scale"] is False
        assert "undetermined" in out["notes"][0]
        one_line_error(run(files["h5"], "--pose", pose, "--max-distance", 1),
                       "scale is undetermined", "max-angle")


class TestPerRay:
    def test_table(self, files, noisy):
        res = residuals.residuals(noisy, noisy.truth)
        d, a = float(np.median(res.distance)), float(np.median(res.angle_deg))
        path = files["dir"] / "rays.csv"
        result = run(files["h5"], "--pose", "truth", "--max-distance", d, "--max-angle", a,
                     "--per-ray", path)
        assert result.exit_code == 1
        with open(path) as f:
            header = f.readline().strip().split(",")
        table = np.loadtxt(path, delimiter=",", skiprows=1)
        assert header == ["index", "algebraic", "distance", "angle1_deg", "angle2_deg",
                          "angle_deg", "at_infinity", "behind", "inlier"]
        assert table.shape == (N, 9)
        np.testing.assert_array_equal(table[:, 0], np.arange(N))
        np.testing.assert_allclose(table[:, 2], res.distance, rtol=1e-9)
        np.testing.assert_allclose(table[:, 5], res.angle_deg, rtol=1e-9)
        inlier = (res.distance <= d) & (res.angle_deg <= a)
        np.testing.assert_array_equal(table[:, 8], inlier)
        assert json.loads(result.stdout)["inliers"] == inlier.sum()

    def test_per_ray_to_stdout_needs_output_file(self, files):
        one_line_error(run(files["h5"], "--pose", "truth", "--per-ray", "-"), "-o FILE")


def bad_pose(tmp_path, obj, name="bad.json"):
    path = tmp_path / name
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return str(path)


class TestBadInput:
    R = np.eye(3).tolist()

    @pytest.mark.parametrize("obj,words", [
        ({"t": [0, 0, 1]}, ["bad.json", "'R'"]),
        ({"R": np.eye(3).tolist()}, ["bad.json", "'t'"]),
        ({"R": (2 * np.eye(3)).tolist(), "t": [0, 0, 1]}, ["bad.json", "not a rotation"]),
        ({"R": np.diag([1.0, 1.0, -1.0]).tolist(), "t": [0, 0, 1]}, ["bad.json", "det"]),
        ({"R": [[1, 0], [0, 1]], "t": [0, 0, 1]}, ["bad.json", "shape"]),
        ({"R": np.eye(3).tolist(), "t": [0, 1]}, ["bad.json", "shape"]),
        ({"R": np.eye(3).tolist(), "t": [0, 0, 1], "determined": True},
         ["bad.json", "determined"]),
        ("not json", ["bad.json", "JSON"]),
    ])
    def test_bad_pose_file(self, files, obj, words):
        one_line_error(run(files["h5"], "--pose", bad_pose(files["dir"], obj)), *words)

    def test_missing_pose_file(self, files):
        one_line_error(run(files["h5"], "--pose", files["dir"] / "none.json"), "none.json")

    def test_no_truth(self, files):
        one_line_error(run(files["bare"], "--pose", "truth"), "bare.csv", "no truth")

    def test_missing_correspondences(self, files):
        one_line_error(run(files["dir"] / "none.csv", "--pose", "truth"), "none.csv")

    def test_negative_limit(self, files):
        one_line_error(run(files["h5"], "--pose", "truth", "--max-angle", -1), "--max-angle")

    def test_a_failed_estimate_on_stdin_says_so(self, tmp_path):
        """The record of an estimate that failed has no R and t but its "error": check says
        that the estimate failed, and why, rather than that the JSON lacks a key."""
        sim = simulate("central_1d", n=30, seed=12)
        path = tmp_path / "line.csv"
        io.write_correspondences(str(path), sim.corr)
        estimate = CliRunner().invoke(main, ["estimate", str(path)])
        assert estimate.exit_code != 0 and "R" not in json.loads(estimate.stdout)
        error = json.loads(estimate.stdout)["error"]
        one_line_error(run(path, "--pose", "-", input=estimate.stdout),
                       f"<stdin>: no pose: its estimate failed ({error})")
        pose = bad_pose(tmp_path, estimate.stdout, name="failed.json")
        one_line_error(run(path, "--pose", pose), "failed.json: no pose: its estimate failed")
