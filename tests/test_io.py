"""gencam_cli.io: round trips, layouts, groups, truth, stdin, and every bad-input message."""

from __future__ import annotations

import io as stdio
import json
import os
import sys
import tempfile

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from gencam_cli import io as gio
from gencam_cli.io import paths as io_paths
from gencam_cli.io import writers as io_writers
from gencam_cli import plucker
from gencam_cli.errors import InputError
from gencam_cli.rays import CorrespondenceSet, Pose, RaySet

# --------------------------------------------------------------------------------------------
# Helpers


def random_rays(rng, n, camera=False):
    cam = rng.integers(0, 4, n) if camera else None
    return RaySet.from_origins(rng.normal(size=(n, 3)) * 10, rng.normal(size=(n, 3)), cam)


def random_pose(rng):
    return Pose(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))


def random_corr(rng, n=7, camera=False, truth=True):
    return CorrespondenceSet(random_rays(rng, n, camera), random_rays(rng, n, camera),
                             random_pose(rng) if truth else None)


def bits(a):
    """The exact bit patterns of a float array (so -0.0 != 0.0 and every ulp counts)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def assert_same_bits(a, b):
    np.testing.assert_array_equal(bits(a), bits(b))


def form_arrays(rays, form):
    return [rays.plucker] if form == "plucker" else [rays.origins, rays.directions]


def write_text(path, text):
    with open(path, "w") as f:
        f.write(text)
    return str(path)


def csv_rows(values):
    return "".join(",".join(repr(float(x)) for x in row) + "\n" for row in values)


ORIGIN_HEADER = "ox,oy,oz,dx,dy,dz\n"
PAIR_HEADER = "ox1,oy1,oz1,dx1,dy1,dz1,ox2,oy2,oz2,dx2,dy2,dz2\n"
GOOD_ROW = "0,0,0,0,0,1\n"
GOOD_PAIR = "0,0,0,0,0,1,1,0,0,0,1,0\n"


@pytest.fixture
def stdin(monkeypatch):
    def feed(text):
        monkeypatch.setattr(sys, "stdin", stdio.StringIO(text))
    return feed


# --------------------------------------------------------------------------------------------
# Round trips (property): bit for bit in the form written

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False,
                   allow_subnormal=False)
# Directions bounded away from zero so the rays are valid and d x o cannot underflow.
direction = st.one_of(st.floats(min_value=1e-3, max_value=1e3), st.floats(min_value=-1e3,
                                                                          max_value=-1e-3))


@st.composite
def ray_sets(draw):
    n = draw(st.integers(min_value=1, max_value=20))
    origins = draw(hnp.arrays(np.float64, (n, 3), elements=finite))
    directions = draw(hnp.arrays(np.float64, (n, 3), elements=direction))
    camera = draw(st.one_of(st.none(), hnp.arrays(np.int64, (n,),
                                                  elements=st.integers(-5, 2**40))))
    form = draw(st.sampled_from(["origins", "plucker"]))
    rays = RaySet.from_origins(origins, directions, camera)
    if form == "plucker":
        rays = RaySet.from_plucker(rays.plucker, camera)
    return rays, form


@settings(max_examples=40, deadline=None)
@given(ray_sets(), ray_sets(), st.sampled_from(["csv", "h5"]))
def test_round_trip_is_exact_in_the_form_written(first, second, ext):
    (rays1, form1), (rays2, _) = first, second
    n = min(len(rays1), len(rays2))
    corr = CorrespondenceSet(rays1.subset(slice(0, n)), rays2.subset(slice(0, n)))
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, f"set.{ext}")
        gio.write_rays(path, rays1, form1)
        back = gio.read_rays(path)
        for a, b in zip(form_arrays(back, form1), form_arrays(rays1, form1)):
            assert_same_bits(a, b)
        np.testing.assert_array_equal(back.camera, rays1.camera)

        gio.write_correspondences(path, corr, form1)
        again = gio.read_correspondences(path)
        for view, orig in ((again.view1, corr.view1), (again.view2, corr.view2)):
            for a, b in zip(form_arrays(view, form1), form_arrays(orig, form1)):
                assert_same_bits(a, b)
            np.testing.assert_array_equal(view.camera, orig.camera)
        assert again.truth is None


@settings(max_examples=25, deadline=None)
@given(ray_sets(), st.randoms(use_true_random=False))
def test_csv_column_order_does_not_matter(first, random):
    rays, form = first
    corr = CorrespondenceSet(rays, RaySet.from_origins(rays.origins + 1, rays.directions))
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "pairs.csv")
        gio.write_correspondences(path, corr, form)
        header, *rows = open(path).read().splitlines()
        order = list(range(len(header.split(","))))
        random.shuffle(order)
        with open(path, "w") as f:
            for line in [header, *rows]:
                cells = line.split(",")
                f.write(",".join(cells[k] for k in order) + "\n")
        back = gio.read_correspondences(path)
    for view, orig in ((back.view1, corr.view1), (back.view2, corr.view2)):
        for a, b in zip(form_arrays(view, form), form_arrays(orig, form)):
            assert_same_bits(a, b)
        np.testing.assert_array_equal(view.camera, orig.camera)


@pytest.mark.parametrize("ext", ["csv", "h5"])
def test_origin_and_plucker_files_give_the_same_lines(tmp_path, ext):
    rays = random_rays(np.random.default_rng(1), 50)
    gio.write_rays(str(tmp_path / f"o.{ext}"), rays, "origins")
    gio.write_rays(str(tmp_path / f"p.{ext}"), rays, "plucker")
    from_origins = gio.read_rays(str(tmp_path / f"o.{ext}"))
    from_plucker = gio.read_rays(str(tmp_path / f"p.{ext}"))
    np.testing.assert_allclose(plucker.normalize(from_origins.plucker),
                               plucker.normalize(from_plucker.plucker), rtol=0, atol=1e-12)
    # Plücker origins are the closest-to-origin points: on the same lines as the file's.
    assert np.abs(plucker.reciprocal(from_origins.plucker,
                                     RaySet.from_origins(from_plucker.origins,
                                                         from_plucker.directions).plucker)
                  ).max() < 1e-9


def test_csv_writes_17_significant_digits_and_a_header(tmp_path):
    rays = RaySet.from_origins([[0.1, 1 / 3, -0.0]], [[1e-300, 2.5, 1.0]], [7])
    path = str(tmp_path / "r.csv")
    gio.write_rays(path, rays)
    header, row = open(path).read().splitlines()
    assert header == "ox,oy,oz,dx,dy,dz,camera"
    assert row.split(",") == ["%.17g" % x for x in (0.1, 1 / 3, -0.0, 1e-300, 2.5, 1.0)] + ["7"]


# --------------------------------------------------------------------------------------------
# CSV layouts


def test_csv_columns_in_any_order_with_comments_blank_lines_and_unknown_columns(tmp_path):
    text = ("# exported by a calibration tool\n"
            "\n"
            " DZ , id, camera, ox,oy,oz,dx,dy \n"
            "3,a17,2,0.5,1,1.5,1,2  # trailing comment\n"
            "# a comment between rows\n"
            "\n"
            "-1,b3,0,0,0,0,0,0\n")
    rays = gio.read_rays(write_text(tmp_path / "r.csv", text))
    np.testing.assert_array_equal(rays.origins, [[0.5, 1, 1.5], [0, 0, 0]])
    np.testing.assert_array_equal(rays.directions, [[1, 2, 3], [0, 0, -1]])
    np.testing.assert_array_equal(rays.camera, [2, 0])
    assert rays.camera.dtype == np.int64


def test_csv_with_byte_order_mark_and_windows_line_ends(tmp_path):
    path = tmp_path / "win.csv"
    path.write_bytes(b"\xef\xbb\xbfox,oy,oz,dx,dy,dz\r\n# c\r\n1,2,3,4,5,6\r\n0,0,0,0,0,1\r\n")
    rays = gio.read_rays(str(path))
    np.testing.assert_array_equal(rays.origins, [[1, 2, 3], [0, 0, 0]])
    np.testing.assert_array_equal(rays.directions, [[4, 5, 6], [0, 0, 1]])


def test_csv_plucker_columns_mean_the_papers_a_b(tmp_path):
    o, d = np.array([[1.0, 2, 3]]), np.array([[0.0, 0, 2]])
    L = np.concatenate([d, np.cross(d, o)], axis=1)          # b = d x o (paper, eq. 1)
    rays = gio.read_rays(write_text(tmp_path / "p.csv", "ax,ay,az,bx,by,bz\n" + csv_rows(L)))
    assert_same_bits(rays.plucker, L)
    np.testing.assert_allclose(rays.origins, [[1, 2, 0]])    # closest point to the origin


def test_csv_views_may_be_in_different_forms(tmp_path):
    rng = np.random.default_rng(2)
    v1, v2 = random_rays(rng, 5), random_rays(rng, 5)
    header = "ax2,ay2,az2,bx2,by2,bz2,ox1,oy1,oz1,dx1,dy1,dz1,cam2\n"
    values = np.concatenate([v2.plucker, v1.origins, v1.directions, np.arange(5)[:, None]],
                            axis=1)
    corr = gio.read_correspondences(write_text(tmp_path / "c.csv", header + csv_rows(values)))
    assert_same_bits(corr.view1.origins, v1.origins)
    assert_same_bits(corr.view2.plucker, v2.plucker)
    assert corr.view1.camera is None
    np.testing.assert_array_equal(corr.view2.camera, np.arange(5))


@pytest.mark.parametrize("ext", ["csv", "h5"])
def test_read_rays_of_a_correspondence_set_gives_view_1_or_2(tmp_path, ext):
    corr = random_corr(np.random.default_rng(3), camera=True)
    path = str(tmp_path / f"c.{ext}")
    gio.write_correspondences(path, corr)
    for view, rays in ((None, corr.view1), (1, corr.view1), (2, corr.view2)):
        got = gio.read_rays(path, view=view)
        assert_same_bits(got.origins, rays.origins)
        np.testing.assert_array_equal(got.camera, rays.camera)


def test_camera_columns_round_trip_as_integers(tmp_path):
    corr = random_corr(np.random.default_rng(4), camera=True)
    path = str(tmp_path / "c.csv")
    gio.write_correspondences(path, corr)
    assert open(path).readline().strip().endswith(",cam1,cam2")
    back = gio.read_correspondences(path)
    np.testing.assert_array_equal(back.view1.camera, corr.view1.camera)
    np.testing.assert_array_equal(back.view2.camera, corr.view2.camera)


# --------------------------------------------------------------------------------------------
# Standard input and output


def test_stdin_csv_rays_and_correspondences(stdin):
    stdin("# from a pipe\n" + ORIGIN_HEADER + GOOD_ROW + "1,2,3,4,5,6\n")
    rays = gio.read_rays("-")
    np.testing.assert_array_equal(rays.directions, [[0, 0, 1], [4, 5, 6]])
    stdin(PAIR_HEADER + GOOD_PAIR)
    corr = gio.read_correspondences("-")
    assert corr.name == "<stdin>" and len(corr) == 1 and corr.truth is None


def test_stdout_csv_reads_back_through_stdin(capsys, stdin):
    corr = random_corr(np.random.default_rng(5))
    gio.write_correspondences("-", corr, "plucker")
    stdin(capsys.readouterr().out)
    back = gio.read_correspondences("-")
    assert_same_bits(back.view2.plucker, corr.view2.plucker)


def test_stdin_errors_name_stdin_and_the_line(stdin):
    stdin(ORIGIN_HEADER + GOOD_ROW + "# note\n0,0,0,0,0,0\n")
    with pytest.raises(InputError, match=r"^<stdin>: line 4: zero-length direction"):
        gio.read_rays("-")


# --------------------------------------------------------------------------------------------
# Truth


def test_csv_truth_json_beside_the_file(tmp_path):
    corr = random_corr(np.random.default_rng(6))
    path = str(tmp_path / "pairs.csv")
    gio.write_correspondences(path, corr)
    assert gio.truth_path(path) == str(tmp_path / "pairs.truth.json")
    assert json.load(open(gio.truth_path(path))) == corr.truth.to_json()
    back = gio.read_correspondences(path)
    assert_same_bits(back.truth.R_2_1, corr.truth.R_2_1)
    assert_same_bits(back.truth.t_2_1, corr.truth.t_2_1)
    # Rewriting without truth removes the stale file, so it cannot pass for the new data's.
    gio.write_correspondences(path, CorrespondenceSet(corr.view1, corr.view2))
    assert not os.path.exists(gio.truth_path(path))
    assert gio.read_correspondences(path).truth is None


def test_csv_truth_json_may_carry_more_keys(tmp_path):
    corr = random_corr(np.random.default_rng(7), truth=False)
    path = str(tmp_path / "pairs.csv")
    gio.write_correspondences(path, corr)
    pose = random_pose(np.random.default_rng(8))
    with open(gio.truth_path(path), "w") as f:
        json.dump({**pose.to_json(), "seed": 3, "model": {"view1": "central"}}, f)
    np.testing.assert_array_equal(gio.read_correspondences(path).truth.R_2_1, pose.R_2_1)


def test_hdf5_truth_group(tmp_path):
    corr = random_corr(np.random.default_rng(9))
    path = str(tmp_path / "pairs.h5")
    gio.write_correspondences(path, corr)
    with h5py.File(path) as f:
        assert set(f) == {"view1", "view2", "truth"}
        assert f["truth/R"].shape == (3, 3) and f["truth/t"].shape == (3,)
    back = gio.read_correspondences(path)
    assert_same_bits(back.truth.R_2_1, corr.truth.R_2_1)
    assert_same_bits(back.truth.t_2_1, corr.truth.t_2_1)


@pytest.mark.parametrize("user_block", [0, 512, 4096])
def test_hdf5_told_by_its_signature_after_any_user_block(tmp_path, user_block):
    """The file's kind is read off the HDF5 signature, at 0 or after a user block (io.paths,
    without importing h5py), as h5py.is_hdf5 reads it; whatever the file's name."""
    corr = random_corr(np.random.default_rng(11))
    plain = str(tmp_path / "plain.h5")
    gio.write_correspondences(plain, corr)
    path = str(tmp_path / "pairs.dat")
    with h5py.File(plain) as src, h5py.File(path, "w", userblock_size=user_block) as f:
        for key in src:
            src.copy(key, f)
    with open(path, "r+b") as f:     # a user block holds anything, text included
        f.write(b"ox,oy,oz,dx,dy,dz\n" if user_block else b"")
    assert h5py.is_hdf5(path) and gio.is_hdf5(path)
    assert_same_bits(gio.read_correspondences(path).view1.plucker, corr.view1.plucker)
    csv = str(tmp_path / "pairs.csv")
    gio.write_correspondences(csv, corr)
    for other in (csv, str(tmp_path / "pairs.truth.json")):
        assert not h5py.is_hdf5(other) and not gio.is_hdf5(other)


