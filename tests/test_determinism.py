"""The same input, options and seed give the same JSON bit for bit on one machine, run after run.

Each run is a process of its own, as a user runs the command, and the two runs differ in what
may change between runs without changing the answer: the hash seed of Python's sets and dicts
of strings (``PYTHONHASHSEED``) and the size of the environment, which moves the stack and the
heap and so the memory alignment of numpy's arrays (SIMD loops may sum in another order on
another alignment). The BLAS thread count is kept (the README's promise is for one machine
and one configuration: another thread count may change the last bits).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(args, hash_seed: str, padding: int) -> bytes:
    env = {**os.environ, "PYTHONHASHSEED": hash_seed, "GENCAM_TEST_PADDING": "x" * padding}
    done = subprocess.run([sys.executable, "-m", "gencam_cli", *args], cwd=ROOT, env=env,
                          capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()
    return done.stdout


@pytest.mark.parametrize("args", [
    # the defaults: classification, LO-RANSAC, mixture refinement, covariance; 30 % outliers
    ["estimate", "sample_data/axial_outliers.h5", "--seed", "3"],
], ids=["estimate-robust"])
def test_same_command_twice_gives_the_same_bytes(args):
    first = _run(args, hash_seed="1", padding=1)
    second = _run(args, hash_seed="2", padding=4099)
    assert first, "no JSON written"
    assert first == second, "two runs of the same command wrote different JSON"
