"""Issue 14, input half: every reader and option checked at the boundary, output paths of every
kind, and the small answers (exit codes, messages) a CI gate relies on."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from _cli import one_line_error, sigint_default
from click.testing import CliRunner

from gencam_cli import io
from gencam_cli.cli import main
from gencam_cli.simulate import simulate


def run(*args, input=None):
    return CliRunner().invoke(main, [str(a) for a in args], input=input)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """A central pair (fast to estimate) as CSV, with its truth beside it."""
    folder = tmp_path_factory.mktemp("pair")
    path = folder / "pair.csv"
    io.write_correspondences(str(path), simulate("central", n=30, seed=3).corr)
    return path


def csv_lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


# --------------------------------------------------------------------------------------------
# Readers: any column the file carries, any command


@pytest.mark.parametrize("column", ["dx2", "oz2", "dz2"])
@pytest.mark.parametrize("value", ["nan", "inf", "1e300"])
def test_classify_of_view_1_still_rejects_a_bad_view_2(tmp_path, pair, column, value):
    lines = csv_lines(pair)
    header = lines[0].split(",")
    row = lines[5].split(",")
    row[header.index(column)] = value
    lines[5] = ",".join(row)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    one_line_error(run("classify", bad), "bad.csv: line 6", column)


def test_classify_of_view_1_rejects_a_zero_direction_in_view_2_of_hdf5(tmp_path):
    path = tmp_path / "p.h5"
    io.write_correspondences(str(path), simulate("central", n=20, seed=1).corr)
    with h5py.File(path, "a") as f:
        d = f["view2/directions"][()]
        d[7] = 0
        del f["view2/directions"]
        f["view2/directions"] = d
    one_line_error(run("classify", path), "p.h5:/view2: row 7: zero-length direction")


def test_a_view_in_both_forms_is_an_error(tmp_path, pair):
    lines = csv_lines(pair)
    lines[0] += ",ax1"
    lines[1:] = [line + ",0" for line in lines[1:]]
    bad = tmp_path / "mixed.csv"
    bad.write_text("\n".join(lines) + "\n")
    for command in (["classify", bad], ["estimate", bad]):
        one_line_error(run(*command), "mixed.csv", "both origin/direction columns", "ax1")


def test_a_duplicated_column_is_an_error(tmp_path, pair):
    lines = csv_lines(pair)
    lines = [line + "," + line.split(",")[4] for line in lines]
    bad = tmp_path / "dup.csv"
    bad.write_text("\n".join(lines) + "\n")
    one_line_error(run("classify", bad), "dup.csv: line 1: column dy1 appears 2 times")


def test_rows_of_the_wrong_length_beside_unknown_columns(tmp_path, pair):
    """numpy's usecols reads short and long rows: the field counts are checked apart."""
    lines = csv_lines(pair)
    lines = [lines[0] + ",pixel_id"] + [line + ",img" for line in lines[1:]]
    good = tmp_path / "ids.csv"
    good.write_text("\n".join(lines) + "\n")
    assert run("classify", good).exit_code == 0
    lines[9] += ",extra"
    bad = tmp_path / "long.csv"
    bad.write_text("\n".join(lines) + "\n# a comment, with, commas\n")
    one_line_error(run("classify", bad), "long.csv: line 10: 14 fields, the header has 13")


@pytest.mark.parametrize("block", [7, 64, 1 << 23])
def test_field_counts_are_checked_across_blocks(tmp_path, monkeypatch, block):
    """The byte-block count of fields carries partial lines over block boundaries."""
    monkeypatch.setattr(io.csv_reader, "_COUNT_BLOCK", block)
    rows = ["0,0,0,0,0,1,a", "1,0,0,0,1,1,b", "# note, with, commas", "", "2,0,0,1,0,1,c"] * 4
    path = tmp_path / "ok.csv"
    path.write_text("ox,oy,oz,dx,dy,dz,id\n" + "\n".join(rows))        # no final newline
    assert len(io.read_rays(str(path))) == 12
    rows[15] += ",extra"
    path.write_text("ox,oy,oz,dx,dy,dz,id\n" + "\n".join(rows) + "\n")
    with pytest.raises(io.InputError, match=r"ok.csv: line 17: 8 fields, the header has 7"):
        io.read_rays(str(path))


def test_lines_of_spaces_are_blank_lines(tmp_path, pair):
    lines = csv_lines(pair)
    lines.insert(5, "   ")
    path = tmp_path / "spaces.csv"
    path.write_text("\n".join(lines) + "\n")
    result = run("classify", path)
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["n_rays"] == 30


