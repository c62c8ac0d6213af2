"""A seeded fuzzer of gencam's command line: malformed files and options against every command.

Each case takes a valid base file (CSV or HDF5 correspondences, a ray set, a pose or truth
JSON), breaks it with one mutation (truncation, bit flips, NaN / inf / huge values, duplicated,
dropped or shuffled columns, rows of the wrong length, mixed forms, wrong types, garbage,
huge or deeply nested JSON, ...) or gives an out-of-range option, runs the command in-process
with click's CliRunner under a time limit, and judges the answer by the contract
(CONVENTIONS.md, exit status):

- ``traceback``: an exception escaped the command (anything but a click exit);
- ``hang``: the case ran longer than its time limit;
- ``wrong_exit``: an exit status outside what the mutation allows (2 for bad input);
- ``multi_line``: an exit-2 answer that is not exactly one line on stderr;
- ``stdout_on_error``: something on standard output with exit 2;
- ``warning``: a Python warning (numpy's RuntimeWarning, ...) raised during the command;
- ``bad_result``: exit 0 with JSON that is unreadable or holds null where a number belongs.

Commands live in :data:`COMMANDS` (name -> how to call it on a file, which inputs it reads,
which option mutations apply), so a new command is one entry. ``python tests/_fuzz.py
--cases 10000`` (``make fuzz``) prints the counts; tests/test_fuzz.py runs a short seeded run.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import shutil
import signal
import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

import h5py
import numpy as np
from click.testing import CliRunner

if __package__ in (None, ""):                            # run as a script: tests/ on the path
    sys.path.insert(0, str(Path(__file__).resolve().parent))

from _fuzz_mutations import (CSV_MUTATIONS, H5_MUTATIONS, JSON_MUTATIONS, OPTION_VALUES,
                             Mutant)

from gencam_cli import io, simulate
from gencam_cli.cli import main

ANY = frozenset({0, 1, 2})
OK = frozenset({0, 1})
BAD = frozenset({2})
CATEGORIES = ("traceback", "hang", "wrong_exit", "multi_line", "stdout_on_error", "warning",
              "bad_result")


# --------------------------------------------------------------------------------------------
# Base files


def write_bases(folder: Path, seed: int = 0) -> dict[str, Path]:
    """The valid files every mutation starts from, small enough that each command takes
    milliseconds to a second. Keys name the kind: corr_csv, corr_plucker_csv, corr_h5, rays_csv,
    rays_h5, pose_json, classify_json."""
    # Central pairs: the cheapest to estimate (a valid case costs ~0.1 s, a broken one ms).
    sim = simulate.simulate("central", n=30, noise_deg=0.02, seed=seed)
    stereo = simulate.simulate("axial", n=24, seed=seed + 1, model1="stereo")
    slit = simulate.simulate("x_slit", n=40, seed=seed + 2)
    bases = {
        "corr_csv": folder / "corr.csv",
        "corr_plucker_csv": folder / "corr_plucker.csv",
        "corr_h5": folder / "corr.h5",
        "rays_csv": folder / "rays.csv",
        "rays_h5": folder / "rays.h5",
        "pose_json": folder / "pose.json",
        "classify_json": folder / "classify.json",
    }
    io.write_correspondences(str(bases["corr_csv"]), sim.corr)
    io.write_correspondences(str(bases["corr_plucker_csv"]), sim.corr, form="plucker")
    io.write_correspondences(str(bases["corr_h5"]), stereo.corr)
    io.write_rays(str(bases["rays_csv"]), slit.corr.view1)
    io.write_rays(str(bases["rays_h5"]), stereo.corr.view1)
    pose = {**sim.corr.truth.to_json(), "determined": {"rotation": True, "translation": True,
                                                       "scale": True}}
    bases["pose_json"].write_text(json.dumps(pose))
    result = CliRunner().invoke(main, ["classify", str(bases["corr_csv"]), "--tol", "0.01"])
    bases["classify_json"].write_text(result.stdout)
    return bases


# --------------------------------------------------------------------------------------------
# Commands: how each is called, what it reads


@dataclasses.dataclass(frozen=True)
class Command:
    """How to fuzz one command.

    ``argv(paths)`` gives the arguments for a dict of input paths (keys: ``data`` the file
    under test, ``pose`` a POSE.json, ``classify`` a classify JSON); ``data`` lists the base
    kinds the command reads as its main input; ``json_inputs`` the keys of side inputs whose
    JSON is fuzzed; ``options`` the names in :data:`OPTION_VALUES` that apply, appended to a
    valid call.
    """

    argv: callable
    data: tuple[str, ...]
    json_inputs: tuple[str, ...] = ()
    options: tuple[str, ...] = ()
    #: Exit statuses of a valid call (estimate: 1 on a degenerate answer; check: over limits).
    valid_exit: frozenset = OK


COMMANDS = {
    "classify": Command(
        argv=lambda p: ["classify", p["data"]],
        data=("corr_csv", "corr_plucker_csv", "corr_h5", "rays_csv", "rays_h5"),
        options=("--tol", "--tol-angle", "--view", "--group", "-o")),
    "estimate": Command(
        argv=lambda p: ["estimate", p["data"], "--classify1", p["classify"]]
        if "classify" in p else ["estimate", p["data"]],
        data=("corr_csv", "corr_plucker_csv", "corr_h5"),
        json_inputs=("truth", "classify"),
        options=("--seed", "--tol", "--confidence", "--max-iterations", "--threshold",
                 "--threshold-deg", "--model", "--model1", "-o", "--inliers-out")),
    "check": Command(
        argv=lambda p: ["check", p["data"], "--pose", p.get("pose", "truth")],
        data=("corr_csv", "corr_plucker_csv", "corr_h5"),
        json_inputs=("truth", "pose"),
        options=("--max-rms", "--max-distance", "--max-angle", "--max-rms-angle",
                 "--min-inliers", "--pose", "-o", "--per-ray")),
    "simulate": Command(
        argv=lambda p: ["simulate", "--class1", "axial", "--n", "30", "-o", p["out"]],
        data=(),
        options=("--n", "--noise", "--noise-deg", "--outliers", "--seed", "--class1",
                 "--class2", "--model1", "--scene", "--motion", "--rig-pairs", "-o")),
}


# --------------------------------------------------------------------------------------------
# Cases


@dataclasses.dataclass
class Case:
    command: str
    args: list[str]
    expect: frozenset
    what: str
    stdin: bytes | None = None


def make_case(rng: np.random.Generator, bases: dict, folder: Path, index: int,
              commands: dict = COMMANDS) -> Case:
    """One random case, its files written under ``folder``."""
    name = list(commands)[int(rng.integers(len(commands)))]
    command = commands[name]
    paths = {"out": str(folder / f"out{index}.csv")}
    if command.data:
        paths["data"] = str(bases[command.data[int(rng.integers(len(command.data)))]])
    if "pose" in command.json_inputs:
        paths["pose"] = str(bases["pose_json"])
    kinds = ["options"] * bool(command.options) + ["data"] * 3 * bool(command.data) \
        + ["json"] * bool(command.json_inputs)
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == "options":
        option = command.options[int(rng.integers(len(command.options)))]
        value, expect = OPTION_VALUES[option](rng, folder, index)
        args = command.argv(paths) + ([option] if value is None else [option, value])
        return Case(name, args, expect & ANY if expect != "valid" else command.valid_exit,
                    f"{option} {value!r}")
    if kind == "json":
        key = command.json_inputs[int(rng.integers(len(command.json_inputs)))]
        mutant = _mutate_json(rng, bases, key)
        target = folder / f"case{index}.json"
        if key == "classify":                            # the camera of the data it fits
            paths["data"] = str(bases["corr_csv"])
        if key == "truth":                               # beside a copy of the CSV data
            data = folder / f"case{index}.csv"
            data.write_bytes(bases["corr_csv"].read_bytes())
            target = Path(io.truth_path(str(data)))
            paths["data"] = str(data)
        target.write_bytes(mutant.body)
        paths[key] = str(target)
        return Case(name, command.argv(paths), _expect(mutant, command), f"{key}: {mutant.what}")
    base = Path(paths["data"])
    table = H5_MUTATIONS if base.suffix == ".h5" else CSV_MUTATIONS
    mutation = table[int(rng.integers(len(table)))]
    target = folder / f"case{index}{base.suffix}"
    mutant = mutation(rng, base, target, name)
    if os.path.exists(io.truth_path(str(base))):         # a CSV's truth stays beside it
        shutil.copyfile(io.truth_path(str(base)), io.truth_path(str(target)))
    paths["data"] = str(target)
    stdin = None
    if base.suffix == ".csv" and rng.random() < 0.1:     # the same bytes on standard input
        stdin, paths["data"] = target.read_bytes(), "-"
    return Case(name, command.argv(paths), _expect(mutant, command), mutant.what, stdin)


def _mutate_json(rng, bases, key) -> Mutant:
    source = bases["classify_json"] if key == "classify" else bases["pose_json"]
    mutation = JSON_MUTATIONS[int(rng.integers(len(JSON_MUTATIONS)))]
    return mutation(rng, json.loads(source.read_text()), key)


def _expect(mutant: Mutant, command: Command) -> frozenset:
    return command.valid_exit if mutant.expect == "valid" else mutant.expect


# --------------------------------------------------------------------------------------------
# Running and judging


class Hang(BaseException):
    """Raised by the alarm in a case that runs past its limit (not an Exception, so no
    ``except Exception`` in the code under test swallows it)."""


@contextlib.contextmanager
def time_limit(seconds: float):
    def alarm(signum, frame):
        raise Hang()

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def error_lines(stderr: str) -> list[str]:
    """The non-blank lines of stderr (warnings count: an error answer is one line)."""
    return [line for line in stderr.splitlines() if line.strip()]


def run_case(case: Case, timeout: float = 10.0) -> tuple[list[str], dict]:
    """Run one case; the problem categories it shows (empty when it keeps the contract) and
    what happened (exit code, stderr, seconds)."""
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with time_limit(timeout):
                result = CliRunner().invoke(main, case.args, input=case.stdin)
        except Hang:
            return ["hang"], {"seconds": time.perf_counter() - start}
    info = {"exit": result.exit_code, "stderr": result.stderr, "stdout": result.stdout[:300],
            "seconds": time.perf_counter() - start}
    problems = []
    exc = result.exception
    if (exc is not None and not isinstance(exc, SystemExit)) or "Traceback" in result.stderr:
        problems.append("traceback")
        info["exception"] = repr(exc)
    elif result.exit_code not in case.expect:
        problems.append("wrong_exit")
    if result.exit_code == 2:
        if len(error_lines(result.stderr)) != 1:
            problems.append("multi_line")
        if result.stdout:
            problems.append("stdout_on_error")
    if caught:
        problems.append("warning")
        info["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    if result.exit_code == 0 and not _result_ok(case, result.stdout):
        problems.append("bad_result")
    return problems, info


def _numbers(value) -> bool:
    """True when value is a number or (nested) list of numbers, none of them null."""
    if isinstance(value, list):
        return all(_numbers(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _result_ok(case: Case, stdout: str) -> bool:
    """Exit 0: the JSON on stdout (when it went there) reads, and its numbers are numbers."""
    if case.command == "simulate" or "-o" in case.args or "--output" in case.args:
        return True
    try:
        out = json.loads(stdout)
    except json.JSONDecodeError:
        return False
    if case.command == "estimate":
        return _numbers(out.get("R")) and _numbers(out.get("t"))
    if case.command == "check":
        return all(_numbers(v) for v in out["angle_deg"].values())
    if case.command == "classify":
        return isinstance(out.get("class"), str)
    return True


def fuzz(n_cases: int, seed: int = 0, timeout: float = 10.0, commands: dict = COMMANDS,
         report=None) -> dict:
    """Run ``n_cases`` seeded cases; return the counts per category, the failures (case,
    problems, info) and the time taken. ``report(i, case, problems, info)`` is called per
    failing case."""
    rng = np.random.default_rng(seed)
    counts = Counter({c: 0 for c in CATEGORIES})
    failures = []
    start = time.perf_counter()
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="gencam-fuzz-") as tmp:
        folder = Path(tmp)
        os.chdir(folder)                                 # stray outputs stay in the sandbox
        try:
            (folder / "bases").mkdir()
            bases = write_bases(folder / "bases", seed)
            for i in range(n_cases):
                case_dir = folder / f"c{i % 50}"         # reuse folders: bounded disk use
                if i % 50 == 0 or not case_dir.exists():
                    _reset(case_dir)
                case = make_case(rng, bases, case_dir, i, commands)
                problems, info = run_case(case, timeout)
                counts["cases"] += 1
                counts.update(problems)
                if problems:
                    failures.append((case, problems, info))
                    if report is not None:
                        report(i, case, problems, info)
        finally:
            os.chdir(cwd)
    counts["seconds"] = round(time.perf_counter() - start, 1)
    return {"counts": dict(counts), "failures": failures}


def _reset(folder: Path) -> None:
    if folder.exists():
        for p in folder.iterdir():
            if p.is_dir() and not p.is_symlink():
                _reset(p)
                p.rmdir()
            else:
                p.chmod(0o600) if not p.is_symlink() else None
                p.unlink()
    folder.mkdir(exist_ok=True)


def main_cli(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=20.0)
    parser.add_argument("--show", type=int, default=20, help="failing cases to print")
    args = parser.parse_args(argv)
    shown = []

    def report(i, case, problems, info):
        if len(shown) < args.show:
            shown.append(i)
            print(f"case {i}: {','.join(problems)}: {case.command} {case.what}: "
                  f"exit {info.get('exit')}: {info.get('exception', '')} "
                  f"{info.get('warnings', '')} {info.get('stderr', '').strip()[:300]!r}",
                  file=sys.stderr)

    out = fuzz(args.cases, args.seed, args.timeout, report=report)
    counts = out["counts"]
    print(f"fuzz: {counts['cases']} cases in {counts['seconds']} s (seed {args.seed})")
    for category in CATEGORIES:
        print(f"  {category:16s} {counts[category]}")
    return 1 if any(counts[c] for c in CATEGORIES) else 0


if __name__ == "__main__":
    sys.exit(main_cli())
