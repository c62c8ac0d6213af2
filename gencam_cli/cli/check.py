"""``gencam check``: how well a pose makes the correspondences meet, judged against limits."""

from __future__ import annotations

import json
import sys

import click

from ..errors import InputError
from ._batch import batch_options, check_many
from ._common import (ANGLE_DEG, DISTANCE, SHARE, Command, check_side_csv, handle_errors,
                      side_csv_option, write_json, write_text_atomic)

# Rows of the --per-ray CSV formatted per string operation.
_CSV_CHUNK_ROWS = 20_000


@click.command("check", cls=Command)
@click.argument("correspondences", metavar="CORR...", nargs=-1, required=True)
@click.option("--pose", "pose_path", required=True, metavar="POSE.json|truth",
              help="The pose to check: a JSON object with R and t (an estimate result; - "
                   "reads stdin), or 'truth' for the file's own truth.")
@click.option("--max-rms", type=DISTANCE, default=None, metavar="D",
              help="Fail (exit 1) if the RMS ray-ray distance exceeds D (file units).")
@click.option("--max-distance", type=DISTANCE, default=None, metavar="D",
              help="Fail if any correspondence's ray-ray distance exceeds D (file units).")
@click.option("--max-angle", type=ANGLE_DEG, default=None, metavar="DEG",
              help="Fail if any correspondence's angular residual exceeds DEG degrees.")
@click.option("--max-rms-angle", type=ANGLE_DEG, default=None, metavar="DEG",
              help="Fail if the RMS angular residual exceeds DEG degrees.")
@click.option("--min-inliers", type=SHARE, default=None, metavar="SHARE",
              help="With --max-distance/--max-angle: pass when this share (0 to 1] of the "
                   "correspondences is within them (data with wrong matches); default all.")
@side_csv_option("--per-ray", "OUT.csv",
                 "Also write every correspondence's residuals and inlier flag as CSV.")
@batch_options
@handle_errors
def check_command(correspondences, pose_path, max_rms, max_distance, max_angle, max_rms_angle,
                  min_inliers, per_ray, output, many):
    """Residuals of a pose on the correspondences in CORR, and whether they are within limits.

    Prints the statistics (rms, median, p90, p99, max) of the ray-ray distance (file units),
    the angular residual (degrees) and the algebraic residual of eq. 5, with the verdict
    "pass"; exits 1 when a limit is exceeded (the JSON is printed anyway). For a pose whose
    scale is undetermined ("determined": {"scale": false}, two central views) the distance is
    null and only the angular limits can be judged: --max-rms/--max-distance are then a usage
    error (exit 2).

    \b
    Examples:
      gencam check rig.h5 --pose truth --max-distance 0.005
      gencam estimate pair.csv | gencam check pair.csv --pose - --max-angle 0.1
      gencam check pair.csv --pose est.json --max-rms 0.002 --per-ray residuals.csv

    Many inputs give JSON Lines, one record per pair (see --jobs, --resume); --pose then is
    'truth', one POSE.json for every pair, or a batch estimate's OUT.jsonl (each pair against
    its own estimate, matched by "input"):

    \b
      gencam estimate 'rec/*.h5' -o est.jsonl && gencam check 'rec/*.h5' --pose est.jsonl
    """
    from .. import batch, io, residuals

    if "-" in correspondences and pose_path == "-":
        raise InputError("CORR and --pose cannot both read standard input")
    check_side_csv("--per-ray", per_ray, output)
    names = batch.expand_inputs(correspondences)
    if many.wanted(names, output):
        if per_ray is not None:
            raise InputError("--per-ray takes a single input (one CSV of residuals per pair)")
        return check_many(names, pose_path, output, many, max_rms=max_rms,
                          max_distance=max_distance, max_angle_deg=max_angle,
                          max_rms_angle_deg=max_rms_angle, min_inliers=min_inliers)
    corr = io.read_correspondences(names[0])
    pose, determined = ("truth", None) if pose_path == "truth" else _read_pose(pose_path)
    result, table = residuals.check(corr, pose, max_rms=max_rms, max_distance=max_distance,
                                    max_angle_deg=max_angle, max_rms_angle_deg=max_rms_angle,
                                    min_inliers=min_inliers, determined=determined,
                                    return_per_ray=True)
    if per_ray is not None:
        write_per_ray(table, per_ray)
    write_json({"input": corr.name, "pose_source": pose_path, **result}, output)
    if not result["pass"]:
        failed = residuals.failed_limits(result["limits"], len(corr))
        click.echo(f"gencam: check failed: {corr.name}: {'; '.join(failed)}", err=True)
        sys.exit(1)


def _read_pose(path: str):
    """The pose of a POSE.json ('-' = stdin), validated by io, and its ``"determined"``
    (None when the object has none)."""
    from .. import io

    where = "<stdin>" if path == "-" else path
    obj = io.read_json(path)
    pose, determined = io.pose_from_json(obj, where), obj.get("determined")
    if determined is not None and not isinstance(determined, dict):
        raise InputError(f"{where}: \"determined\" must be an object like "
                         f"{{\"scale\": false}}, got {json.dumps(determined)}")
    return pose, determined


def write_per_ray(table: dict, path: str) -> None:
    """The per-ray table (column name -> (N,) array) as CSV, atomically ('-' = stdout):
    integer columns as integers, residuals with 10 significant digits (diagnostics, not data
    to round-trip)."""
    import numpy as np

    columns = list(table.values())
    row = ",".join("%d" if np.issubdtype(c.dtype, np.integer) else "%.10g" for c in columns)
    values = np.column_stack([c.astype(float) for c in columns])
    # One `%` per chunk of rows on a repeated row format: C-speed, no Python loop per row.
    chunks = [((row + "\n") * len(chunk)) % tuple(chunk.ravel().tolist())
              for chunk in np.array_split(values, max(1, len(values) // _CSV_CHUNK_ROWS))]
    write_text_atomic(",".join(table) + "\n" + "".join(chunks), path)