@pytest.mark.parametrize("body, words", [
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [1' + "0" * 400 + ', 0, 0]}',
     "t[0] is an integer of 401 digits, out of range"),
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [' + "9" * 5000 + ', 0, 0]}',
     "not usable JSON"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"R": [[1e300, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, 0]}', "R is not a rotation"),
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [1e31, 0, 0]}', "t = [1e+31, 0.0, 0.0] "
     "is out of range"),
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [NaN, 0, 0]}', "t has NaN"),
])
def test_pose_json_of_any_shape_or_size(tmp_path, pair, body, words):
    pose = tmp_path / "pose.json"
    pose.write_text(body)
    with np.errstate(all="raise"):                    # no numpy warning on the way
        one_line_error(run("check", pair, "--pose", pose), "pose.json", words)


def test_a_corrupt_hdf5_group_visit_is_one_line(tmp_path):
    """Bit flips found by the fuzzer: the group visit of a batch listing raised RuntimeError."""
    path = tmp_path / "p.h5"
    io.write_correspondences(str(path) + ":/seq/pair0", simulate("central", n=20, seed=1).corr)
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(5)
    found = 0
    for trial in range(40):
        flipped = bytearray(data)
        start = int(rng.integers(0, 2048))
        flipped[start:start + 64] = bytes(64)
        path.write_bytes(bytes(flipped))
        for command in (["classify", path], ["estimate", path], ["classify", f"{path}:/seq"]):
            result = run(*command)
            assert result.exit_code in (0, 1, 2), (trial, result.exception)
            assert not isinstance(result.exception, Exception) or \
                isinstance(result.exception, SystemExit), (trial, repr(result.exception))
            if result.exit_code == 2:
                found += 1
                one_line_error(result, "p.h5")
    assert found                                        # the corruption was seen


@pytest.mark.parametrize("group", [None, "/seq/p0"])
def test_a_broken_hdf5_truth_is_the_same_error_for_every_command(tmp_path, group):
    """Readers check the whole file: classify refuses a set whose truth is broken, as estimate
    does, with the same line, spelt file.h5:/truth at the root as in a group."""
    path = tmp_path / "t.h5"
    target = str(path) if group is None else f"{path}:{group}"
    io.write_correspondences(target, simulate("central", n=30, seed=9).corr)
    with h5py.File(path, "a") as f:
        truth = f[(group or "") + "/truth"]
        del truth["R"]
        truth["R"] = np.eye(2)
    where = f"{path}:{group or ''}/truth"
    lines = set()
    for args in (["estimate", target], ["classify", target], ["classify", target, "--view", "2"]):
        result = run(*args)
        one_line_error(result, f"{where}: R must have shape (3, 3), got (2, 2)")
        lines.add(result.stderr)
    assert len(lines) == 1


def test_an_hdf5_dataset_that_declares_more_than_it_stores(tmp_path):
    """A dimension of 1e10 rows (bit-flipped, or never written) is refused before reading."""
    path = tmp_path / "big.h5"
    with h5py.File(path, "w") as f:
        for key in ("origins", "directions"):
            f.create_dataset(key, shape=(10**10, 3), chunks=(1000, 3), dtype="f8")
    one_line_error(run("classify", path), "big.h5:/origins: declares 10000000000 rows",
                   "never written, truncated or corrupt")


def test_too_few_correspondences_is_bad_input_with_the_minimum(tmp_path, pair):
    lines = csv_lines(pair)
    for rows in (1, 2, 3):
        path = tmp_path / f"rows{rows}.csv"
        path.write_text("\n".join(lines[:1 + rows]) + "\n")
        one_line_error(run("estimate", path), f"rows{rows}.csv", f"{rows} correspondence",
                       "at least 4")


# --------------------------------------------------------------------------------------------
# Options: click's usage error, on one line


@pytest.mark.parametrize("args", [
    ["estimate", "{pair}", "--seed", "-1"],
    ["estimate", "{pair}", "--tol", "1e300"],
    ["estimate", "{pair}", "--confidence", "1"],
    ["estimate", "{pair}", "--threshold-deg", "nan"],
    ["estimate", "{pair}", "--max-iterations", "1" + "0" * 30],
    ["classify", "{pair}", "--tol-angle", "4"],
    ["check", "{pair}", "--pose", "truth", "--max-angle", "inf"],
    ["check", "{pair}", "--pose", "truth", "--min-inliers", "0"],
    ["simulate", "--class1", "central", "--seed", "-1"],
    ["simulate", "--class1", "central", "--n", "0"],
    ["simulate", "--class1", "centrall"],
    ["simulate", "--class1", "central", "--outliers", "1"],
    ["simulate", "--class1", "central", "--noise", "nan"],
])
def test_options_out_of_range_are_one_line_usage_errors(pair, args):
    result = run(*[a.format(pair=pair) for a in args])
    one_line_error(result, f"Invalid value for '{args[-2]}'", f"see 'main {args[0]} --help'")


