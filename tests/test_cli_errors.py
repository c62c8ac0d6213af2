"""Every command that reads or writes files: a bad file gives exit status 2, one line on stderr
naming the file, nothing on stdout and no traceback (CONVENTIONS.md, exit status).

The reading commands are taken from those registered in ``gencam_cli.cli`` (classify, estimate,
check), so each command gets these checks as soon as it exists.
"""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from gencam_cli import io
from gencam_cli.cli import main
from gencam_cli.rays import CorrespondenceSet, Pose, RaySet

N = 30
PAIR_HEADER = "ox1,oy1,oz1,dx1,dy1,dz1,ox2,oy2,oz2,dx2,dy2,dz2\n"
GOOD_PAIR = "0,0,0,0,0,1,1,0,0,0,1,0\n"


def good_corr(n=N, seed=0):
    rng = np.random.default_rng(seed)

    def view():
        return RaySet.from_origins(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))

    return CorrespondenceSet(view(), view(), Pose(np.eye(3), np.array([1.0, 0, 0])))


def text(body):
    def write(path):
        path.write_text(body)
        return str(path)
    return write


def binary(body):
    def write(path):
        path.write_bytes(body)
        return str(path)
    return write


def hdf5(build):
    def write(path):
        io.write_correspondences(str(path), good_corr())
        with h5py.File(path, "a") as f:
            build(f)
        return str(path)
    return write


def truncated(path):
    io.write_correspondences(str(path), good_corr(n=2000))
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    return str(path)


def replace(f, key, value):
    del f[key]
    f[key] = value


# (file name, how to write it, words the message must hold besides the file name); every case
# breaks view 1 or the whole file, so that `classify` (which reads view 1) fails on it too.
BAD_FILES = [
    ("none.csv", None, "no such file"),
    ("empty.csv", text(""), "empty file"),
    ("header.csv", text(PAIR_HEADER), "no data rows"),
    ("commented.csv", text("# " + PAIR_HEADER + GOOD_PAIR), "expected a header row"),
    ("columns.csv", text("x,y,z\n1,2,3\n"), "no ray columns"),
    ("missing.csv", text(PAIR_HEADER.replace(",dz1", "") + GOOD_PAIR[2:]), "missing column dz1"),
    ("cell.csv", text(PAIR_HEADER + GOOD_PAIR + "0,0,x,0,0,1,1,0,0,0,1,0\n"),
     "line 3, column oz1"),
    ("short.csv", text(PAIR_HEADER + GOOD_PAIR + "0,0,0\n"), "line 3: 3 fields"),
    ("nan.csv", text(PAIR_HEADER + "# c\n" + "0,0,0,nan,0,1,1,0,0,0,1,0\n"), "line 3"),
    ("zero.csv", text(PAIR_HEADER + GOOD_PAIR + "0,0,0,0,0,0,1,0,0,0,1,0\n"),
     "line 3: zero-length direction"),
    ("plucker.csv", text("ax1,ay1,az1,bx1,by1,bz1,ax2,ay2,az2,bx2,by2,bz2\n"
                         "0,0,1,0,0,1,0,0,1,1,0,0\n"), "line 2: not a line"),
    ("junk.csv", binary(b"\xff\xfe\x00\x81\x00garbage"), "not a text"),
    ("fake.h5", text(PAIR_HEADER + GOOD_PAIR), "not an HDF5 file"),
    ("truncated.h5", truncated, "cannot open as HDF5"),
    ("shape.h5", hdf5(lambda f: replace(f, "view1/origins", np.zeros((N, 2)))),
     "/view1/origins: expected shape (N, 3)"),
    ("unequal.h5", hdf5(lambda f: (replace(f, "view2/origins", np.zeros((N - 1, 3))),
                                   replace(f, "view2/directions", np.ones((N - 1, 3))))),
     "views of unequal length"),
    ("strings.h5", hdf5(lambda f: replace(f, "view1/directions", np.array([[b"a"] * 3] * N))),
     "not numbers"),
    ("noviews.h5", hdf5(lambda f: (f.__delitem__("view1"), f.__delitem__("view2"))),
     "view1"),
]