# --------------------------------------------------------------------------------------------
# HDF5 groups


def test_groups_by_path_or_argument_and_other_groups_kept(tmp_path):
    rng = np.random.default_rng(10)
    path = str(tmp_path / "seq.h5")
    corrs = {name: random_corr(rng, n=3 + k) for k, name in
             enumerate(["/seq1/pair10", "/seq1/pair2", "/seq0/pair1"])}
    for name, corr in corrs.items():
        gio.write_correspondences(f"{path}:{name}", corr)
    assert gio.correspondence_groups(path) == ["/seq0/pair1", "/seq1/pair2", "/seq1/pair10"]
    for name, corr in corrs.items():
        for got in (gio.read_correspondences(f"{path}:{name}"),
                    gio.read_correspondences(path, group=name),
                    gio.read_correspondences(f"{path}:{os.path.dirname(name)}",
                                             group=os.path.basename(name))):
            assert got.name == f"{path}:{name}"
            assert_same_bits(got.view2.origins, corr.view2.origins)
    # Rewriting one group replaces it alone.
    new = random_corr(rng, n=2)
    gio.write_correspondences(path, new, group="/seq1/pair2")
    assert len(gio.read_correspondences(path, "/seq1/pair2")) == 2
    assert len(gio.read_correspondences(path, "/seq1/pair10")) == 3