# --------------------------------------------------------------------------------------------
# Answers


def test_a_degenerate_single_estimate_prints_its_evidence(tmp_path):
    path = tmp_path / "c1d.csv"
    io.write_correspondences(str(path), simulate("central_1d", n=30, seed=2).corr)
    result = run("estimate", path)
    assert result.exit_code == 1
    out = json.loads(result.stdout)
    assert out["input"] == str(path) and "central_1d" in out["error"]
    assert out["evidence"]["class"] == "central_1d" and out["evidence"]["null_dim"] >= 1
    assert len(result.stderr.strip().splitlines()) == 1


def test_min_inliers_message_states_the_share(tmp_path):
    path = tmp_path / "out.csv"
    io.write_correspondences(str(path), simulate("central", n=100, outliers=0.2, seed=4).corr)
    result = run("check", path, "--pose", "truth", "--max-angle", "0.01", "--min-inliers",
                 "0.95")
    assert result.exit_code == 1
    out = json.loads(result.stdout)
    share = out["limits"]["min_inliers"]["value"]
    assert share == out["inliers"] / 100 and share < 0.95
    assert f"min_inliers {share:.4g} < 0.95 ({out['inliers']} of 100 within the limits)" \
        in result.stderr


def test_the_readme_ci_recipe_passes_on_data_with_a_few_wrong_matches(tmp_path):
    """3 % wrong matches: --max-rms-angle is judged over the inliers once --min-inliers gates
    their share; over all rows (no --min-inliers) it still fails, as it always did."""
    path = tmp_path / "rig.h5"
    io.write_correspondences(str(path), simulate("central", n=200, noise_deg=0.02,
                                                 outliers=0.03, seed=6).corr)
    recipe = ["check", path, "--pose", "truth", "--max-rms-angle", "0.1", "--max-angle", "0.5"]
    gated = run(*recipe, "--min-inliers", "0.95")
    assert gated.exit_code == 0, gated.stderr
    out = json.loads(gated.stdout)
    rms = out["limits"]["max_rms_angle_deg"]
    assert rms["over"] == "inliers" and rms["n"] == out["inliers"] >= 190
    assert rms["value"] == pytest.approx(out["inlier_angle_deg"]["rms"], rel=1e-12)
    assert out["angle_deg"]["rms"] > 0.1                 # all rows: the outliers dominate
    ungated = run(*recipe)
    assert ungated.exit_code == 1
    assert json.loads(ungated.stdout)["limits"]["max_rms_angle_deg"]["over"] == "all"


