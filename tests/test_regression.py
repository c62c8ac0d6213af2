"""Regression suite: every sample of sample_data/ against its baseline in sample_data/expected/.

For each sample, ``gencam estimate FILE`` runs as a user runs it (its defaults: robust
estimation and refinement) and as the paper's plain linear estimate (``--no-robust
--no-refine``), and then:

- the exit status, the model and what is ``determined`` are those of the baseline;
- the rotation and translation errors against the file's truth are no worse than the
  baseline's (10 % + 1e-9), nor is the estimate's RMS angular residual on the data;
- the truth fits the data as the sample's noise predicts (limits in tests/make_expected.py:
  this checks the data and the residuals themselves);
- the estimate is within the limits derived from the sample's noise; a sample whose baseline
  already failed them is an expected failure (xfail, with the numbers), and one that now
  passes asks for the baseline to be regenerated, so the baseline always tells the truth.

Regenerate the baseline after a deliberate change, and review its diff:
``.venv/bin/python tests/make_expected.py``.
"""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

import make_expected as mx
from gencam_cli.cli import main

ENTRIES = mx.entries()
#: Relative and absolute slack of "no worse than the baseline": the code is deterministic, so
#: the same machine reproduces the baseline exactly; 10 % absorbs BLAS/platform rounding of
#: noisy estimates, 1e-9 (deg, relative) that of noise-free ones.
WORSE_REL = 0.10
WORSE_ABS = 1e-9
#: Numbers recomputed from the same data by the same code (limits derived from the noise, the
#: residual summaries of one pose) agree with the baseline's up to the rounding of another
#: machine: its BLAS kernels and library versions change the last bits (~1e-12 relative seen),
#: never 1e-9 (the project's noise-free standard).
SAME_REL = 1e-9
#: Said by every failure: a deliberate change updates the baseline, reviewed in its diff.
HINT = " (if the change is deliberate: .venv/bin/python tests/make_expected.py, review the diff)"


def _expected(entry) -> dict:
    path = mx.expected_path(entry)
    if not path.exists():
        pytest.fail(f"no baseline {path.relative_to(mx.ROOT)}: run tests/make_expected.py")
    return json.loads(path.read_text())


def _no_worse(got, baseline, what: str):
    if baseline is None:
        assert got is None, f"{what}: now {got}, baseline had none{HINT}"
        return
    assert got is not None, f"{what}: now none, baseline {baseline}{HINT}"
    limit = baseline * (1 + WORSE_REL) + WORSE_ABS
    assert got <= limit, f"{what} got worse: {got:.6g} > baseline {baseline:.6g}{HINT}"


def test_every_sample_has_a_baseline():
    names = {mx.expected_path(e).name for e in ENTRIES}
    stored = {p.name for p in mx.EXPECTED.glob("*.json")}
    assert names == stored, f"missing {sorted(names - stored)}, stale {sorted(stored - names)}"


@pytest.mark.parametrize("entry", ENTRIES, ids=[e.path for e in ENTRIES])
def test_truth_fits_its_noise(entry):
    expected = _expected(entry)
    got = mx.evaluate_truth(entry)
    if not got["truth_check"]["limits"]:
        pytest.skip(got["why"])
    assert got["truth_check"]["pass"], (
        f"the truth does not fit the data as the noise predicts ({got['why']}): "
        f"{got['truth_check']}")
    assert got["truth_check"]["limits"] == pytest.approx(expected["truth_check"]["limits"],
                                                         rel=SAME_REL), HINT


@pytest.mark.parametrize("mode", list(mx.MODES))
@pytest.mark.parametrize("entry", ENTRIES, ids=[e.path for e in ENTRIES])
def test_estimate(entry, mode):
    expected = _expected(entry)["estimates"][mode]
    got = mx.evaluate_estimate(entry, mode)
    assert got["exit_code"] == expected["exit_code"], (
        f"exit {got['exit_code']}, baseline {expected['exit_code']}: {got.get('message')}{HINT}")
    if got["exit_code"] != 0:
        return
    assert got["model"] == expected["model"], HINT
    assert got["determined"] == expected["determined"], HINT
    _no_worse(got["errors"]["rotation_deg"], expected["errors"]["rotation_deg"], "rotation")
    _no_worse(got["errors"]["translation"], expected["errors"]["translation"],
              f"translation ({expected['errors']['translation_measure']})")
    _no_worse(got["check"]["angle_deg"]["rms"], expected["check"]["angle_deg"]["rms"],
              "RMS angular residual")

    verdict = got["check"]
    summary = (f"estimate {got['model']} {got['determined']}, errors {got['errors']}, "
               f"RMS angle {verdict['angle_deg']['rms']:.3g} deg, limits {verdict['limits']}")
    if expected["check"]["pass"]:
        assert verdict["pass"], f"over the noise limits: {summary}"
    elif verdict["pass"]:
        pytest.fail(f"now within its limits (baseline was not): regenerate the baseline "
                    f"with tests/make_expected.py. {summary}")
    elif not got["determined"]["rotation"]:
        # An honest answer: over the limits, and saying that the data do not fix the pose
        # (the estimate is one member of its solution family), never a confident wrong one.
        assert got["errors"]["rotation_deg"] is None, summary
    else:
        pytest.xfail(f"known: over the noise limits at baseline too: {summary}")


def test_estimate_piped_into_check():
    """`gencam estimate FILE | gencam check FILE --pose - --max-rms-angle A` gives the
    library's verdict, with the limit of the sample's baseline."""
    entry = next(e for e in ENTRIES if e.path == "non_central.csv")
    expected = _expected(entry)
    path = str(mx.ROOT / expected["input"])
    runner = CliRunner()
    est = runner.invoke(main, ["estimate", path])
    assert est.exit_code == 0, est.output
    limit = expected["estimates"]["default"]["check"]["limits"]["max_rms_angle_deg"]
    check = runner.invoke(main, ["check", path, "--pose", "-", "--max-rms-angle", str(limit)],
                          input=est.stdout)
    assert check.exit_code == 0, check.output
    out = json.loads(check.stdout)
    assert out["angle_deg"] == pytest.approx(
        expected["estimates"]["default"]["check"]["angle_deg"], rel=SAME_REL), HINT
    assert out["pass"] is True