def test_root_correspondence_set_and_ray_set_groups(tmp_path):
    rng = np.random.default_rng(11)
    path = str(tmp_path / "root.h5")
    corr = random_corr(rng)
    gio.write_correspondences(path, corr)
    assert gio.correspondence_groups(path) == ["/"]
    assert gio.read_correspondences(path).name == path
    rays = random_rays(rng, 4, camera=True)
    gio.write_rays(path + ":/cam0", rays, "plucker")
    got = gio.read_rays(path, group="cam0")
    assert_same_bits(got.plucker, rays.plucker)
    np.testing.assert_array_equal(got.camera, rays.camera)


def test_split_path():
    assert gio.split_path("a.h5:/x/y") == ("a.h5", "/x/y")
    assert gio.split_path("a.h5:x", "y") == ("a.h5", "/x/y")
    assert gio.split_path("a.h5:/x", "/z") == ("a.h5", "/z")
    assert gio.split_path("a.h5:/") == ("a.h5", None)
    assert gio.split_path("-") == ("-", None)
    assert gio.split_path("run:3/pairs.csv") == ("run:3/pairs.csv", None)


def test_file_names_with_colons_are_not_split(tmp_path):
    path = str(tmp_path / "run:3.csv")
    gio.write_rays(path, random_rays(np.random.default_rng(12), 3))
    assert len(gio.read_rays(path)) == 3


