"""Batch processing: inputs, JSON Lines order and names, bad pairs, resume, workers, Dask."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gencam_cli import batch
from gencam_cli.errors import DegenerateError, InputError
from gencam_cli.rays import CorrespondenceSet, RaySet


# ---------------------------------------------------------------------------------------------
# Stand-ins: a reader and a task that need nothing but the shared objects


def fake_read(path: str) -> CorrespondenceSet:
    """Pair ``.../pairK`` is K+3 random rays seeded by K; ``bad`` in the path fails."""
    if "bad" in path:
        raise InputError(f"{path}: row 3: 'x' is not a number")
    k = int(path.rsplit("pair", 1)[1])
    rng = np.random.default_rng(k)
    view = RaySet.from_origins(rng.normal(size=(k + 3, 3)), rng.normal(size=(k + 3, 3)))
    return CorrespondenceSet(view, view, name=path)


def ray_sum(corr: CorrespondenceSet, scale: float = 1.0) -> dict:
    """A per-pair task with an answer that depends on the pair and the options."""
    if len(corr) == 7:
        raise DegenerateError("rays of pair 4 are degenerate", evidence={"rank": 2},
                              result={"n_rays": 7})
    if len(corr) == 8:
        raise ZeroDivisionError("a bug met on pair 5")
    return {"n_rays": len(corr), "sum": float(corr.view1.origins.sum()) * scale}


def fake_names(n: int, bad=()):
    return [f"x.h5:/bad{k}" if k in bad else f"x.h5:/seq/pair{k}" for k in range(n)]


def expected_record(name: str, scale: float = 1.0) -> dict:
    return {"input": name, **ray_sum(fake_read(name), scale)}


# ---------------------------------------------------------------------------------------------
# One pair


class TestProcessPair:
    def test_record_carries_input_then_result(self):
        record = batch.process_pair(ray_sum, "x.h5:/seq/pair2", {"scale": 2.0}, read=fake_read)
        assert list(record)[0] == "input"
        assert record == expected_record("x.h5:/seq/pair2", 2.0)

    def test_input_error_is_one_line_record(self):
        record = batch.process_pair(ray_sum, "x.h5:/bad1", read=fake_read)
        assert record == {"input": "x.h5:/bad1",
                          "error": "x.h5:/bad1: row 3: 'x' is not a number"}
        assert batch.is_failure(record)

    def test_degenerate_keeps_result_and_evidence(self):
        record = batch.process_pair(ray_sum, "p/pair4", read=fake_read)
        assert record == {"input": "p/pair4", "n_rays": 7,
                          "error": "rays of pair 4 are degenerate", "evidence": {"rank": 2}}

    def test_unexpected_exception_becomes_record(self):
        record = batch.process_pair(ray_sum, "p/pair5", read=fake_read)
        assert record == {"input": "p/pair5", "error": "ZeroDivisionError: a bug met on pair 5"}

    def test_failed_check_is_failure(self):
        assert batch.is_failure({"input": "a", "pass": False})
        assert not batch.is_failure({"input": "a", "pass": True})
        assert not batch.is_failure({"input": "a"})


# ---------------------------------------------------------------------------------------------
# Ordering with a bounded window


class _Instant:
    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


@settings(max_examples=50, deadline=None, derandomize=True)
@given(n=st.integers(0, 60), window=st.integers(1, 9))
def test_in_order_keeps_order_and_window(n, window):
    """Whatever n and window, results come in submission order, and at most `window` calls are
    pending besides the one result being handed out (the next call is submitted before it)."""
    submitted, yielded = [], []

    def submit(k):
        submitted.append(k)
        assert len(submitted) - len(yielded) <= window + 1
        return _Instant(k)

    for value in batch._in_order(submit, iter((k,) for k in range(n)), window):
        yielded.append(value)
    assert yielded == list(range(n)) == submitted


def test_records_in_input_order_when_workers_finish_out_of_order():
    """Threads finishing in a seeded random order still give records in input order."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(3)
    delays = rng.uniform(0, 0.01, 40)
    events = [threading.Event() for _ in delays]

    def slow(k):
        events[k].wait(delays[k])
        return k

    with ThreadPoolExecutor(4) as pool:
        out = list(batch._in_order(pool.submit, iter((slow, k) for k in range(40)), 8))
    assert out == list(range(40))