@pytest.fixture
def pose_file(tmp_path):
    path = tmp_path / "pose.json"
    path.write_text(json.dumps(Pose(np.eye(3), np.array([1.0, 0, 0])).to_json()))
    return str(path)


# How each reading command is called on a correspondence file.
READERS = {
    "classify": lambda corr, pose: ["classify", corr],
    "estimate": lambda corr, pose: ["estimate", corr],
    "check": lambda corr, pose: ["check", corr, "--pose", pose],
}
REGISTERED = [name for name in READERS if name in main.list_commands(None)]


def run(args, input=None):
    return CliRunner().invoke(main, args, input=input)


def assert_one_line_error(result, *words):
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.output
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("gencam: error: "), lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


def test_some_reading_command_is_registered():
    # Guards the parametrisation below against silently testing nothing.
    assert REGISTERED, "no file-reading command registered in gencam_cli.cli"


@pytest.mark.parametrize("command", REGISTERED)
@pytest.mark.parametrize("name, write, words", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_correspondence_file(tmp_path, pose_file, command, name, write, words):
    path = str(tmp_path / name) if write is None else write(tmp_path / name)
    assert_one_line_error(run(READERS[command](path, pose_file)), path, words)


@pytest.mark.parametrize("command", REGISTERED)
def test_unknown_hdf5_group(tmp_path, pose_file, command):
    path = str(tmp_path / "pairs.h5")
    io.write_correspondences(path + ":/seq/pair1", good_corr())
    result = run(READERS[command](path + ":/seq/pair2", pose_file))
    assert_one_line_error(result, f"{path}: no group /seq/pair2")


@pytest.mark.parametrize("command", REGISTERED)
def test_bad_standard_input(pose_file, command):
    body = PAIR_HEADER + GOOD_PAIR + "0,0,0,oops,0,1,1,0,0,0,1,0\n"
    result = run(READERS[command]("-", pose_file), input=body)
    assert_one_line_error(result, "<stdin>: line 3, column dx1: cannot read 'oops'")


@pytest.mark.skipif("simulate" not in main.list_commands(None), reason="simulate is not registered")
@pytest.mark.parametrize("target, words", [
    ("missing_dir/out.csv", "cannot write: No such file or directory"),
    ("missing_dir/out.h5", "cannot write: No such file or directory"),
    ("", "is a directory"),
])
def test_simulate_output_that_cannot_be_written(tmp_path, target, words):
    path = os.path.join(str(tmp_path), target) if target else str(tmp_path)
    result = run(["simulate", "--class1", "central", "--n", "20", "-o", path])
    assert_one_line_error(result, path.rstrip("/"), words)
    assert not any(n.startswith(".gencam-") for n in os.listdir(tmp_path))


@pytest.mark.skipif("simulate" not in main.list_commands(None), reason="simulate is not registered")
def test_simulate_into_a_group_of_a_file_that_is_not_hdf5(tmp_path):
    path = tmp_path / "notes.h5"
    path.write_text("my notes\n")
    result = run(["simulate", "--class1", "central", "--n", "20", "-o", f"{path}:/pair0"])
    assert_one_line_error(result, str(path), "is not HDF5")
    assert path.read_text() == "my notes\n"


@pytest.mark.parametrize("command", REGISTERED)
def test_binary_standard_input(pose_file, command):
    result = run(READERS[command]("-", pose_file), input=b"\xff\xfe\x00\x81 not text")
    assert_one_line_error(result, "<stdin>: not text (UTF-8)")


@pytest.mark.parametrize("args, words", [
    (["bogus"], ("No such command 'bogus'", "--help')")),
    (["--bogus", "estimate"], ("No such option '--bogus'", "--help')")),
])
def test_unknown_command_or_top_level_option_is_one_line(args, words):
    """The group's own usage errors are one line, as the commands' are; no arguments at all
    still shows the help."""
    assert_one_line_error(run(args), *words)
    assert "Commands:" in run([]).output
