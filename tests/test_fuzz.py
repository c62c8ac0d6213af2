"""A short seeded fuzz run (tests/_fuzz.py) against every command: malformed files and options
give exit 2 and one line, never a traceback, a hang, a numpy warning or a NaN result.
`make fuzz` runs the long one (10,000 cases)."""

from __future__ import annotations

import json

import pytest
from _fuzz import CATEGORIES, COMMANDS, Case, fuzz, run_case, write_bases
from _fuzz_mutations import BAD, CSV_MUTATIONS, H5_MUTATIONS, JSON_MUTATIONS

from gencam_cli.cli import main

SHORT_RUN = 300


def test_short_fuzz_run_keeps_the_contract():
    out = fuzz(SHORT_RUN, seed=0, timeout=10.0)
    counts = out["counts"]
    assert counts["cases"] == SHORT_RUN
    shown = [f"{case.command} {case.what}: {problems} exit {info.get('exit')} "
             f"{info.get('exception', '')} {info.get('warnings', '')} "
             f"{info.get('stderr', '')[:200]!r}" for case, problems, info in out["failures"][:10]]
    assert not any(counts[c] for c in CATEGORIES), "\n".join(shown)


def test_every_registered_command_but_new_ones_is_fuzzed():
    # A command added to gencam gets an entry in _fuzz.COMMANDS (rays: its owner's).
    missing = set(main.list_commands(None)) - set(COMMANDS) - {"rays"}
    assert not missing, f"commands without a fuzz entry: {missing}"


def test_the_judge_reports_a_wrong_exit_and_a_multi_line_answer(tmp_path):
    bases = write_bases(tmp_path)
    valid = Case("classify", ["classify", str(bases["rays_csv"])], BAD, "a valid file")
    problems, info = run_case(valid)
    assert problems == ["wrong_exit"] and info["exit"] == 0
    usage = Case("classify", ["classify"], BAD, "no argument")
    assert run_case(usage)[0] == []                      # click's error, on one line


def test_the_judge_reports_a_result_with_nulls(tmp_path):
    from _fuzz import _result_ok
    case = Case("estimate", ["estimate", "x.csv"], BAD, "")
    assert not _result_ok(case, json.dumps({"R": [[1, 0, 0], [0, None, 0], [0, 0, 1]],
                                            "t": [0, 0, 1]}))
    assert _result_ok(case, json.dumps({"R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "t": [0, 0, 1]}))


@pytest.mark.parametrize("table", [CSV_MUTATIONS, H5_MUTATIONS, JSON_MUTATIONS])
def test_mutation_tables_are_not_empty(table):
    assert len(table) >= 5