# ---------------------------------------------------------------------------------------------
# Many pairs: jobs, JSON Lines, resume


def _lines(path):
    return [json.loads(line) for line in open(path, encoding="utf-8")]


def test_run_batch_jsonl_in_order_with_bad_pairs(tmp_path):
    names = fake_names(12, bad={3, 9})
    out = tmp_path / "out.jsonl"
    summary = batch.run_batch(ray_sum, names, {"scale": 0.5}, str(out), jobs=1, read=fake_read)
    records = _lines(out)
    assert [r["input"] for r in records] == names
    for name, record in zip(names, records):
        if "bad" in name:
            assert record == {"input": name,
                              "error": f"{name}: row 3: 'x' is not a number"}
        elif name.endswith(("pair4", "pair5")):
            assert "error" in record
        else:
            assert record == json.loads(batch.dumps_record(expected_record(name, 0.5)))
    assert (summary.done, summary.errors, summary.failed) == (12, 4, 4)


def test_jobs_1_and_jobs_2_write_identical_output(tmp_path):
    names = fake_names(30, bad={7})
    outs = []
    for jobs in (1, 2):
        out = tmp_path / f"out{jobs}.jsonl"
        batch.run_batch(ray_sum, names, {"scale": 3.0}, str(out), jobs=jobs, window=3,
                        read=fake_read)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    assert len(outs[0].splitlines()) == 30


def dies_on_pair_6(corr: CorrespondenceSet) -> dict:
    """A per-pair task whose worker process dies on pair 6 (as if killed or out of memory)."""
    import os

    if len(corr) == 9:
        os._exit(3)
    return ray_sum(corr)


def test_a_worker_that_dies_costs_only_its_pair(tmp_path):
    names = fake_names(20)
    out = tmp_path / "out.jsonl"
    summary = batch.run_batch(dies_on_pair_6, names, {}, str(out), jobs=2, window=4,
                              read=fake_read)
    records = _lines(out)
    assert [r["input"] for r in records] == names
    assert records[6] == {"input": names[6], "error": "the worker process died on this pair "
                          "(killed, out of memory, or a crash in native code)"}
    for k in set(range(20)) - {4, 5, 6}:
        assert records[k] == json.loads(batch.dumps_record(expected_record(names[k])))
    assert summary.errors == 3  # pairs 4 and 5 fail as always, pair 6 took its worker down