def test_sigint_exits_130_with_one_line(tmp_path):
    """A command blocked on its input, interrupted: exit 130 (128 + SIGINT), one line."""
    proc = subprocess.Popen([sys.executable, "-m", "gencam_cli", "estimate", "-"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    try:
        _wait_until_blocked(proc.pid)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert err.strip() == "gencam: error: interrupted" and out == ""


def _wait_until_blocked(pid: int, timeout: float = 30.0) -> None:
    """Until the process sleeps in a read (state S several times in a row): past its imports."""
    deadline, sleeping = time.monotonic() + timeout, 0
    while time.monotonic() < deadline and sleeping < 5:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        sleeping = sleeping + 1 if state == "S" else 0
        time.sleep(0.2)


# --------------------------------------------------------------------------------------------
# Output paths


def test_a_read_only_output_is_refused_and_kept(tmp_path, pair):
    target = tmp_path / "kept.json"
    target.write_text("keep me\n")
    target.chmod(0o444)                                  # refused even as root
    one_line_error(run("classify", pair, "-o", target), "kept.json", "read-only")
    assert target.read_text() == "keep me\n"


def test_a_symlink_output_writes_its_target_and_stays_a_link(tmp_path, pair):
    real = tmp_path / "real.json"
    real.write_text("old\n")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    result = run("classify", pair, "-o", link)
    assert result.exit_code == 0, result.stderr
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert json.loads(real.read_text())["n_rays"] == 30
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "new.json")
    assert run("classify", pair, "-o", dangling).exit_code == 0
    assert dangling.is_symlink() and json.loads((tmp_path / "new.json").read_text())


def test_dev_null_stays_a_device(pair):
    before = os.stat("/dev/null")
    if not stat.S_ISCHR(before.st_mode):
        pytest.skip("/dev/null of this machine is not a device (replaced by an older gencam?)")
    for args in (["classify", pair, "-o", "/dev/null"],
                 ["simulate", "--class1", "central", "--n", "20", "-o", "/dev/null"]):
        result = run(*args)
        assert result.exit_code == 0, result.stderr
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino


def test_a_fifo_output_is_written_as_a_stream(tmp_path, pair):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    got = {}

    def reader():
        with open(fifo) as f:
            got["text"] = f.read()

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    result = run("classify", pair, "-o", fifo)
    thread.join(timeout=30)
    assert result.exit_code == 0, result.stderr
    assert json.loads(got["text"])["n_rays"] == 30
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert [p.name for p in tmp_path.iterdir()] == ["pipe.json"]     # no temporary left


def test_dash_is_standard_output(pair):
    result = run("classify", pair, "-o", "-")
    assert result.exit_code == 0 and json.loads(result.stdout)["n_rays"] == 30


def test_a_regular_file_is_replaced_atomically_keeping_its_mode(tmp_path, pair):
    target = tmp_path / "out.json"
    target.write_text("old\n")
    target.chmod(0o640)
    assert run("classify", pair, "-o", target).exit_code == 0
    assert json.loads(target.read_text())["n_rays"] == 30
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_an_output_in_a_missing_folder_fails_before_the_work(tmp_path, pair):
    target = tmp_path / "no" / "out.json"
    result = run("estimate", pair, "-o", target)
    one_line_error(result, str(target), "No such file or directory")


@pytest.mark.parametrize("command, flag", [("check", "--per-ray"),
                                           ("estimate", "--inliers-out")])
def test_two_outputs_naming_one_file_fail_before_the_work(tmp_path, pair, command, flag):
    """The later write would replace the earlier one: refused up front, nothing written; the
    same file under another spelling or through a symlink too; /dev/null may take both."""
    pose = ["--pose", "truth"] if command == "check" else []
    same = tmp_path / "same.json"
    one_line_error(run(command, pair, *pose, flag, same, "-o", same), str(same), "-o", flag,
                   "same file")
    (tmp_path / "link.json").symlink_to(same)
    one_line_error(run(command, pair, *pose, flag, tmp_path / "link.json", "-o",
                       tmp_path / "." / "same.json"), "same file")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json"]
    result = run(command, pair, *pose, flag, "/dev/null", "-o", "/dev/null")
    assert result.exit_code == 0, result.stderr


def test_an_output_that_is_an_input_fails_before_the_work(tmp_path, pair):
    """Neither the data, nor their truth, nor a pose or classify file read are overwritten by
    the result."""
    data = tmp_path / "v.csv"
    data.write_text(pair.read_text())
    truth = tmp_path / "v.truth.json"
    truth.write_text((pair.parent / "pair.truth.json").read_text())
    kept = {p: p.read_text() for p in (data, truth)}
    one_line_error(run("estimate", data, "-o", data), f"{data}: -o would overwrite an input",
                   "CORR")
    one_line_error(run("classify", data, "-o", data), "RAYS")
    one_line_error(run("check", data, "--pose", "truth", "--per-ray", data, "-o", "-"),
                   "--per-ray would overwrite")
    one_line_error(run("estimate", data, "-o", truth), "the truth of CORR")
    pose = tmp_path / "pose.json"
    pose.write_text(truth.read_text())
    one_line_error(run("check", data, "--pose", pose, "-o", pose), "--pose")
    assert {p: p.read_text() for p in (data, truth)} == kept
    assert run("estimate", data, "-o", tmp_path / "out.json").exit_code == 0


def test_a_threshold_below_every_residual_is_an_answer_not_a_crash(tmp_path):
    """Found by the fuzzer: --threshold 1e-300 left no inlier and _mixture_refinement raised
    ValueError (max of an empty array)."""
    pair = tmp_path / "noisy.csv"
    io.write_correspondences(str(pair), simulate("central", n=30, noise_deg=0.05, seed=8).corr)
    result = run("estimate", pair, "--threshold-deg", "1e-9")
    assert result.exit_code == 1, (result.exception, result.stderr)
    assert json.loads(result.stdout)["evidence"]["inliers"] == 0
    assert result.stderr.strip().splitlines() == [
        f"gencam: error: {pair}: no correspondence is within the inlier threshold (1e-09 deg): "
        f"no pose to refine"]


def test_a_classify_json_with_a_huge_coordinate_is_one_line(tmp_path, pair):
    """Found by the fuzzer: a centre at 1e300 overflowed (numpy warnings) and gave exit 0."""
    fit = tmp_path / "cam.json"
    result = run("classify", pair, "--tol", "0.01", "-o", fit)
    assert result.exit_code == 0, result.stderr
    obj = json.loads(fit.read_text())
    obj["center"][2] = 1e300
    fit.write_text(json.dumps(obj))
    one_line_error(run("estimate", pair, "--classify1", fit), "cam.json: center[2] is 1e+300",
                   "out of range")