# --------------------------------------------------------------------------------------------
# Atomic writes


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = str(tmp_path / "r.csv")
    write_text(path, "old\n")
    monkeypatch.setattr(io_writers, "CSV_FLOAT", "%q")   # formatting fails after the temp opens
    with pytest.raises(ValueError):
        gio.write_rays(path, random_rays(np.random.default_rng(13), 3))
    assert open(path).read() == "old\n"
    assert os.listdir(tmp_path) == ["r.csv"]


def test_failed_hdf5_group_write_keeps_the_file(tmp_path, monkeypatch):
    path = str(tmp_path / "s.h5")
    gio.write_correspondences(path + ":/a", random_corr(np.random.default_rng(14)))
    before = open(path, "rb").read()

    def boom(*args):
        raise RuntimeError("disk full")

    monkeypatch.setattr(io_writers, "_h5_write_rays", boom)
    with pytest.raises(RuntimeError):
        gio.write_correspondences(path + ":/b", random_corr(np.random.default_rng(15)))
    assert open(path, "rb").read() == before
    assert os.listdir(tmp_path) == ["s.h5"]


def test_written_files_follow_the_umask_not_mkstemp(tmp_path):
    path = str(tmp_path / "r.h5")
    gio.write_rays(path, random_rays(np.random.default_rng(16), 2))
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(path).st_mode & 0o777 == 0o666 & ~umask


# --------------------------------------------------------------------------------------------
# Bad CSV input: one line naming the file and the line


@pytest.mark.parametrize("text, message", [
    ("", r"empty file: no header row and no data rows$"),
    ("# only\n# comments\n\n", r"empty file"),
    ("# ox,oy,oz,dx,dy,dz\n0,0,0,0,0,1\n", r"line 2: expected a header row"),
    ("#ox,oy,oz,dx,dy,dz\n", r"line 1 looks like a header written as a '#' comment"),
    (ORIGIN_HEADER, r"no data rows after the header \(line 1\)"),
    (ORIGIN_HEADER + "# c\n\n", r"no data rows"),
    ("ox,oy,oz,dx,dy\n" + "0,0,0,0,1\n", r"missing column dz \(the ray set has ox,oy,oz,dx,dy\)"),
    ("ox,oy,ax,ay,az,bx,by,bz\n", r"both origin/direction columns \(ox,oy\) and Plücker"),
    ("x,y,z\n1,2,3\n", r"line 1: no ray columns: need ox,oy,oz,dx,dy,dz or ax.*\)$"),
    ("ox;oy;oz;dx;dy;dz\n1;2;3;4;5;6\n", r"columns must be separated by commas$"),
    ("ox,oy,oz,dx,dy,dz,ox\n", r"line 1: column ox appears 2 times"),
    ("ox,oy,oz,dx,dy,dz,ox1\n", r"mixes one-ray-set columns"),
    (ORIGIN_HEADER + GOOD_ROW + "# c\n\n0,0,abc,0,0,1\n",
     r"line 5, column oz: cannot read 'abc' as a number"),
    (ORIGIN_HEADER + GOOD_ROW + "0,0,0,0,,1\n", r"line 3, column dy: cannot read '' as"),
    # Python's float() takes these, numpy's reader does not: the diagnosis must agree with it.
    (ORIGIN_HEADER + GOOD_ROW + "1_000,0,0,0,0,1\n",
     r"line 3, column ox: cannot read '1_000' as a number$"),
    (ORIGIN_HEADER + "0,0,0,0,0,\u0661\n", r"line 2, column dz: cannot read '\u0661' as"),
    (ORIGIN_HEADER + "0,0,0,0,1\n", r"line 2: 5 fields, the header has 6"),
    (ORIGIN_HEADER + "0,0,0,0,1,1,1\n", r"line 2: 7 fields, the header has 6"),
    (ORIGIN_HEADER + GOOD_ROW + "#\n0,0,nan,0,0,1\n", r"line 4, column oz: NaN or infinite"),
    (ORIGIN_HEADER + "0,0,0,0,-inf,1\n", r"line 2, column dy: NaN or infinite value"),
    (ORIGIN_HEADER + GOOD_ROW + GOOD_ROW + "1,2,3,0,0,0\n",
     r"line 4: zero-length direction \(dx, dy, dz all 0\)"),
    ("ax,ay,az,bx,by,bz\n0,0,1,1,0,0\n\n0,0,0,1,0,0\n",
     r"line 4: zero direction a .* a line at infinity"),
    ("ax,ay,az,bx,by,bz\n0,0,1,1,0,0\n0,1,1,0,1,1\n",
     r"line 3: not a line: \|a.b\|/\(\|a\|\|b\|\) = 1 exceeds 1e-05"),
    (ORIGIN_HEADER + "0,0,0,0,0,1e20\n1e20,1e20,0,0,0,1e20\n",
     r"line 3: values out of range: its Plücker coordinates d x o exceeds 1e\+30"),
    (ORIGIN_HEADER + "0,0,0,0,0,1\n1e31,0,0,0,0,1\n",
     r"line 3, column ox: value 1e\+31 out of range \(\|value\| > 1e\+30"),
    (ORIGIN_HEADER + "0,0,0,0,0,1\n0,0,0,1e-31,0,0\n", r"line 3: direction too short"),
    # |d|^2 = 2.4e-60 < 3 MIN_DIRECTION^2: decided by the row checks, not the flat pass.
    (ORIGIN_HEADER + "0,0,0,0,0,1\n0,0,0,9e-31,9e-31,9e-31\n", r"line 3: direction too short"),
    (ORIGIN_HEADER + "0,0,0,0,0,1\n0,0,0,1e-200,0,0\n0,0,0,0,0,0\n",
     r"line 3: direction too short"),
    ("ox,oy,oz,dx,dy,dz,camera\n0,0,0,0,0,1,1.5\n", r"line 2, column camera: camera number"),
    # An integer too large for float64 to hold exactly is out of range, not "not an integer".
    ("ox,oy,oz,dx,dy,dz,camera\n0,0,0,0,0,1,0\n0,0,0,0,0,1,99999999999999999999999\n",
     r"line 3, column camera: camera number 1e\+23 is out of range: camera numbers must be "
     r"below 2\*\*53 = 9007199254740992 in magnitude"),
])
def test_bad_csv_rays(tmp_path, text, message):
    """Each error at its row (the flat checks of the all-good case only decide that there is
    none)."""
    path = write_text(tmp_path / "bad.csv", text)
    with pytest.raises(InputError, match=message) as info:
        gio.read_rays(path)
    assert str(info.value).startswith(f"{path}: ")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("text, message", [
    (ORIGIN_HEADER + GOOD_ROW, r"holds one ray set .* not correspondences"),
    ("ox1,oy1,oz1,dx1,dy1,dz1\n" + GOOD_ROW,
     r"no columns for view 2: need ox2,oy2,oz2,dx2,dy2,dz2 or ax2,ay2,az2,bx2,by2,bz2"),
    ("ox1,oy1,oz1,dx1,dy1,dz1,ox2,oy2,oz2,dx2,dy2\n",
     r"missing column dz2 \(view 2 has ox2,oy2,oz2,dx2,dy2\)"),
    (PAIR_HEADER + GOOD_PAIR + "0,0,0,0,0,1,1,0,0,0,0,0\n", r"line 3: zero-length direction"),
    ("ax1,ay1,az1,bx1,by1,bz1,ax2,ay2,az2,bx2,by2,bz2\n" + "0,0,1,1,0,0,0,0,1,0,1,0.5\n",
     r"line 2: not a line: \|a.b\|/\(\|a\|\|b\|\) = 0.447"),
])
def test_bad_csv_correspondences(tmp_path, text, message):
    path = write_text(tmp_path / "bad.csv", text)
    with pytest.raises(InputError, match=message):
        gio.read_correspondences(path)


