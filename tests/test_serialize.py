"""JSON output shared by cli/ and batch/ (gencam_cli/serialize.py)."""

from __future__ import annotations

import json

import numpy as np

from gencam_cli import serialize


def test_small_mask_is_a_list_of_flags():
    mask = np.array([True, False, True])
    assert serialize.mask_json(mask) == {"inlier_mask": [1, 0, 1]}


def test_large_mask_is_the_outliers_indices_and_reads_back():
    rng = np.random.default_rng(0)
    n = serialize.MASK_LIST_MAX + 1
    mask = rng.random(n) > 0.3
    out = json.loads(serialize.dumps(serialize.mask_json(mask)))
    assert set(out) == {"outlier_indices"}
    assert out["outlier_indices"] == np.flatnonzero(~mask).tolist()
    np.testing.assert_array_equal(serialize.mask_from_json(out, n), mask)
    small = serialize.mask_json(mask[:10])
    np.testing.assert_array_equal(serialize.mask_from_json(small, 10), mask[:10])
    assert serialize.mask_from_json({}, n) is None


def test_non_finite_numbers_become_null_in_arrays_lists_and_scalars():
    obj = {"a": np.array([1.0, np.nan]), "b": [np.inf, 2], "c": np.float64(-np.inf),
           "d": np.arange(3), "e": np.array([True, False]), "f": np.int64(4)}
    assert json.loads(serialize.dumps(obj)) == {"a": [1.0, None], "b": [None, 2], "c": None,
                                                "d": [0, 1, 2], "e": [True, False], "f": 4}
    assert json.loads(serialize.dumps_record(obj)) == json.loads(serialize.dumps(obj))
    assert "\n" not in serialize.dumps_record(obj)


def test_rows_of_a_matrix_stay_on_one_line():
    text = serialize.dumps({"R": np.eye(3)})
    assert "[1.0, 0.0, 0.0]" in text and len(text.splitlines()) == 7


def test_estimate_above_the_list_limit_writes_outlier_indices(tmp_path, monkeypatch):
    """`gencam estimate` past MASK_LIST_MAX (lowered here to keep the test small): the JSON
    holds the outliers' indices, which --inliers-out turns back into the whole mask."""
    from click.testing import CliRunner

    from gencam_cli import io
    from gencam_cli.cli import main
    from gencam_cli.simulate import simulate

    sim = simulate("non_central", n=200, seed=61, noise_deg=0.05, outliers=0.3)
    path = tmp_path / "pair.h5"
    io.write_correspondences(str(path), sim.corr)
    args = ["estimate", str(path), "--model", "non_central", "--seed", "3"]
    small = json.loads(CliRunner().invoke(main, args).stdout)
    monkeypatch.setattr(serialize, "MASK_LIST_MAX", 100)
    large = json.loads(CliRunner().invoke(main, args).stdout)
    assert "inlier_mask" not in large
    mask = np.asarray(small["inlier_mask"], dtype=bool)
    assert large["outlier_indices"] == np.flatnonzero(~mask).tolist()
    mask_file = tmp_path / "inliers.csv"
    result = CliRunner().invoke(main, args + ["--inliers-out", str(mask_file)])
    assert result.exit_code == 0, result.output
    assert "outlier_indices" not in json.loads(result.stdout)
    rows = np.loadtxt(mask_file, delimiter=",", skiprows=1, dtype=int)
    np.testing.assert_array_equal(rows[:, 1], mask.astype(int))