def test_resume_after_kill_has_no_duplicates(tmp_path):
    """A run killed while writing record 6 left 5 whole lines and half of the 6th: resuming
    cuts the half line, computes only the missing pairs and ends identical to a full run."""
    names = fake_names(15, bad={2})
    full = tmp_path / "full.jsonl"
    batch.run_batch(ray_sum, names, {}, str(full), jobs=1, read=fake_read)
    lines = full.read_bytes().splitlines(keepends=True)
    killed = tmp_path / "killed.jsonl"
    killed.write_bytes(b"".join(lines[:5]) + lines[5][: len(lines[5]) // 2])

    ran = []
    summary = batch.run_batch(ray_sum, names, {}, str(killed), jobs=1, resume=True,
                              read=fake_read, on_record=lambda r: ran.append(r["input"]))
    assert killed.read_bytes() == full.read_bytes()
    assert ran == names[5:]
    assert summary.skipped == 5
    # before the kill: bad pair 2 and degenerate pair 4; after: the bug on pair 5
    assert (summary.previous_failed, summary.errors, summary.failed) == (2, 1, 3)


def test_resume_judges_only_this_batchs_pairs(tmp_path):
    """A failure already in OUT counts (exit 1) only if its pair is in the resumed batch."""
    names = fake_names(6, bad={1})
    out = tmp_path / "out.jsonl"
    batch.run_batch(ray_sum, names[:3], {}, str(out), jobs=1, read=fake_read)
    again = batch.run_batch(ray_sum, names[:3], {}, str(out), jobs=1, resume=True,
                            read=fake_read)
    assert (again.skipped, again.previous_failed, again.failed) == (3, 1, 1)
    others = batch.run_batch(ray_sum, [names[0], names[2], names[3]], {}, str(out), jobs=1,
                             resume=True, read=fake_read)
    assert (others.skipped, others.done, others.previous_failed, others.failed) == (2, 1, 0, 0)
    assert [r["input"] for r in _lines(out)] == names[:4]


def test_resume_of_a_finished_run_does_nothing(tmp_path):
    names = fake_names(4)
    out = tmp_path / "out.jsonl"
    batch.run_batch(ray_sum, names, {}, str(out), jobs=1, read=fake_read)
    before = out.read_bytes()
    summary = batch.run_batch(ray_sum, names, {}, str(out), jobs=1, resume=True,
                              read=fake_read)
    assert out.read_bytes() == before
    assert (summary.done, summary.skipped, summary.failed) == (0, 4, 0)


def test_resume_refuses_a_file_that_is_not_batch_output(tmp_path):
    out = tmp_path / "out.jsonl"
    out.write_text('{"input": "a"}\nnot json\n{"input": "b"}\n')
    with pytest.raises(InputError, match=r"out.jsonl: line 2 is not a batch record"):
        batch.read_previous(str(out))
    assert out.read_text().count("\n") == 3  # left untouched


def test_resume_needs_an_output_file():
    with pytest.raises(InputError, match="--resume needs -o"):
        batch.run_batch(ray_sum, fake_names(2), {}, "-", resume=True, read=fake_read)


def test_dask_local_cluster_matches_jobs_1(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    names = fake_names(20, bad={11})
    ref = tmp_path / "ref.jsonl"
    batch.run_batch(ray_sum, names, {"scale": 2.0}, str(ref), jobs=1, read=fake_read)
    out = tmp_path / "dask.jsonl"
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                  dashboard_address=None) as cluster:
        summary = batch.run_batch(ray_sum, names, {"scale": 2.0}, str(out),
                                  scheduler=cluster.scheduler_address, window=4,
                                  read=fake_read)
    assert out.read_bytes() == ref.read_bytes()
    assert summary.errors == 3  # bad pair 11, degenerate pair 4, the bug on pair 5


def test_scheduler_without_dask_installed(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "dask.distributed", None)  # import fails
    with pytest.raises(InputError, match=r"--scheduler needs Dask distributed: pip install"):
        list(batch.iter_records(ray_sum, fake_names(2), scheduler="tcp://127.0.0.1:9",
                                read=fake_read))


def test_unreachable_scheduler_is_input_error():
    pytest.importorskip("dask.distributed")
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(InputError, match="--scheduler tcp://127.0.0.1:9: cannot connect"):
            list(batch.iter_records(ray_sum, fake_names(2), scheduler="tcp://127.0.0.1:9",
                                    read=fake_read))


# ---------------------------------------------------------------------------------------------
# Inputs on disk: files, directories, globs, HDF5 groups (read by gencam_cli.io)


def _random_pair(rng, n: int) -> CorrespondenceSet:
    def view():
        return RaySet.from_origins(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))

    return CorrespondenceSet(view(), view())


def ray_count(corr: CorrespondenceSet) -> dict:
    """A per-pair task answering from the data as read: count and first origin."""
    return {"n_rays": len(corr), "first_origin": corr.view1.origins[0]}


@pytest.fixture
def data_dir(tmp_path):
    """data/a/pair{1,2,10}.csv, data/b.h5 with four groups, data/c.hdf5 with one set at its
    root; pair sizes differ so that every record says which pair it read."""
    from gencam_cli import io

    rng = np.random.default_rng(7)
    data = tmp_path / "data"
    (data / "a").mkdir(parents=True)
    sizes = {}
    for k in (1, 2, 10):
        path = str(data / "a" / f"pair{k}.csv")
        io.write_correspondences(path, _random_pair(rng, 5 + k))
        sizes[path] = 5 + k
    for i, group in enumerate(["/seq1/pair0", "/seq1/pair2", "/seq1/pair10", "/seq2/pair0"]):
        io.write_correspondences(str(data / "b.h5"), _random_pair(rng, 20 + i), group=group)
        sizes[f"{data / 'b.h5'}:{group}"] = 20 + i
    io.write_correspondences(str(data / "c.hdf5"), _random_pair(rng, 30))
    sizes[str(data / "c.hdf5")] = 30
    (data / "notes.txt").write_text("not a correspondence file\n")
    return data, sizes


class TestExpandInputs:
    def test_directory_in_natural_order_with_every_group(self, data_dir):
        data, sizes = data_dir
        assert batch.expand_inputs([str(data)]) == list(sizes)

    def test_quoted_glob_and_order_as_given(self, data_dir):
        data, sizes = data_dir
        names = batch.expand_inputs([str(data / "c.hdf5"), str(data / "a" / "pair*.csv")])
        assert names == [str(data / "c.hdf5")] + [n for n in sizes if n.endswith(".csv")]

    def test_patterns_skip_truth_files(self, tmp_path):
        """A CSV's truth JSON is not an input, whether a quoted pattern or the shell lists it."""
        from gencam_cli import io
        from gencam_cli.simulate import simulate

        for k in (1, 2):
            io.write_correspondences(str(tmp_path / f"frame{k}.csv"),
                                     simulate("central", n=20, seed=k).corr)
        expected = [str(tmp_path / "frame1.csv"), str(tmp_path / "frame2.csv")]
        assert (tmp_path / "frame1.truth.json").exists()
        assert batch.expand_inputs([str(tmp_path / "frame*")]) == expected
        shell = sorted(str(p) for p in tmp_path.iterdir())  # frame1.csv frame1.truth.json ...
        assert len(shell) == 4 and batch.expand_inputs(shell) == expected

    def test_explicit_group_and_duplicates_kept_once(self, data_dir):
        data, _ = data_dir
        one = f"{data / 'b.h5'}:/seq1/pair2"
        names = batch.expand_inputs([one, str(data / "b.h5")])
        assert names[0] == one and names.count(one) == 1 and len(names) == 4

    @pytest.mark.parametrize("typed, message", [
        ("missing.csv", r"missing.csv: no such file or directory"),
        ("nothing*.csv", r"nothing\*.csv: no correspondence file \(.csv, .h5, .hdf5\) matches"),
        ("missing.h5:/g", r"missing.h5: no such file"),
    ])
    def test_bad_paths_are_input_errors(self, tmp_path, monkeypatch, typed, message):
        monkeypatch.chdir(tmp_path)
        with pytest.raises(InputError, match=message):
            batch.expand_inputs([typed])

    def test_stdin_only_alone(self, data_dir):
        assert batch.expand_inputs(["-"]) == ["-"]
        with pytest.raises(InputError, match="standard input cannot be combined"):
            batch.expand_inputs(["-", str(data_dir[0])])

    def test_empty_directory(self, tmp_path):
        with pytest.raises(InputError, match="holds no correspondence file"):
            batch.expand_inputs([str(tmp_path)])


@pytest.mark.parametrize("jobs", [1, 2])
def test_corrupt_files_in_the_middle(data_dir, tmp_path, jobs):
    """A CSV with a bad cell and an '.h5' that is not HDF5 each give their error record; every
    other pair is read and answered, in input order."""
    data, sizes = data_dir
    bad_csv = data / "a" / "pair2.csv"
    text = bad_csv.read_text().splitlines()
    text[3] = "x" + text[3][1:]
    bad_csv.write_text("\n".join(text) + "\n")
    (data / "b0.h5").write_text("this is not HDF5\n")
    names = batch.expand_inputs([str(data)])
    assert str(data / "b0.h5") in names

    out = tmp_path / "out.jsonl"
    summary = batch.run_batch(ray_count, names, {}, str(out), jobs=jobs)
    records = _lines(out)
    assert [r["input"] for r in records] == names
    broken = {r["input"]: r["error"] for r in records if "error" in r}
    assert list(broken) == [str(bad_csv), str(data / "b0.h5")]
    assert broken[str(bad_csv)].startswith(f"{bad_csv}: line 4")
    assert "not an HDF5 file" in broken[str(data / "b0.h5")]
    for r in records:
        if "error" not in r:
            assert r["n_rays"] == sizes[r["input"]]
    assert summary.errors == 2 and summary.done == len(names)


@pytest.mark.parametrize("jobs", [1, 2])
def test_per_pair_options_and_a_pair_without_them(jobs):
    """Options may differ per pair; a pair whose options cannot be made gets an error record."""
    names = fake_names(6)

    def options(name):
        k = int(name.rsplit("pair", 1)[1])
        if k == 3:
            raise InputError(f"poses.jsonl: no pose for {name}")
        return {"scale": float(k)}

    records = list(batch.iter_records(ray_sum, names, options, jobs=jobs, read=fake_read))
    assert [r["input"] for r in records] == names
    assert records[3] == {"input": names[3], "error": f"poses.jsonl: no pose for {names[3]}"}
    for k in (0, 1, 2):
        assert records[k] == expected_record(names[k], float(k))


# ---------------------------------------------------------------------------------------------
# The command-line glue shared by estimate and check (cli/_batch.py, cli/_progress.py), on a stand-in command


def _stand_in_command():
    import click

    from gencam_cli.cli import _batch, _progress
    from gencam_cli.cli._common import handle_errors

    @click.command()
    @click.argument("inputs", nargs=-1, required=True)
    @_batch.batch_options
    @handle_errors
    def command(inputs, output, many):
        names = batch.expand_inputs(inputs)
        if many.wanted(names, output):
            _progress.run_many(ray_count, names, {}, output, many)
        else:
            click.echo(json.dumps({"single": names[0]}))

    return command


class TestCommandGlue:
    def run(self, *args):
        from click.testing import CliRunner

        return CliRunner().invoke(_stand_in_command(), [str(a) for a in args])

    def test_many_inputs_give_json_lines_on_stdout_and_a_summary_on_stderr(self, data_dir):
        data, sizes = data_dir
        result = self.run(data, "--jobs", "2", "--progress")
        assert result.exit_code == 0, result.output
        records = [json.loads(line) for line in result.stdout.splitlines()]
        assert [r["input"] for r in records] == list(sizes)
        assert [r["n_rays"] for r in records] == list(sizes.values())
        assert "gencam batch" in result.stderr and "pairs" in result.stderr

    def test_records_stay_on_stdout_when_stderr_is_a_terminal(self, data_dir, monkeypatch):
        """rich's live display redirects stdout into its (stderr) console on a terminal
        unless told not to: the records must still go to stdout only."""
        data, sizes = data_dir
        monkeypatch.setenv("FORCE_COLOR", "1")  # rich then treats stderr as a terminal
        result = self.run(data, "--jobs", "1", "--progress")
        assert result.exit_code == 0
        assert [json.loads(line)["input"] for line in result.stdout.splitlines()] == list(sizes)
        assert '"input"' not in result.stderr and "8/8" in result.stderr

    def test_one_input_stays_single_unless_asked(self, data_dir, tmp_path):
        data, _ = data_dir
        one = data / "c.hdf5"
        assert json.loads(self.run(one).stdout) == {"single": str(one)}
        for extra in (["--jsonl"], ["-o", tmp_path / "o.jsonl"]):
            result = self.run(one, *extra)
            assert result.exit_code == 0
        assert _lines(tmp_path / "o.jsonl")[0]["input"] == str(one)

    def test_a_bad_pair_exits_1_with_a_one_line_error(self, data_dir):
        data, _ = data_dir
        (data / "b0.h5").write_text("this is not HDF5\n")
        result = self.run(data)
        assert result.exit_code == 1
        records = [json.loads(line) for line in result.stdout.splitlines()]
        assert sum("error" in r for r in records) == 1
        assert f"gencam: error: {data / 'b0.h5'}: not an HDF5 file" in result.stderr
        assert "Traceback" not in result.stderr

    def test_usage_errors_exit_2(self, data_dir, tmp_path):
        data, _ = data_dir
        for args, message in [((data, "--resume"), "--resume needs -o"),
                              ((tmp_path / "missing.csv",), "missing.csv: no such file")]:
            result = self.run(*args)
            assert result.exit_code == 2
            assert message in result.stderr and len(result.stderr.splitlines()) == 1


# ---------------------------------------------------------------------------------------------
# gencam estimate / gencam check with many inputs (the real per-pair tasks)


@pytest.fixture
def scenes(tmp_path):
    """Five seeded noisy scenes: two CSV files and three groups of one HDF5 recording."""
    from gencam_cli import io
    from gencam_cli.simulate import simulate

    names = []
    for k in range(5):
        sim = simulate("non_central", n=60, noise=1e-4, seed=40 + k)
        if k < 2:
            path = str(tmp_path / f"frame{k}.csv")
        else:
            path = f"{tmp_path / 'rec.h5'}:/seq0/pair{k}"
        io.write_correspondences(path, sim.corr)
        names.append(path)
    return tmp_path, names


def _gencam(*args, input=None):
    from click.testing import CliRunner

    from gencam_cli.cli import main

    return CliRunner().invoke(main, [str(a) for a in args], input=input)


def _stdout_records(result):
    return [json.loads(line) for line in result.stdout.splitlines()]


#: A classification tolerance above the scenes' noise, so that each estimate classifies its
#: rays once (non_central) and skips the noise ladder and the sub-class checks of a forced
#: --model (those are tested in test_estimate; a forced model cost 5 s of CPU per pair here,
#: this 0.4 s): these tests are about the batch.
FAST = ("--tol", "1e-3")


class TestEstimateMany:
    def test_each_record_is_the_single_pair_result(self, scenes):
        tmp_path, names = scenes
        result = _gencam("estimate", *FAST, *names[:2], tmp_path / "rec.h5", "--jobs", "2")
        assert result.exit_code == 0, result.stderr
        records = _stdout_records(result)
        assert [r["input"] for r in records] == names
        for name, record in zip(names, records):
            single = _gencam("estimate", *FAST, name)
            assert single.exit_code == 0
            assert record == json.loads(single.stdout)

    def test_jobs_1_and_jobs_2_identical(self, scenes):
        tmp_path, _ = scenes
        outputs = [_gencam("estimate", *FAST, tmp_path, "--jobs", jobs).stdout for jobs in (1, 2)]
        assert outputs[0] == outputs[1] and len(outputs[0].splitlines()) == 5

    def test_corrupt_file_in_the_middle(self, scenes):
        tmp_path, names = scenes
        (tmp_path / "frame0b.csv").write_text("ox1,oy1\n1,2\n")
        result = _gencam("estimate", *FAST, tmp_path, "-o", tmp_path / "out.jsonl")
        assert result.exit_code == 1
        records = _lines(tmp_path / "out.jsonl")
        assert [r["input"] for r in records] == [names[0], str(tmp_path / "frame0b.csv"),
                                                 *names[1:]]
        assert "error" in records[1] and records[1]["error"].startswith(
            str(tmp_path / "frame0b.csv"))
        assert all("error" not in r and "R" in r for i, r in enumerate(records) if i != 1)
        assert "Traceback" not in result.stderr

    def test_killed_run_resumed(self, scenes):
        tmp_path, names = scenes
        out = tmp_path / "out.jsonl"
        assert _gencam("estimate", *FAST, tmp_path, "-o", out).exit_code == 0
        full = out.read_bytes()
        lines = full.splitlines(keepends=True)
        out.write_bytes(b"".join(lines[:2]) + lines[2][:100])  # killed while writing pair 3
        result = _gencam("estimate", *FAST, tmp_path, "-o", out, "--resume", "--jobs", "2")
        assert result.exit_code == 0, result.stderr
        assert out.read_bytes() == full

    def test_same_rig_classifies_once_and_says_so(self, scenes):
        tmp_path, names = scenes
        result = _gencam("estimate", tmp_path, "--same-rig")
        assert result.exit_code == 0, result.stderr
        records = _stdout_records(result)
        assert all(r["model_shared_from"] == names[:3] for r in records)
        assert all(r["model"] == {"view1": "non_central", "view2": "non_central"}
                   for r in records)
        assert "classes shared by the batch" in result.stderr

    def test_classify_once_for_the_batch(self, tmp_path):
        """A rig's classify result given once serves every pair of that rig (no per-pair
        classify): three pairs cut from one noise-free axial scene, each estimated right."""
        from gencam_cli import io
        from gencam_cli.simulate import simulate

        sim = simulate("axial", n=180, seed=3)
        rec = str(tmp_path / "rig.h5")
        for k in range(3):
            io.write_correspondences(f"{rec}:/pair{k}", sim.corr.subset(slice(60 * k, 60 * k + 60)))
        classified = _gencam("classify", f"{rec}:/pair0")
        assert classified.exit_code == 0 and json.loads(classified.stdout)["class"] == "axial"
        (tmp_path / "cam.json").write_text(classified.stdout)
        for extra in (["--classify1", tmp_path / "cam.json"], ["--same-rig"]):
            result = _gencam("estimate", rec, *extra)
            assert result.exit_code == 0, result.stderr
            records = _stdout_records(result)
            assert len(records) == 3
            for r in records:
                assert r["model"] == {"view1": "axial", "view2": "axial"}
                np.testing.assert_allclose(r["R"], sim.corr.truth.R_2_1, atol=1e-6)
                np.testing.assert_allclose(r["t"], sim.corr.truth.t_2_1, atol=1e-6)

    def test_same_rig_chooses_classes_as_a_single_estimate_does(self, tmp_path):
        """Noisy rays: the shared classes are those a single estimate's model selection picks
        (not the noise-free default classification, which calls noisy rays non-central).
        The F-test on the classes' linear poses said non_central for two of these three
        pairs (the axial estimate's RMS 11 % above the non-central one, F = 19 > 11.6): the
        refined pose fits the rays as given whatever their class, so the axis the rays fit
        within 1e-2 of their extent is kept."""
        from gencam_cli import io
        from gencam_cli.simulate import simulate

        sim = simulate("axial", n=300, noise=1e-3, seed=5)
        rec = str(tmp_path / "rig.h5")
        for k in range(3):
            io.write_correspondences(f"{rec}:/pair{k}",
                                     sim.corr.subset(slice(100 * k, 100 * k + 100)))
        single = json.loads(_gencam("estimate", f"{rec}:/pair0").stdout)
        result = _gencam("estimate", rec, "--same-rig")
        assert result.exit_code == 0, result.stderr
        records = _stdout_records(result)
        assert [r["model"] for r in records] == [single["model"]] * 3
        assert single["model"] == {"view1": "axial", "view2": "axial"}

    def test_dask_cluster(self, scenes):
        distributed = pytest.importorskip("dask.distributed")
        tmp_path, _ = scenes
        reference = _gencam("estimate", *FAST, tmp_path, "--jobs", "1").stdout
        with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=2,
                                      dashboard_address=None) as cluster:
            result = _gencam("estimate", *FAST, tmp_path, "--scheduler", cluster.scheduler_address)
        assert result.exit_code == 0, result.stderr
        assert result.stdout == reference