@pytest.mark.parametrize("row", ["1e-30,1e-30,0", "2e-30,0,0", "0,-1e-30,0"])
def test_shortest_accepted_directions(tmp_path, row):
    """Directions whose largest component is MIN_DIRECTION are accepted, on either side of
    the flat pass's bound |d|^2 >= 3 MIN_DIRECTION^2."""
    got = gio.read_rays(write_text(tmp_path / "short.csv",
                                   ORIGIN_HEADER + GOOD_ROW + "0,0,0," + row + "\n"))
    assert len(got) == 2 and np.all(np.isfinite(got.plucker))


@pytest.mark.parametrize("digits", [6, 9])
def test_plucker_tolerance_accepts_lines_printed_with_6_digits(tmp_path, digits):
    # Rounding to p digits gives |a.b|/(|a||b|) up to ~10^(1-p): C's "%g" prints 6.
    rays = random_rays(np.random.default_rng(17), 2000)
    text = "ax,ay,az,bx,by,bz\n" + "".join(",".join("%.*g" % (digits, x) for x in row) + "\n"
                                            for row in rays.plucker)
    got = gio.read_rays(write_text(tmp_path / "p.csv", text))
    np.testing.assert_allclose(got.plucker, rays.plucker, rtol=10.0 ** (1 - digits))


def test_plucker_tolerance_rejects_a_moment_off_by_a_small_angle(tmp_path):
    # b tilted towards a by 1e-4 rad: |a.b|/(|a||b|) = sin(1e-4), ten times the tolerance.
    a, b = np.array([0.0, 0, 1]), np.array([1.0, 0, 0])
    L = np.concatenate([a, np.cos(1e-4) * b + np.sin(1e-4) * a])[None]
    path = write_text(tmp_path / "p.csv", "ax,ay,az,bx,by,bz\n" + csv_rows(L))
    with pytest.raises(InputError, match=r"line 2: not a line: .* = 0.0001 exceeds 1e-05"):
        gio.read_rays(path)


def test_view_2_of_a_plain_ray_set(tmp_path):
    path = write_text(tmp_path / "r.csv", ORIGIN_HEADER + GOOD_ROW)
    with pytest.raises(InputError, match=r"holds one ray set, not correspondences; there is "
                                         r"no view 2"):
        gio.read_rays(path, view=2)
    with pytest.raises(InputError, match=r"view must be 1 or 2, got 3"):
        gio.read_rays(path, view=3)


