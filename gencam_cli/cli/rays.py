"""``gencam rays``: matched pixels and a camera or rig calibration -> rays in the rig frame."""

from __future__ import annotations

import os

import click

from ..errors import InputError
from ._common import Command, handle_errors, write_json

# Keys of a classify result kept in the summary: the class and where its primitive is.
_CLASSIFY_KEYS = ("class", "n_rays", "linear_complex", "center", "direction", "axis", "slits",
                  "plane_normal", "tol")


def _frames(text: str | None, count: int) -> tuple | None:
    if text is None:
        return None
    try:
        frames = tuple(int(f) for f in text.split(","))
    except ValueError:
        frames = ()
    if len(frames) != count:
        raise InputError(f"--frames: expected {count} integer frame id(s) separated by a "
                         f"comma, got {text!r}")
    return frames


def _classify(rays, tol) -> dict:
    from .. import classes

    try:
        out = classes.classify(rays, tol=tol).to_json()
    except InputError as e:
        return {"class": None, "reason": str(e)}
    return {k: out[k] for k in _CLASSIFY_KEYS if k in out}


def _cameras_used(rig, *views) -> list:
    import numpy as np

    used = np.unique(np.concatenate([v.camera for v in views]))
    summary = []
    for cam in rig.cameras:
        if cam.id in used:
            entry = cam.to_json()
            entry["n_rays"] = {f"view{k + 1}": int(np.sum(v.camera == cam.id))
                               for k, v in enumerate(views)} if len(views) > 1 else \
                int(np.sum(views[0].camera == cam.id))
            summary.append(entry)
    return summary


def _correspondences(rig, pixel_file, matches, frames, combine, table):
    """(CorrespondenceSet with the truth beside the pixels if any, frames matched or None)."""
    from .. import io, pixels
    from ..rays import CorrespondenceSet

    used = None
    if table:
        used = pixels.table_frames(pixel_file, _frames(frames, 2))
        corr = pixels.table_rays(rig, pixel_file, used, combine)
    else:
        if frames is not None:
            raise InputError(f"--frames: applies only to a per-view table (a frame column); "
                             f"{pixel_file.name} holds pixel pairs")
        corr = pixels.pair_rays(rig, pixel_file)
    truth = io.truth_path(matches)
    if matches != "-" and os.path.exists(truth):
        corr = CorrespondenceSet(corr.view1, corr.view2, io.read_pose(truth), corr.name)
    return corr, used


@click.command("rays", cls=Command)
@click.argument("calibration", metavar="CALIBRATION")
@click.argument("matches", metavar="PIXELS")
@click.option("--rays", "single_view", is_flag=True,
              help="PIXELS is one view's pixels (u,v[,camera]): write a ray set, not "
                   "correspondences.")
@click.option("--frames", default=None, metavar="F1,F2",
              help="Of a per-view table (frame,camera,point,u,v): the two frames to match "
                   "(with --rays: the one frame to keep). Default: the table's two frames.")
@click.option("--combine", type=click.Choice(["all", "cross", "same"]), default="all",
              show_default=True,
              help="Of a per-view table: which camera pairs make correspondences (all; only "
                   "different cameras; only the same camera).")
@click.option("--rig", "rig_file", default=None, metavar="RIG.json",
              help="Rig extrinsics for a COLMAP cameras.txt (rig_bundle_adjuster's "
                   "rig_config.json).")
@click.option("--form", type=click.Choice(["origins", "plucker"]), default="origins",
              show_default=True, help="Write origins + directions, or Plücker (a, b).")
@click.option("--tol", type=float, default=None, metavar="D",
              help="Tolerance (rig units) for the classification of each view's rays "
                   "(default: noise-free, as for calibrated models).")
@click.option("-o", "--output", default="-", show_default=True, metavar="OUT",
              help="Rays: .csv, .h5 (optionally OUT.h5:/group), or - for CSV on stdout.")
@click.option("--json", "json_out", default=None, metavar="FILE",
              help="Where the summary JSON goes (default: stdout, or nowhere when the rays "
                   "go to stdout).")
@handle_errors
def rays_command(calibration, matches, single_view, frames, combine, rig_file, form, tol,
                 output, json_out):
    """Turn the pixels of PIXELS into rays with CALIBRATION, in the rig frame.

    CALIBRATION: OpenCV FileStorage YAML / XML or JSON (K, distortion; R, T of a stereo pair),
    Kalibr camchain.yaml (pinhole-radtan, pinhole-equi, omni-radtan, ds-none; T_cn_cnm1
    chains), COLMAP cameras.txt (with --rig for a rig), gencam's calibration JSON (every
    model, push-broom and orthographic included) or an HDF5 ray table (origins, directions
    per pixel of a grid: the paper's general camera). The rig frame is camera 0's unless the
    file says otherwise.

    PIXELS: a CSV of pixel pairs (u1,v1,u2,v2[,cam1,cam2]) or a per-view table
    (frame,camera,point,u,v: the same point id in two frames makes correspondences). A truth
    PIXELS.truth.json beside it (the rig's motion, "R", "t") goes with the rays.

    The JSON summary gives "frames" (rig frame, conventions, units), the cameras used, and
    the classification of each view's rays (a rig of pinholes with collinear centres is axial).

    \b
    Examples:
      gencam rays camchain.yaml matches.csv -o pairs.h5
      gencam rays calibration.json corners.csv --frames 2,3 -o pair.csv
      gencam rays cameras.txt matches.csv --rig rig_config.json -o - | gencam estimate -
    """
    from .. import calibration as calib
    from .. import io, pixels

    if output == "-" and json_out == "-":
        raise InputError("--json: the rays already go to stdout (-o -); give the summary a "
                         "file")
    rig = calib.read_calibration(calibration, rig_file)
    pixel_file = pixels.PixelFile(matches)
    table = pixel_file.is_table()
    if single_view:
        used = _frames(frames, 1) if frames else None
        views = [pixels.view_rays(rig, pixel_file, used[0] if used else None)]
    else:
        corr, used = _correspondences(rig, pixel_file, matches, frames, combine, table)
        views = [corr.view1, corr.view2]
    summary = {
        "output": output, "n": len(views[0]),
        "kind": "rays" if single_view else "correspondences",
        "calibration": {"file": calibration, "format": rig.format, "rig": rig_file},
        "pixels": {"file": matches, "layout": "per-view table" if table else "pairs",
                   "frames": list(used) if used else None,
                   "combine": combine if table and not single_view else None},
        "frames": rig.frames_json(),
        "cameras": _cameras_used(rig, *views),
        "classify": {f"view{k + 1}": _classify(v, tol) for k, v in enumerate(views)},
    }
    if single_view:
        io.write_rays(output, views[0], form=form)
    else:
        io.write_correspondences(output, corr, form=form)
    if json_out is None and output != "-":
        json_out = "-"
    if json_out is not None:
        write_json(summary, json_out)