class TestCheckMany:
    def test_each_pair_against_its_own_estimate(self, scenes):
        tmp_path, names = scenes
        est = tmp_path / "est.jsonl"
        assert _gencam("estimate", *FAST, tmp_path, "-o", est).exit_code == 0
        result = _gencam("check", tmp_path, "--pose", est, "--max-angle", "1")
        assert result.exit_code == 0, result.stderr
        for estimate, record in zip(_lines(est), _stdout_records(result)):
            assert record["input"] == estimate["input"]
            assert record["pose"] == {"R": estimate["R"], "t": estimate["t"]}
            assert record["pose_source"] == str(est)
            assert record["pass"] is True

    def test_over_the_limit_and_missing_pose_exit_1(self, scenes):
        tmp_path, names = scenes
        est = tmp_path / "est.jsonl"
        assert _gencam("estimate", *FAST, *names[:3], "-o", est).exit_code == 0
        result = _gencam("check", tmp_path, "--pose", est, "--max-angle", "1e-9")
        assert result.exit_code == 1
        records = _stdout_records(result)
        assert [r["pass"] for r in records[:3]] == [False] * 3
        assert records[3] == {"input": names[3], "error": f"{est}: no pose for {names[3]}"}
        for record in records[:3]:
            value = record["limits"]["max_angle_deg"]["value"]
            n, within = record["n_correspondences"], record["limits"]["max_angle_deg"]["within"]
            assert (f"gencam: check failed: {record['input']}: max_angle_deg {value:.4g} > 1e-09"
                    f" ({n - within} of {n} over)" in result.stderr.splitlines())

    def test_truth_and_one_pose_for_all(self, scenes):
        tmp_path, names = scenes
        truth = _stdout_records(_gencam("check", tmp_path, "--pose", "truth"))
        assert [r["pose_source"] for r in truth] == ["truth"] * 5
        assert all(r["distance"]["max"] < 1e-2 for r in truth)
        pose = tmp_path / "pose.json"
        pose.write_text(json.dumps({"R": np.eye(3).tolist(), "t": [0, 0, 0]}))
        one = _gencam("check", tmp_path, "--pose", pose, "--jsonl")
        assert [r["pose"]["t"] for r in _stdout_records(one)] == [[0.0, 0.0, 0.0]] * 5

    def test_per_ray_needs_one_input(self, scenes):
        tmp_path, _ = scenes
        result = _gencam("check", tmp_path, "--pose", "truth", "--per-ray", tmp_path / "r.csv")
        assert result.exit_code == 2 and "--per-ray takes a single input" in result.stderr