def test_missing_unreadable_and_binary_files(tmp_path):
    with pytest.raises(InputError, match=r"nope.csv: no such file$"):
        gio.read_rays(str(tmp_path / "nope.csv"))
    with pytest.raises(InputError, match=r"is a directory"):
        gio.read_correspondences(str(tmp_path))
    binary = tmp_path / "junk.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(InputError, match=r"junk.csv: not a text \(UTF-8\) CSV file, nor HDF5"):
        gio.read_rays(str(binary))
    fake = write_text(tmp_path / "fake.h5", ORIGIN_HEADER + GOOD_ROW)
    with pytest.raises(InputError, match=r"fake.h5: not an HDF5 file \(no HDF5 signature\)"):
        gio.read_rays(fake)
    with pytest.raises(InputError, match=r"groups apply only to HDF5 files"):
        gio.read_rays(write_text(tmp_path / "r.csv", ORIGIN_HEADER + GOOD_ROW), group="/g")
    with pytest.raises(InputError, match=r"not an HDF5 file: only HDF5 holds several"):
        gio.correspondence_groups(str(tmp_path / "r.csv"))


def test_bytes_that_are_not_utf8_after_the_first_chunk(tmp_path):
    path = tmp_path / "late.csv"
    path.write_bytes((ORIGIN_HEADER + GOOD_ROW * 5000).encode() + b"\xff,0,0,0,0,1\n")
    with pytest.raises(InputError, match=r"late.csv: line 5002: not text \(UTF-8\)$"):
        gio.read_rays(str(path))


def test_unreadable_file(tmp_path, monkeypatch):
    path = write_text(tmp_path / "r.csv", ORIGIN_HEADER + GOOD_ROW)
    os.chmod(path, 0)
    if os.geteuid() == 0:                     # root reads any file: make open() refuse instead
        def refuse(file, *args, **kwargs):
            raise PermissionError(13, "Permission denied", file)
        monkeypatch.setattr(io_paths, "open", refuse, raising=False)
    with pytest.raises(InputError, match=r"r.csv: cannot read: Permission denied$"):
        gio.read_rays(path)


# --------------------------------------------------------------------------------------------
# Bad HDF5 input: one line naming the file and the dataset


def h5(tmp_path, build):
    path = str(tmp_path / "bad.h5")
    with h5py.File(path, "w") as f:
        build(f)
    return path


def good_view(g, n=4, rng=None):
    rays = random_rays(rng or np.random.default_rng(0), n)
    g["origins"], g["directions"] = rays.origins, rays.directions


def corr_file(f, n1=4, n2=4):
    good_view(f.create_group("p/view1"), n1)
    good_view(f.create_group("p/view2"), n2)


@pytest.mark.parametrize("build, group, message", [
    (lambda f: corr_file(f, 4, 3), "/p",
     r"bad.h5:/p: views of unequal length: view1 has 4 rays, view2 has 3"),
    (lambda f: corr_file(f), "/q", r"bad.h5: no group /q$"),
    (lambda f: (corr_file(f), f.create_dataset("d", data=[1])), "/d",
     r"bad.h5:/d: is a dataset, not a group"),
    (lambda f: good_view(f.create_group("p/view1")), "/p",
     r"bad.h5:/p: not a correspondence set: no group view2"),
    (lambda f: corr_file(f), None,
     r"bad.h5: not a correspondence set: no group view1 or view2 \(this file's correspondence "
     r"groups: /p; name one as FILE:/group\)"),
    (lambda f: (corr_file(f), f.__setitem__("p/view2/notes", [1])), "/p", None),
    (lambda f: (corr_file(f), f["p/view1"].__delitem__("directions")), "/p",
     r"bad.h5:/p/view1: has origins but no directions"),
    (lambda f: (corr_file(f), f["p/view1"].__delitem__("directions"),
                f["p/view1"].__delitem__("origins")), "/p",
     r"bad.h5:/p/view1: no ray datasets \(need origins and directions, or plucker\)"),
    (lambda f: (corr_file(f), f["p/view1"].__setitem__("plucker", np.zeros((4, 6)))), "/p",
     r"bad.h5:/p/view1: holds both plucker and origins/directions"),
    (lambda f: (corr_file(f), f["p/view2"].__delitem__("origins"),
                f["p/view2"].__setitem__("origins", np.zeros((4, 2)))), "/p",
     r"bad.h5:/p/view2/origins: expected shape \(N, 3\), got \(4, 2\)"),
    (lambda f: (corr_file(f), f["p/view2"].__delitem__("origins"),
                f["p/view2"].__setitem__("origins", np.zeros((5, 3)))), "/p",
     r"bad.h5:/p/view2: origins has 5 rows, directions has 4"),
    (lambda f: (corr_file(f), f["p/view2"].__delitem__("origins"),
                f["p/view2"].__setitem__("origins", np.array([[b"a", b"b", b"c"]] * 4))), "/p",
     r"bad.h5:/p/view2/origins: holds \|S1, not numbers"),
    (lambda f: (corr_file(f), f["p/view1/directions"].__setitem__((2, 1), np.nan)), "/p",
     r"bad.h5:/p/view1/directions: row 2, column 1: NaN or infinite value"),
    (lambda f: (corr_file(f), f["p/view1/directions"].__setitem__(3, 0.0)), "/p",
     r"bad.h5:/p/view1: row 3: zero-length direction"),
    (lambda f: (f.create_group("p/view1").create_dataset("plucker", data=[[0, 0, 1, 0, 0, 1.0]]),
                f.create_group("p/view2").create_dataset("plucker", data=[[0, 0, 1, 1, 0, 0.0]])),
     "/p",
     r"bad.h5:/p/view1: row 0: not a line"),
    (lambda f: (f.create_group("p/view1").create_dataset("plucker", data=np.zeros((0, 6))),
                f.create_group("p/view2").create_dataset("plucker", data=np.zeros((0, 6)))),
     "/p", r"bad.h5:/p/view1/plucker: no rays \(0 rows\)"),
    (lambda f: (corr_file(f), f["p/view1"].__setitem__("camera", [0, 1, 2])), "/p",
     r"bad.h5:/p/view1/camera: 3 rows, the rays have 4"),
    (lambda f: (corr_file(f), f["p/view1"].__setitem__("camera", np.zeros((4, 1)))), "/p",
     r"bad.h5:/p/view1/camera: expected shape \(N,\), got \(4, 1\)"),
    (lambda f: (corr_file(f), f["p/view1"].__setitem__("camera", [0, 1, 2.5, 3])), "/p",
     r"bad.h5:/p/view1/camera: row 2: camera number 2.5 is not an integer"),
    (lambda f: (corr_file(f), f["p/view1"].__setitem__(
        "camera", np.array([0, 2**63, 1, 2], dtype=np.uint64))), "/p",
     r"bad.h5:/p/view1/camera: row 1: camera number 9223372036854775808 is out of range of a "
     r"64-bit signed integer"),
    (lambda f: (corr_file(f), f["p"].__setitem__("truth", [1.0])), "/p",
     r"bad.h5:/p/truth: is a dataset, not a group holding R and t"),
    (lambda f: (corr_file(f), f.create_group("p/truth").__setitem__("R", np.eye(3))), "/p",
     r"bad.h5:/p/truth: no dataset t"),
    (lambda f: (corr_file(f), f.create_group("p/truth").__setitem__("R", np.eye(3)),
                f["p/truth"].__setitem__("t", np.zeros(4))), "/p",
     r"bad.h5:/p/truth: t must have shape \(3,\), got \(4,\)"),
    (lambda f: (corr_file(f), f.create_group("p/truth").__setitem__("R", 2 * np.eye(3)),
                f["p/truth"].__setitem__("t", np.zeros(3))), "/p",
     r"bad.h5:/p/truth: R is not a rotation"),
])
def test_bad_hdf5(tmp_path, build, group, message):
    path = h5(tmp_path, build)
    if message is None:                                  # an extra dataset is harmless
        assert len(gio.read_correspondences(path, group)) == 4
        return
    with pytest.raises(InputError, match=message) as info:
        gio.read_correspondences(path, group)
    assert str(info.value).startswith(path)
    assert "\n" not in str(info.value)


