"""`gencam --help` and `gencam COMMAND --help` import neither numpy nor scipy nor h5py: the
command modules import the library inside the command functions (issue 13: the help took
0.7 s, most of it importing scipy)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from gencam_cli.cli import COMMANDS

HEAVY = ("numpy", "scipy", "h5py")

_PROBE = """
import sys
from gencam_cli.cli import main
try:
    main(sys.argv[1:], prog_name="gencam")
except SystemExit as e:
    assert e.code == 0, e.code
print("imported:" + ",".join(m for m in {heavy!r} if m in sys.modules))
"""


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_imports_no_numerics(command):
    args = ([command] if command else []) + ["--help"]
    out = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY), *args],
                         capture_output=True, text=True, check=True).stdout
    assert "Usage:" in out
    assert out.splitlines()[-1] == "imported:", f"gencam {' '.join(args)}: {out.splitlines()[-1]}"


def test_option_range_is_io_max_abs():
    """cli/_common.py writes io.MAX_ABS out (so that the option types need not import io)."""
    from gencam_cli import io
    from gencam_cli.cli import _common

    assert _common._MAX_ABS == io.MAX_ABS
    assert _common.DISTANCE.max == io.MAX_ABS


@pytest.mark.parametrize("command", [["estimate", "central.csv"], ["classify", "rays/central.csv"],
                                     ["estimate", "-"]])
def test_csv_runs_import_no_h5py(command, tmp_path):
    """Reading and writing CSV and JSON imports no h5py (47 ms of a process): the file's kind
    is told by the HDF5 signature (io.paths), the HDF5 reader and writer import it."""
    from pathlib import Path

    data = Path(__file__).resolve().parent.parent / "sample_data"
    args = [str(data / a) if a.endswith(".csv") else a for a in command]
    stdin = (data / "central.csv").read_text() if args[-1] == "-" else None
    out = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=("h5py",)), *args,
                          "-o", str(tmp_path / "out.json")], input=stdin,
                         capture_output=True, text=True, check=True).stdout
    assert out.splitlines()[-1] == "imported:"
    assert (tmp_path / "out.json").stat().st_size > 0
