"""``gencam classify``: JSON keys and values from CSV / HDF5 / stdin, --view, --group, --tol,
-o, and bad input (one line on stderr naming the file, exit 2, no traceback)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from gencam_cli import classes, io
from gencam_cli.cli import main
from gencam_cli.rays import CorrespondenceSet, RaySet
from gencam_cli.simulate import simulate, simulate_rays
from _cli import one_line_error


def run(*args, input=None):
    return CliRunner().invoke(main, ["classify", *map(str, args)], input=input)


def ok_json(result):
    assert result.exit_code == 0, (result.exit_code, result.output)
    assert result.stderr == ""
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def axial_rays():
    return simulate_rays("axial", 200, seed=2)


def test_csv_gives_the_library_result(tmp_path, axial_rays):
    rays, cam = axial_rays
    path = tmp_path / "rays.csv"
    io.write_rays(str(path), rays)
    out = ok_json(run(path))
    expected = json.loads(json.dumps(classes.classify(io.read_rays(str(path))).to_json()))
    assert out == expected
    assert out["class"] == "axial" and out["n_rays"] == 200 and out["null_dim"] == 1
    axis = out["axis"]
    u = np.asarray(cam.primitives["axis"]["direction"])
    assert np.linalg.norm(np.cross(axis["direction"], u)) < 1e-9
    assert set(out["residuals"]) == set(classes.CANDIDATES) | {"linear_complex"}
    assert out["tol_default"] is True


def test_stdin_and_output_file(tmp_path, axial_rays):
    rays, _ = axial_rays
    csv = tmp_path / "rays.csv"
    io.write_rays(str(csv), rays, form="plucker")
    out_path = tmp_path / "out.json"
    result = run("-", "-o", out_path, input=csv.read_text())
    assert result.exit_code == 0 and result.stdout == ""
    assert json.loads(out_path.read_text())["class"] == "axial"


def test_correspondences_give_view_1_unless_view_2(tmp_path):
    sim = simulate("central", "x_slit", n=120, seed=4)
    h5 = tmp_path / "pair.h5"
    io.write_correspondences(str(h5), sim.corr, group="pair0")
    assert ok_json(run(h5, "--group", "pair0"))["class"] == "central"
    assert ok_json(run(f"{h5}:/pair0", "--view", "2"))["class"] == "x_slit"
    csv = tmp_path / "pair.csv"
    io.write_correspondences(str(csv), sim.corr)
    assert ok_json(run(csv, "--view", "2"))["class"] == "x_slit"


def test_two_different_groups_are_a_usage_error_the_same_one_twice_is_not(tmp_path):
    """RAYS naming one group and an absolute --group another: exit 2, rather than --group
    silently winning; the same group (however spelt) and a relative --group still read."""
    h5 = tmp_path / "two.h5"
    io.write_correspondences(str(h5), simulate("central", n=40, seed=6).corr, group="seq0/p0")
    io.write_correspondences(str(h5), simulate("axial", n=40, seed=7).corr, group="seq1/p1")
    one_line_error(run(f"{h5}:/seq0/p0", "--group", "/seq1/p1"), f"{h5}: two groups given",
                   "/seq0/p0", "--group /seq1/p1")
    assert ok_json(run(f"{h5}:/seq0/p0", "--group", "/seq0/p0/"))["class"] == "central"
    assert ok_json(run(f"{h5}:/seq1", "--group", "p1"))["class"] == "axial"
    assert ok_json(run(h5, "--group", "/seq1/p1"))["class"] == "axial"


def test_tol_decides_on_noisy_rays(tmp_path):
    rays, _ = simulate_rays("central", 300, seed=5, noise=1e-3)
    path = tmp_path / "noisy.csv"
    io.write_rays(str(path), rays)
    out = ok_json(run(path, "--tol", 5e-3))
    assert out["class"] == "central" and out["tol"] == 5e-3 and out["tol_default"] is False
    assert ok_json(run(path))["class"] == "non_central"


def test_linear_complex_is_flagged(tmp_path):
    rays, _ = simulate_rays("linear_complex", 100, seed=1)
    path = tmp_path / "helix.csv"
    io.write_rays(str(path), rays)
    out = ok_json(run(path))
    assert out["class"] == "non_central" and out["linear_complex"] is True
    assert len(out["complex"]) == 6 and out["basis_dim"] == 5


def test_degenerate_rows_have_no_canonical_frame(tmp_path):
    rays, _ = simulate_rays("central_1d", 50, seed=1)
    path = tmp_path / "line.csv"
    io.write_rays(str(path), rays)
    out = ok_json(run(path))
    assert out["class"] == "central_1d" and "canonical_frame" not in out
    assert {"center", "plane"} <= set(out)


def test_one_ray_is_refused_naming_the_file(tmp_path):
    path = tmp_path / "one.csv"
    io.write_rays(str(path), RaySet.from_origins([[0, 0, 0.0]], [[0, 0, 1.0]]))
    one_line_error(run(path), "one.csv", "at least 2")


def test_nan_is_refused_naming_the_file(tmp_path):
    path = tmp_path / "nan.csv"
    path.write_text("ox,oy,oz,dx,dy,dz\n0,0,0,0,0,1\n1,0,0,nan,0,1\n0,1,0,0,1,1\n")
    one_line_error(run(path), "nan.csv")


def test_bad_options_exit_2(tmp_path, axial_rays):
    path = tmp_path / "rays.csv"
    io.write_rays(str(path), axial_rays[0])
    one_line_error(run(path, "--tol", -1), "--tol", "not in the range")
    assert run(path, "--view", 3).exit_code == 2
    one_line_error(run(tmp_path / "missing.csv"), "missing.csv")


def test_human_table_lists_every_candidate(capsys, axial_rays):
    from gencam_cli.cli import classify as cli_classify
    out = json.loads(json.dumps(classes.classify(axial_rays[0]).to_json()))
    cli_classify._print_table(out)
    err = capsys.readouterr().err
    assert "class: axial" in err
    for name in classes.CANDIDATES:
        assert name in err


def test_full_residuals_flag(tmp_path, monkeypatch):
    monkeypatch.setattr(classes.candidates, "FIT_SAMPLE", 300)
    rays, _ = simulate_rays("central", 2000, seed=3)
    path = tmp_path / "big.csv"
    io.write_rays(str(path), rays)
    quick, full = ok_json(run(path)), ok_json(run(path, "--full-residuals"))
    assert quick["class"] == full["class"] == "central"
    assert any("n_rays" in r for r in quick["residuals"].values())
    assert not any("n_rays" in r for r in full["residuals"].values())


def test_noisy_push_broom_at_a_tolerance_above_its_noise(tmp_path):
    """1 mm and 0.057 deg of noise, --tol 1 cm: the slit at infinity's angle (1e-3 rad) is
    within tol / lever, so the class is x_slit_infinite, not axial."""
    rays, _ = simulate_rays("x_slit_infinite", 300, seed=305, noise=1e-3, noise_deg=0.057)
    path = tmp_path / "pushbroom.csv"
    io.write_rays(str(path), rays)
    out = ok_json(run(path, "--tol", "0.01"))
    assert out["class"] == "x_slit_infinite"
    assert out["lever"] == pytest.approx(out["extent"])
    assert out["residuals"]["x_slit_infinite"]["rms"] <= 0.01