def test_datasets_of_the_root_are_spelt_file_colon_path(tmp_path):
    """A dataset or group in the root is named file.h5:/name, as one in a group is
    file.h5:/group/name."""
    def root_pair(f, R):
        good_view(f.create_group("view1"))
        good_view(f.create_group("view2"))
        f["truth/R"], f["truth/t"] = R, np.zeros(3)

    path = h5(tmp_path, lambda f: root_pair(f, np.eye(2)))
    with pytest.raises(InputError, match=r"bad.h5:/truth: R must have shape \(3, 3\)"):
        gio.read_correspondences(path)
    with pytest.raises(InputError, match=r"bad.h5:/truth: R must have shape \(3, 3\)"):
        gio.read_rays(path)                              # the whole set is checked
    path = h5(tmp_path, lambda f: (good_view(f), f.__setitem__("camera", [0, 1, 2])))
    with pytest.raises(InputError, match=r"bad.h5:/camera: 3 rows, the rays have 4"):
        gio.read_rays(path)


def test_bad_hdf5_ray_set(tmp_path):
    path = h5(tmp_path, lambda f: f.create_group("g").create_dataset("x", data=[1]))
    with pytest.raises(InputError, match=r"bad.h5:/g: holds neither a ray set"):
        gio.read_rays(path, "g")
    path = h5(tmp_path, lambda f: good_view(f))
    with pytest.raises(InputError, match=r"bad.h5: holds one ray set, not correspondences"):
        gio.read_rays(path, view=2)


def test_writing_a_group_into_a_non_hdf5_file_refuses(tmp_path):
    path = write_text(tmp_path / "x.h5", "not hdf5\n")
    with pytest.raises(InputError, match=r"exists and is not HDF5"):
        gio.write_rays(path + ":/g", random_rays(np.random.default_rng(0), 2))
    assert open(path).read() == "not hdf5\n"


def test_bad_write_arguments(tmp_path):
    rays = random_rays(np.random.default_rng(0), 2)
    with pytest.raises(InputError, match=r"form must be one of origins, plucker, got 'pl'"):
        gio.write_rays(str(tmp_path / "r.csv"), rays, "pl")
    with pytest.raises(InputError, match=r"groups apply only to HDF5 output"):
        gio.write_rays(str(tmp_path / "r.csv"), rays, group="g")


# --------------------------------------------------------------------------------------------
# Poses


def write_json(tmp_path, obj, name="pose.json"):
    return write_text(tmp_path / name, obj if isinstance(obj, str) else json.dumps(obj))


def test_read_pose_of_an_estimate_result(tmp_path):
    pose = random_pose(np.random.default_rng(20))
    doc = {**pose.to_json(), "model": {"view1": "central", "view2": "central"},
           "determined": {"rotation": True, "translation": True, "scale": False}}
    got = gio.read_pose(write_json(tmp_path, doc))
    assert_same_bits(got.R_2_1, pose.R_2_1)
    assert_same_bits(got.t_2_1, pose.t_2_1)


def test_read_pose_from_stdin(stdin):
    stdin(json.dumps({"R": np.eye(3).tolist(), "t": [1, 2, 3]}))
    np.testing.assert_array_equal(gio.read_pose("-").t_2_1, [1, 2, 3])


R_OK = np.eye(3).tolist()


