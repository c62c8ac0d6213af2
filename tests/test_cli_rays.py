"""``gencam rays``: the real stereo data's corners + calibration give its pair files' rays,
the calibrated samples give their truth through estimate and check, the JSON states frames and
classes, and bad calibrations or pixels give exit 2 with one line naming the file."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from gencam_cli import calibration, classes, io, pixels, sample_calibrated
from gencam_cli.cli import main
from _cli import one_line_error

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real_stereo"
SAMPLES = ROOT / "sample_data" / "calibrated"
FISHEYE = SAMPLES / "fisheye_rig"
TABLE = SAMPLES / "ray_table"

real_data = pytest.mark.skipif(not (REAL / "corners.csv").exists(),
                               reason=f"real stereo data not found at {REAL}")


def run(*args, input=None):
    return CliRunner().invoke(main, ["rays", *map(str, args)], input=input)


def ok_json(result):
    assert result.exit_code == 0, (result.exit_code, result.output)
    return json.loads(result.stdout)


def unit(d):
    return d / np.linalg.norm(d, axis=1, keepdims=True)


# corners.csv holds u, v to 6 decimals (0.5e-6 px of rounding, 1e-9 of a 535 px focal length),
# the pair files come from the unrounded corners: rays agree to that, not to rounding.
REAL_TOL = 1e-9


@real_data
@pytest.mark.parametrize("combine", ["all", "cross", "same"])
def test_real_stereo_corners_give_the_pair_files_rays(combine):
    rig = calibration.read_calibration(str(REAL / "calibration.json"))
    for pair in sorted(REAL.glob(f"pair_*_{combine}.csv")):
        f1, f2 = (int(x) for x in pair.name.split("_")[1:3])
        got = pixels.table_rays(rig, str(REAL / "corners.csv"), (f1, f2), combine)
        ref = io.read_correspondences(str(pair))
        assert len(got) == len(ref), pair.name
        for g, r in ((got.view1, ref.view1), (got.view2, ref.view2)):
            assert np.array_equal(g.camera, r.camera), pair.name
            assert np.abs(g.origins - r.origins).max() < 1e-12, pair.name
            assert np.abs(unit(g.directions) - unit(r.directions)).max() < REAL_TOL, pair.name


@real_data
def test_real_stereo_estimate_matches_the_pair_file(tmp_path):
    out = tmp_path / "pair.csv"
    summary = ok_json(run(REAL / "calibration.json", REAL / "corners.csv", "--frames", "4,5",
                          "-o", out))
    assert summary["n"] == 216 and summary["pixels"]["layout"] == "per-view table"
    assert summary["classify"]["view1"]["class"] == "axial"      # two pinholes: axial
    assert "camera 0 (left)" in summary["frames"]["rig"]
    right = summary["cameras"][1]
    assert np.allclose(right["t_rig_cam"],
                       json.loads((REAL / "calibration.json").read_text())["right_centre_in_rig"],
                       atol=1e-12)
    est = [json.loads(CliRunner().invoke(main, ["estimate", str(p)]).stdout)
           for p in (out, REAL / "pair_04_05_all.csv")]
    assert est[0]["model"] == est[1]["model"] and est[0]["determined"] == est[1]["determined"]
    assert np.abs(np.subtract(est[0]["R"], est[1]["R"])).max() < 1e-6
    assert np.abs(np.subtract(est[0]["t"], est[1]["t"])).max() < 1e-6


def _estimate_and_check(pairs):
    est = CliRunner().invoke(main, ["estimate", str(pairs)])
    assert est.exit_code == 0, est.output
    check = CliRunner().invoke(main, ["check", str(pairs), "--pose", "truth"])
    return json.loads(est.stdout), json.loads(check.stdout)


def test_fisheye_rig_sample_from_kalibr_to_its_truth(tmp_path):
    out = tmp_path / "pairs.h5"
    summary = ok_json(run(FISHEYE / "camchain.yaml", FISHEYE / "matches.csv", "-o", out))
    assert summary["calibration"]["format"] == "kalibr"
    assert [c["model"] for c in summary["cameras"]] == ["kannala_brandt"] * 2
    assert summary["classify"]["view1"]["class"] == "axial"
    assert summary["frames"]["rig"].startswith("cam0 of")
    truth = io.read_pose(str(FISHEYE / "matches.truth.json"))
    est, check = _estimate_and_check(out)
    assert np.abs(np.array(est["R"]) - truth.R_2_1).max() < 1e-9
    assert np.abs(np.array(est["t"]) - truth.t_2_1).max() < 1e-9
    assert check["angle_deg"]["max"] < 1e-9                   # noise-free pixels


def test_ray_table_sample_classifies_and_gives_its_truth(tmp_path):
    table = CliRunner().invoke(main, ["classify", str(TABLE / "table.h5")])
    assert json.loads(table.stdout)["class"] == "non_central"
    out = tmp_path / "pairs.csv"
    summary = ok_json(run(TABLE / "calibration.json", TABLE / "matches.csv", "-o", out))
    assert summary["cameras"][0]["model"] == "ray_table" and summary["frames"]["units"] == "m"
    assert (tmp_path / "pairs.truth.json").exists()
    est, check = _estimate_and_check(out)
    truth = io.read_pose(str(TABLE / "matches.truth.json"))
    assert np.abs(np.array(est["R"]) - truth.R_2_1).max() < 1e-9
    assert check["angle_deg"]["max"] < 1e-9


def test_samples_regenerate(tmp_path):
    written = sample_calibrated.write_all(str(tmp_path))
    for path in written:
        rel = os.path.relpath(path, tmp_path)
        if path.endswith(".csv"):
            new = np.loadtxt(path, delimiter=",", skiprows=1)
            old = np.loadtxt(SAMPLES / rel, delimiter=",", skiprows=1)
            assert new.shape == old.shape and np.abs(new - old).max() < 1e-9, rel
        elif path.endswith(".h5"):
            new = calibration.read_ray_table(path)
            old = calibration.read_ray_table(str(SAMPLES / rel))
            assert np.abs(new.directions - old.directions).max() < 1e-12, rel
        elif not path.endswith(".json"):
            assert (SAMPLES / rel).read_text() == Path(path).read_text(), rel


def test_single_view_rays_to_stdout(tmp_path):
    px = tmp_path / "px.csv"
    px.write_text("u,v,camera\n100,200,0\n400.5,300.25,1\n10,20,1\n")
    result = run(FISHEYE / "camchain.yaml", px, "--rays", "-o", "-")
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("ox,oy,oz,dx,dy,dz,camera\n")    # no JSON on stdout
    out = tmp_path / "rays.csv"
    summary = ok_json(run(FISHEYE / "camchain.yaml", px, "--rays", "-o", out))
    assert summary["kind"] == "rays" and summary["n"] == 3
    rays = io.read_rays(str(out))
    assert rays.camera.tolist() == [0, 1, 1]
    rig = calibration.read_calibration(str(FISHEYE / "camchain.yaml"))
    assert np.abs(rays.origins[1] - rig.cameras[1].t_rig_cam).max() < 1e-15
    cam1 = rig.cameras[1]
    back = cam1.model.project(((rays.directions[1:]) @ cam1.R_rig_cam))
    assert np.abs(back - [[400.5, 300.25], [10, 20]]).max() < 1e-9


def test_pixels_from_stdin(tmp_path):
    out = tmp_path / "pairs.csv"
    text = (FISHEYE / "matches.csv").read_text()
    summary = ok_json(run(FISHEYE / "camchain.yaml", "-", "-o", out, input=text))
    assert summary["n"] == 200 and summary["pixels"]["layout"] == "pairs"
    result = run(FISHEYE / "camchain.yaml", "-", "-o", out, input="u1,v1,u2,v2\n1,2,900,3\n")
    one_line_error(result, "<stdin>: line 2", "camera cam0", "outside the 800 x 800 image")


def test_pixel_pairs_default_to_the_first_camera_and_plucker_form(tmp_path):
    calib = tmp_path / "mono.json"
    calib.write_text(json.dumps({"camera_matrix": [[500, 0, 320], [0, 500, 240], [0, 0, 1]],
                                 "distortion_coefficients": [-0.1, 0.01, 0, 0, 0],
                                 "image_size": [640, 480]}))
    px = tmp_path / "px.csv"
    rng = np.random.default_rng(0)
    np.savetxt(px, rng.uniform([0, 0, 0, 0], [639, 479, 639, 479], (20, 4)), delimiter=",",
               header="u1,v1,u2,v2", comments="")
    out = tmp_path / "pairs.csv"
    summary = ok_json(run(calib, px, "--form", "plucker", "-o", out))
    assert summary["classify"]["view1"]["class"] == "central"
    assert out.read_text().startswith("ax1,ay1,az1,bx1,by1,bz1,ax2")
    assert len(io.read_correspondences(str(out))) == 20


def _mono(tmp_path, **extra):
    d = {"camera_matrix": [[500, 0, 320], [0, 500, 240], [0, 0, 1]],
         "distortion_coefficients": [-0.5, 0, 0, 0], "image_size": [640, 480], **extra}
    path = tmp_path / "mono.json"
    path.write_text(json.dumps(d))
    return path


def _pixels(tmp_path, text):
    path = tmp_path / "px.csv"
    path.write_text(text)
    return path


def test_pixel_outside_the_image_names_the_line_camera_and_calibration(tmp_path):
    px = _pixels(tmp_path, "u1,v1,u2,v2\n10,10,20,20\n# a comment\n10,10,650,20\n")
    calib = _mono(tmp_path, distortion_coefficients=[-0.1, 0, 0, 0])
    result = run(calib, px, "-o", tmp_path / "out.h5")
    one_line_error(result, "px.csv: line 4", "camera 0", "mono.json", "(650, 20)",
                   "outside the 640 x 480 image")
    assert not (tmp_path / "out.h5").exists()                       # nothing half-written


def test_pixel_outside_the_model_field(tmp_path):
    # k1 = -0.5 folds at a distorted radius 0.544 (272 px at f = 500): the image corner
    # (r = 400 px) has no ray.
    px = _pixels(tmp_path, "u,v\n320,240\n639,479\n")
    result = run(_mono(tmp_path), px, "--rays", "-o", tmp_path / "out.csv")
    one_line_error(result, "px.csv: line 3", "camera 0", "valid field")


@pytest.mark.parametrize("calib_text, words", [
    ('{"camera_matrix": [[500, 0, 320], [0, 500, 240]]}', ["camera_matrix", "shape (3, 3)"]),
    ('{"K_left": [[500, 0, 320], [0, 500, 240], [0, 0, 1]], "K_right": '
     '[[500, 0, 320], [0, 500, 240], [0, 0, 1]], "dist_left": [0, 0, 0, 0]}',
     ["R_left_to_right", "missing"]),
    ('{"cameras": [{"model": "fisheye62", "K": []}]}', ["camera 0", "key model", "fisheye62"]),
    ('{"distortion_coefficients": [0, 0, 0, 0]}', ["camera_matrix", "missing"]),
])
def test_bad_calibration_gives_exit_2_naming_file_and_key(tmp_path, calib_text, words):
    calib = tmp_path / "bad.json"
    calib.write_text(calib_text)
    px = _pixels(tmp_path, "u1,v1,u2,v2\n10,10,20,20\n")
    one_line_error(run(calib, px, "-o", tmp_path / "o.h5"), "bad.json", *words)


def test_bad_pixel_files_and_options(tmp_path):
    calib = _mono(tmp_path, distortion_coefficients=[])
    one_line_error(run(calib, _pixels(tmp_path, "x,y\n1,2\n"), "-o", tmp_path / "o.h5"),
                   "px.csv", "missing columns u1,v1,u2,v2")
    one_line_error(run(calib, _pixels(tmp_path, "u1,v1,u2,v2,cam1,cam2\n1,2,3,4,0,5\n"),
                       "-o", tmp_path / "o.h5"), "px.csv: line 2", "camera 5 is not in",
                   "mono.json")
    table = _pixels(tmp_path, "frame,camera,point,u,v\n1,0,0,10,10\n2,0,0,20,20\n3,0,0,1,1\n")
    one_line_error(run(calib, table, "-o", tmp_path / "o.h5"), "px.csv", "3 frames",
                   "--frames")
    one_line_error(run(calib, table, "--frames", "1,7", "-o", tmp_path / "o.h5"),
                   "px.csv", "no row of frame 7")
    one_line_error(run(calib, table, "--frames", "1", "-o", tmp_path / "o.h5"),
                   "--frames: expected 2 integer frame id(s)")
    pairs = _pixels(tmp_path, "u1,v1,u2,v2\n1,2,3,4\n")
    one_line_error(run(calib, pairs, "--frames", "1,2", "-o", tmp_path / "o.h5"),
                   "--frames: applies only to a per-view table", "px.csv")
    one_line_error(run(calib, pairs, "--json", "-"), "--json")


def test_colmap_rig_without_extrinsics_says_so(tmp_path):
    cams = tmp_path / "cameras.txt"
    cams.write_text("1 PINHOLE 640 480 500 500 320 240\n2 PINHOLE 640 480 500 500 320 240\n")
    px = _pixels(tmp_path, "u1,v1,u2,v2,cam1,cam2\n10,10,20,20,1,2\n")
    one_line_error(run(cams, px, "-o", tmp_path / "o.h5"), "cameras.txt", "camera 1",
                   "no pose in the rig", "--rig")


def test_rig_of_collinear_pinholes_is_axial_and_of_three_is_non_central(tmp_path):
    K = [[500, 0, 320], [0, 500, 240], [0, 0, 1]]
    cams = [{"id": k, "model": "opencv_pinhole", "K": K, "t_rig_cam": c}
            for k, c in enumerate([[0, 0, 0], [0.3, 0, 0], [0.6, 0, 0]])]
    calib = tmp_path / "rig.json"
    calib.write_text(json.dumps({"cameras": cams}))
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [639, 479], (30, 2))
    cam = rng.integers(0, 3, 30)
    px = tmp_path / "px.csv"
    px.write_text("u,v,camera\n" + "".join(f"{a:.17g},{b:.17g},{c}\n"
                                          for (a, b), c in zip(uv, cam)))
    summary = ok_json(run(calib, px, "--rays", "-o", tmp_path / "r.csv"))
    assert summary["classify"]["view1"]["class"] == "axial"
    cams[2]["t_rig_cam"] = [0.3, 0.2, 0]
    calib.write_text(json.dumps({"cameras": cams}))
    rays = pixels.view_rays(calibration.read_calibration(str(calib)), str(px))
    assert classes.classify(rays).name == "non_central"


def test_rig_frame_change_and_units_move_the_rays_accordingly(tmp_path):
    """A rigid change of the rig frame moves every ray by it; metres -> millimetres scales the
    origins only (directions are unit vectors)."""
    rng = np.random.default_rng(2)
    K = [[400, 0, 320], [0, 400, 240], [0, 0, 1]]
    R_b_a = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    t_b_a = np.array([1.0, -2.0, 0.5])
    poses = [(np.eye(3), np.zeros(3)),
             (Rotation.from_rotvec([0.0, 0.4, 0.1]).as_matrix(), np.array([0.3, 0.05, 0.0]))]

    def rig_with(transform, scale):
        cams = [{"id": k, "model": "kannala_brandt", "K": K,
                 "distortion": [0.01, -0.002, 0.0005, 0.0],
                 "R_rig_cam": (transform[0] @ R).tolist(),
                 "t_rig_cam": (scale * (transform[0] @ t + transform[1])).tolist()}
                for k, (R, t) in enumerate(poses)]
        path = tmp_path / f"rig{scale}.json"
        path.write_text(json.dumps({"cameras": cams}))
        return calibration.read_calibration(str(path))

    px = tmp_path / "px.csv"
    uv = rng.uniform([0, 0], [639, 479], (40, 2))
    px.write_text("u,v,camera\n" + "".join(f"{a:.17g},{b:.17g},{k % 2}\n"
                                          for k, (a, b) in enumerate(uv)))
    a = pixels.view_rays(rig_with((np.eye(3), np.zeros(3)), 1.0), str(px))
    b = pixels.view_rays(rig_with((R_b_a, t_b_a), 1.0), str(px))
    moved = a.transformed(R_b_a, t_b_a)
    assert np.abs(b.origins - moved.origins).max() < 1e-12
    assert np.abs(b.directions - moved.directions).max() < 1e-12
    mm = pixels.view_rays(rig_with((np.eye(3), np.zeros(3)), 1000.0), str(px))
    assert np.abs(mm.origins - 1000 * a.origins).max() < 1e-9
    assert np.array_equal(mm.directions, a.directions)


def test_rays_and_summary_in_one_file_or_over_the_pixels_fail_before_the_work(tmp_path):
    """-o and --json naming one file would lose the rays; -o over PIXELS would replace the
    data: both refused up front, nothing written."""
    out = tmp_path / "out.h5"
    one_line_error(run(FISHEYE / "camchain.yaml", FISHEYE / "matches.csv", "-o", out,
                       "--json", out), f"{out}: -o and --json name the same file")
    pixels_copy = tmp_path / "matches.csv"
    pixels_copy.write_text((FISHEYE / "matches.csv").read_text())
    one_line_error(run(FISHEYE / "camchain.yaml", pixels_copy, "-o", pixels_copy),
                   "-o would overwrite an input (PIXELS")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["matches.csv"]
    assert pixels_copy.read_text() == (FISHEYE / "matches.csv").read_text()


def test_usage_errors_are_one_line():
    """rays's usage errors (a missing argument, an unknown option) are one line, as the other
    commands' are."""
    one_line_error(run(), "Missing argument 'CALIBRATION'", "--help')")
    one_line_error(run(FISHEYE / "camchain.yaml", FISHEYE / "matches.csv", "--bogus"),
                   "No such option '--bogus'")