def test_a_real_kill_then_resume(tmp_path):
    """`kill -9` of a running `gencam estimate --jobs 2`, then `--resume`: the output is that
    of an uninterrupted run, and the killed run's workers do not outlive it."""
    import signal
    import subprocess
    import sys
    import time

    from gencam_cli import io
    from gencam_cli.simulate import simulate

    rec = str(tmp_path / "rec.h5")
    psutil = pytest.importorskip("psutil")  # comes with dask distributed
    for k in range(80):
        io.write_correspondences(f"{rec}:/pair{k}",
                                 simulate("non_central", n=40, noise=1e-4, seed=k).corr)
    command = [sys.executable, "-m", "gencam_cli", "estimate", *FAST, "--no-robust",
               "--no-refine", rec, "--jobs", "2", "-o"]
    full, out = tmp_path / "full.jsonl", tmp_path / "out.jsonl"
    subprocess.run(command + [str(full)], check=True, capture_output=True)

    run = subprocess.Popen(command + [str(out)], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while (not out.exists() or out.read_bytes().count(b"\n") < 3) and run.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    children = psutil.Process(run.pid).children(recursive=True)  # fork server, workers
    run.send_signal(signal.SIGKILL)
    run.wait()
    written = out.read_bytes().count(b"\n")
    assert 3 <= written < 80  # killed in the middle
    assert children
    _, alive = psutil.wait_procs(children, timeout=10)
    for process in alive:  # leave nothing behind, even when failing
        process.kill()
    assert not alive, f"processes of the killed run still alive: {alive}"

    resumed = subprocess.run(command + [str(out), "--resume"], capture_output=True)
    assert resumed.returncode == 0, resumed.stderr
    assert out.read_bytes() == full.read_bytes()


def test_dask_task_lost_stops_the_batch():
    """A cluster failure that is not the pair's (here: the task cancelled) must not be
    written as that pair's error (resume would then skip it): the batch stops instead."""
    distributed = pytest.importorskip("dask.distributed")
    from gencam_cli.errors import GencamError

    names = fake_names(2)
    with distributed.LocalCluster(processes=False, n_workers=1, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        submitter = batch._DaskSubmitter(client)
        done = submitter(batch.process_pair, ray_sum, names[0], {}, None, fake_read)
        assert done.result() == expected_record(names[0])
        lost = submitter(batch.process_pair, slow_ray_sum, names[1], {}, None, fake_read)
        lost.future.cancel()
        with pytest.raises(GencamError, match=r"the cluster failed while computing "
                                              r"x.h5:/seq/pair1: \w*CancelledError"):
            lost.result()
        # A task the scheduler gave up on (KilledWorker) is that pair's failure: a record.
        given_up = submitter(raise_killed_worker, ray_sum, names[1]).result()
        assert list(given_up) == ["input", "error"] and given_up["input"] == names[1]
        assert given_up["error"].startswith("the Dask cluster gave up on this pair (its "
                                            "workers died computing it): ")
        assert "tcp://worker:1" in given_up["error"]


def raise_killed_worker(task, name):
    from types import SimpleNamespace

    from dask.distributed import KilledWorker

    raise KilledWorker(name, SimpleNamespace(address="tcp://worker:1"), 3)


def slow_ray_sum(corr):
    import time

    time.sleep(1)
    return ray_sum(corr)