@pytest.mark.parametrize("doc, message", [
    ({"t": [0, 0, 0]}, r"no key 'R' \(a pose needs \"R\" and \"t\"\)"),
    ({"R": R_OK}, r"no key 't'"),
    ({"R": R_OK, "t": None}, r"t is null: a pose needs a translation \(an estimate whose scale "
                             r"is undetermined still gives one, that of a unit baseline\)"),
    ({"R": None, "t": [0, 0, 0]}, r"R is null"),
    ({"R": R_OK, "t": [0, 0]}, r"t must have shape \(3,\), got \(2,\)"),
    ({"R": [[1, 0, 0], [0, 1, 0]], "t": [0, 0, 0]}, r"R must have shape \(3, 3\), got \(2, 3\)"),
    ({"R": [[1, 0, 0], [0, 1, 0], [0, 1]], "t": [0, 0, 0]}, r"R must have shape \(3, 3\)"),
    ({"R": "identity", "t": [0, 0, 0]}, r"R must have shape \(3, 3\), got str"),
    ({"R": R_OK, "t": [0, "1", 0]}, r"t\[1\] is \"1\", not a number"),
    ({"R": R_OK, "t": [0, 0, None]}, r"t\[2\] is null, not a number"),
    ({"R": [[1, 0, 0], [0, True, 0], [0, 0, 1]], "t": [0, 0, 0]}, r"R\[1, 1\] is true"),
    ({"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1.00001]], "t": [0, 0, 0]},
     r"R is not a rotation: max\|R\^T R - I\| = 2e-05 exceeds 1e-06"),
    ({"R": [[1, 0, 0], [0, 1, 0], [0, 0, -1]], "t": [0, 0, 0]},
     r"R is a reflection \(det R = -1\), not a rotation"),
    ('{"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, NaN]}', r"t has NaN or infinite"),
    ('{"R": [[1, 0, 0]', r"not valid JSON: line 1, column \d+"),
    ("[1, 2]", r"expected a JSON object, got a list"),
])
def test_bad_pose(tmp_path, doc, message):
    path = write_json(tmp_path, doc)
    with pytest.raises(InputError, match=message) as info:
        gio.read_pose(path)
    assert str(info.value).startswith(f"{path}: ")


def test_pose_accepts_rotation_rounded_to_8_digits(tmp_path):
    R = Rotation.random(random_state=21).as_matrix()
    got = gio.read_pose(write_json(tmp_path, {"R": np.round(R, 8).tolist(), "t": [0, 0, 1]}))
    np.testing.assert_allclose(got.R_2_1, R, atol=1e-8)


def test_missing_pose_file_and_bad_truth_json(tmp_path):
    with pytest.raises(InputError, match=r"pose.json: no such file"):
        gio.read_pose(str(tmp_path / "pose.json"))
    path = write_text(tmp_path / "c.csv", PAIR_HEADER + GOOD_PAIR)
    write_json(tmp_path, {"R": R_OK}, name="c.truth.json")
    with pytest.raises(InputError, match=r"c.truth.json: no key 't'"):
        gio.read_correspondences(path)


def test_pose_from_a_json_object_already_read():
    pose = random_pose(np.random.default_rng(22))
    got = gio.pose_from_json({**pose.to_json(), "determined": {"scale": False}}, "est.json")
    assert_same_bits(got.R_2_1, pose.R_2_1)
    with pytest.raises(InputError, match=r"^est.json: R is a reflection"):
        gio.pose_from_json({"R": (-np.eye(3)).tolist(), "t": [0, 0, 0]}, "est.json")


def test_read_rays_of_view_1_still_rejects_views_of_unequal_length(tmp_path):
    path = h5(tmp_path, lambda f: corr_file(f, 4, 5))
    with pytest.raises(InputError, match=r"bad.h5:/p: views of unequal length: view1 has 4 "
                                         r"rays, view2 has 5"):
        gio.read_rays(path, "p")
    with pytest.raises(InputError, match=r"view1 has 4 rays, view2 has 5"):
        gio.read_rays(path, "p", view=2)


def test_unwritable_targets_are_input_errors_naming_the_target(tmp_path):
    rays = random_rays(np.random.default_rng(23), 2)
    target = str(tmp_path / "missing_dir" / "r.csv")
    with pytest.raises(InputError, match=rf"^{target}: cannot write: No such file or directory"):
        gio.write_rays(target, rays)
    with pytest.raises(InputError, match=r"is a directory; give a file name"):
        gio.write_correspondences(str(tmp_path), random_corr(np.random.default_rng(24)))
    assert os.listdir(tmp_path) == []


def test_many_groups_in_one_atomic_write(tmp_path):
    rng = np.random.default_rng(25)
    path = str(tmp_path / "many.h5")
    gio.write_correspondences(path + ":/old", random_corr(rng, n=3))
    sets = {f"pair{k}": random_corr(rng, n=4 + k) for k in range(12)}
    gio.write_correspondence_groups(path + ":/seq0", sets, "plucker")
    assert gio.correspondence_groups(path) == ["/old"] + [f"/seq0/pair{k}" for k in range(12)]
    for k, corr in enumerate(sets.values()):
        got = gio.read_correspondences(path, f"/seq0/pair{k}")
        assert_same_bits(got.view1.plucker, corr.view1.plucker)
        assert_same_bits(got.truth.R_2_1, corr.truth.R_2_1)
    with pytest.raises(InputError, match=r"group names must be distinct and not the root"):
        gio.write_correspondence_groups(path, {"/": random_corr(rng)})
    with pytest.raises(InputError, match=r"need an HDF5 file"):
        gio.write_correspondence_groups(str(tmp_path / "x.csv"), sets)
