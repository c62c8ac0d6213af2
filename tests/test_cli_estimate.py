"""``gencam estimate``: JSON on stdout, files and stdin, forced and mixed models, classify
files, exit codes and one-line errors."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from gencam_cli import classes, io, simulate
from gencam_cli.cli import main


def run(*args, input=None):
    return CliRunner().invoke(main, ["estimate", *[str(a) for a in args]], input=input)


def angle_deg(R, R_true):
    return np.degrees(np.linalg.norm(Rotation.from_matrix(np.asarray(R) @ R_true.T).as_rotvec()))


@pytest.fixture(scope="module")
def axial_h5(tmp_path_factory):
    sim = simulate.simulate("axial", n=120, seed=1)
    path = tmp_path_factory.mktemp("est") / "axial.h5"
    io.write_correspondences(str(path), sim.corr)
    return path, sim


def test_estimate_hdf5_prints_the_contract_keys(axial_h5):
    path, sim = axial_h5
    result = run(path)
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["model"] == {"view1": "axial", "view2": "axial"}
    assert out["determined"] == {"rotation": True, "translation": True, "scale": True}
    assert angle_deg(out["R"], sim.truth.R_2_1) < 1e-8
    np.testing.assert_allclose(out["t"], sim.truth.t_2_1, atol=1e-8)
    assert out["n_correspondences"] == 120 and out["n_min"] == 16
    assert out["essential"]["shape"] == [5, 5]
    assert out["essential"]["rows"] == ["a1", "a2", "a3", "b1", "b2"]
    assert np.asarray(out["essential"]["matrix"])[3:, 3:] == pytest.approx(np.zeros((2, 2)))
    assert out["frames"]["view1"]["class"] == "axial"
    assert out["linear_system"]["unknowns"] == 17 and out["linear_system"]["null_dim"] == 1
    assert out["residuals"]["distance"]["max"] < 1e-9
    assert result.stderr == ""


def test_stdin_csv_and_output_file(tmp_path):
    sim = simulate.simulate("central", n=40, seed=2)
    csv = tmp_path / "c.csv"
    io.write_correspondences(str(csv), sim.corr)
    out_path = tmp_path / "pose.json"
    result = run("-", "-o", out_path, input=csv.read_text())
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    out = json.loads(out_path.read_text())
    assert out["determined"] == {"rotation": True, "translation": True, "scale": False}
    assert angle_deg(out["R"], sim.truth.R_2_1) < 1e-8
    # A POSE.json for check: the estimate result is one.
    assert io.read_pose(str(out_path)).R_2_1.shape == (3, 3)


def test_mixed_pair_with_forced_models(tmp_path):
    sim = simulate.simulate("central", "axial", n=60, seed=3)
    path = tmp_path / "mixed.h5"
    io.write_correspondences(str(path), sim.corr)
    result = run(path, "--model1", "central", "--model2", "axial")
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["model"] == {"view1": "central", "view2": "axial"}
    assert out["essential"]["shape"] == [5, 3] and out["n_min"] == 14
    assert angle_deg(out["R"], sim.truth.R_2_1) < 1e-8


def test_classify_files_give_the_views_classes(tmp_path):
    sim = simulate.simulate("x_slit", n=80, seed=4)
    path = tmp_path / "xs.h5"
    io.write_correspondences(str(path), sim.corr)
    cam = tmp_path / "cam.json"
    # A classify result of the whole camera (many rays), in its own frame: both views.
    rays = sim.camera1.sample_rays(500, np.random.default_rng(0))
    cam.write_text(json.dumps(classes.classify(rays).to_json()))
    result = run(path, "--classify1", cam)
    assert result.exit_code == 0, result.stderr
    out = json.loads(result.stdout)
    assert out["model"] == {"view1": "x_slit", "view2": "x_slit"}
    assert angle_deg(out["R"], sim.truth.R_2_1) < 1e-8


def test_too_few_correspondences_exit_2_naming_the_file(tmp_path):
    sim = simulate.simulate("non_central", n=10, seed=5)
    path = tmp_path / "few.csv"
    io.write_correspondences(str(path), sim.corr)
    result = run(path, "--model", "non_central")
    assert result.exit_code == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "few.csv" in lines[0]
    assert "model non_central needs at least 17 correspondences, got 10" in lines[0]


def test_strict_on_a_model_more_general_than_the_data_exits_1_with_the_result(tmp_path):
    sim = simulate.simulate("central", n=50, seed=6)
    path = tmp_path / "c.h5"
    io.write_correspondences(str(path), sim.corr)
    loose = run(path, "--model", "non_central")
    assert loose.exit_code == 0
    assert "more general than the data" in loose.stderr
    assert json.loads(loose.stdout)["model"] == {"view1": "central", "view2": "central"}
    strict = run(path, "--model", "non_central", "--strict")
    assert strict.exit_code == 1
    assert json.loads(strict.stdout)["model"]["view1"] == "central"
    assert strict.stderr.strip().splitlines()[-1].startswith("gencam: error:")


def test_bad_classify_file_and_conflicting_options_exit_2(tmp_path, axial_h5):
    path, _ = axial_h5
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"class": "single_ray"}))
    result = run(path, "--classify1", bad)
    assert result.exit_code == 2 and "bad.json" in result.stderr
    assert "degenerate" in result.stderr and "Traceback" not in result.stderr
    missing = tmp_path / "axis.json"
    missing.write_text(json.dumps({"class": "axial"}))
    result = run(path, "--classify1", missing)
    assert result.exit_code == 2 and "missing axis" in result.stderr
    result = run(path, "--classify1", bad, "--model", "axial")
    assert result.exit_code == 2


def test_missing_file_exit_2(tmp_path):
    result = run(tmp_path / "nope.h5")
    assert result.exit_code == 2 and "nope.h5" in result.stderr


@pytest.mark.parametrize("name, args, says", [
    ("central_planar.csv", [], "the data do not determine"),
    ("central_1d_exact.csv", ["--model", "central"], "the data do not determine"),
    ("central_exact.csv", ["--model", "non_central"], "model non_central is more general"),
])
def test_strict_errors_name_the_file_once(name, args, says, monkeypatch):
    """A --strict failure's stderr line starts with the input, as every other error does, even
    when the estimator's message does not carry it (and without doubling it when it does)."""
    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    path = f"sample_data/{name}"
    result = run(path, *args, "--strict")
    assert result.exit_code == 1
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith(f"gencam: error: {path}: {says}"), line
    assert line.count(path) == 1, line
    assert json.loads(result.stdout)["input"] == path
