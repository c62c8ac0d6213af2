"""`make demo`: the main job on sample_data/, through the command line a user types.

For every correspondence file: `gencam classify` (view 1), `gencam estimate`, then
`gencam check --pose ESTIMATE.json` and `gencam check --pose truth`. Prints one full estimate,
then a table of every file: class found, model used, what is determined, error against the
truth stored in the file, check verdicts and exit codes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_data"
GENCAM = [str(Path(sys.executable).with_name("gencam"))]
console = Console(width=160)


def run(*args: str):
    """Run gencam; return (exit code, parsed JSON or None, last stderr line)."""
    proc = subprocess.run(GENCAM + list(args), capture_output=True, text=True)
    try:
        out = json.loads(proc.stdout) if proc.stdout.strip() else None
    except json.JSONDecodeError:
        out = None
    err = proc.stderr.strip().splitlines()
    return proc.returncode, out, (err[-1] if err else "")


def reason(line: str, name: str) -> str:
    """An error line without the parts every row repeats ("gencam: error: FILE: ")."""
    for prefix in ("gencam: error: ", f"{name}: "):
        line = line.removeprefix(prefix)
    return line


def rotation_error_deg(R, R_true) -> float:
    c = (np.trace(np.asarray(R).T @ np.asarray(R_true)) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def truth_of(path: Path):
    side = path.with_name(path.stem + ".truth.json")
    if path.suffix == ".csv" and side.exists():
        return json.loads(side.read_text())
    if path.suffix == ".h5":
        import h5py
        with h5py.File(path) as f:
            if "truth" in f:
                return {"R": f["truth/R"][()].tolist(), "t": f["truth/t"][()].tolist()}
    return None


def main() -> int:
    files = sorted(p for p in SAMPLES.iterdir()
                   if p.suffix in (".csv", ".h5") and not p.name.endswith(".truth.json"))
    example = SAMPLES / "axial.csv"
    console.print(f"[bold]$ gencam estimate {example.relative_to(ROOT)}[/bold]")
    subprocess.run(GENCAM + ["estimate", str(example)], check=False)

    table = Table(title="gencam on sample_data/ (errors against the truth stored in each file)",
                  title_justify="left")
    columns = ["file", "classify", "estimate model", "determined", "rot err deg", "t err",
               "check est", "check truth", "exit c/e/k"]
    for c in columns:
        # Reasons are shown whole: long cells wrap inside their column instead of being cut.
        table.add_column(c, justify="right" if "err" in c else "left", overflow="fold")
    with tempfile.TemporaryDirectory() as tmp:
        for path in files:
            name = str(path.relative_to(ROOT))
            pose = os.path.join(tmp, path.stem + ".json")
            c_code, c_out, c_err = run("classify", name)
            e_code, _, e_err = run("estimate", name, "-o", pose)
            e_out = json.loads(Path(pose).read_text()) if os.path.exists(pose) else None
            cls = c_out["class"] if c_out else f"[red]{escape(reason(c_err, name))}[/red]"
            row = [name.removeprefix("sample_data/"), cls]
            truth = truth_of(path)
            if e_out is None or "error" in e_out:
                # One cell for the reason, blanks up to "check est", which did not run.
                row += [f"[yellow]{escape(reason(e_err, name))}[/yellow]", "", "", "", "-"]
                k_code = "-"
            else:
                model = e_out["model"]
                det = e_out["determined"]
                row += [model["view1"] if model["view1"] == model["view2"]
                        else f'{model["view1"]} / {model["view2"]}',
                        ", ".join(k for k in ("rotation", "translation", "scale") if det[k])
                        or "nothing"]
                if truth is not None:
                    t, t_true = np.asarray(e_out["t"]), np.asarray(truth["t"])
                    if not det["scale"]:
                        t_true = t_true / np.linalg.norm(t_true)
                    row += [f"{rotation_error_deg(e_out['R'], truth['R']):.2g}",
                            f"{np.linalg.norm(t - t_true) / np.linalg.norm(t_true):.2g}"]
                else:
                    row += ["", ""]
                k_code, k_out, _ = run("check", name, "--pose", pose)
                row.append("pass" if k_out and k_out.get("pass") else "FAIL")
            t_code, t_out, _ = run("check", name, "--pose", "truth")
            row.append("pass" if t_out and t_out.get("pass") else "-")
            row.append(f"{c_code}/{e_code}/{k_code}")
            assert len(row) == len(columns), row
            table.add_row(*row)
    console.print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
