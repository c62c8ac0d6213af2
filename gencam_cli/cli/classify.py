"""``gencam classify``: which camera class (section 3, Table 1) a ray set belongs to, and
where its centre / axis / slits are."""

from __future__ import annotations

import sys

import click

from ..errors import InputError
from ._common import (ANGLE_RAD, DISTANCE, Command, handle_errors, json_output_option,
                      write_json)


@click.command("classify", cls=Command)
@click.argument("rays", metavar="RAYS")
@click.option("--tol", type=DISTANCE, default=None, metavar="D",
              help="Largest RMS distance (file units) from the rays to an accepted primitive "
                   "(angles: see --tol-angle). Default: 1e-9 x extent (RMS distance of the "
                   "rays from the centroid of their origins), for noise-free calibrations; "
                   "give the noise level for measured rays.")
@click.option("--tol-angle", type=ANGLE_RAD, default=None, metavar="RAD",
              help="Largest RMS angle (radians) for angular residuals (primitives at "
                   "infinity, directions of 1-D classes). Default: --tol / max(extent, "
                   "100 x --tol).")
@click.option("--group", default=None, metavar="G",
              help="HDF5 group holding the ray set or correspondence set (relative to the "
                   "group RAYS names, if any; an absolute G must then be that group).")
@click.option("--view", type=click.IntRange(1, 2), default=None, metavar="1|2",
              help="Of a correspondence set, which view's rays to classify (default 1).")
@click.option("--full-residuals", is_flag=True,
              help="Compute every candidate's residuals on all rays (by default, for more "
                   "than 20000 rays, candidates far outside --tol keep those of the "
                   "subsample, marked n_rays).")
@json_output_option
@handle_errors
def classify_command(rays, tol, tol_angle, group, view, full_residuals, output):
    """The most constrained camera class that fits the rays in RAYS, with its primitive.

    RAYS is a CSV (ox,oy,oz,dx,dy,dz or ax..bz columns; - reads stdin) or an HDF5 ray set or
    correspondence set (file.h5 or file.h5:/group). Every class is fitted by least squares on
    the distance of the rays to its primitive; the JSON gives "class", "n_rays", the
    primitive in the file's frame ("center", "direction", "axis", "slits", "plane_normal",
    "complex"), the canonical frame ("canonical_frame"), a residual per candidate class
    ("residuals"), the singular values behind the decision and "null_dim". A line class
    that no line can bring within the tolerance (a bound from the rays' moments) gets a few
    fitting passes only: its residual is that of the lines returned, an upper bound on the
    best. Non-central rays lying in one linear complex have "linear_complex": true.

    \b
    Examples:
      gencam classify calib.csv
      gencam classify rig.h5:/pair3 --view 2 --tol 1e-4
      gencam simulate --class1 axial --rays --n 500 -o - | gencam classify - | jq .class
    """
    from .. import classes, io

    where = "<stdin>" if rays == "-" else rays
    _check_group(io, rays, group)
    ray_set = io.read_rays(rays, group=group, view=view)
    try:
        result = classes.classify(ray_set, tol=tol, tol_angle=tol_angle,
                                  full_residuals=full_residuals)
    except InputError as e:
        raise InputError(f"{where}: {e}") from None
    out = result.to_json()
    write_json(out, output)
    if sys.stderr.isatty():
        _print_table(out)


def _check_group(io, rays: str, group: str | None) -> None:
    """An absolute --group beside a RAYS that names another group is two answers to one
    question: a usage error, rather than one of them silently winning (the same group twice,
    however spelt, is fine; a relative --group is read inside the group of RAYS)."""
    if group is None or not group.startswith("/"):
        return
    file, named = io.split_path(rays)
    if named is not None and named != io.split_path(file, group)[1]:
        raise InputError(f"{file}: two groups given: {named} (in {rays}) and --group {group}; "
                         f"give one")


def _print_table(out: dict) -> None:
    """A human summary of the candidates on stderr (only when it is a terminal)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"class: {out['class']}"
                        + (" (linear complex)" if out["linear_complex"] else "")
                        + f"   n_rays: {out['n_rays']}   tol: {out['tol']:.3g}",
                  title_justify="left")
    for col in ("candidate", "tested", "rms", "max", "units"):
        table.add_column(col, justify="right" if col in ("rms", "max") else "left")
    for name, res in out["residuals"].items():
        if "rms" in res:
            table.add_row(name, "yes" if res.get("tested") else "no", f"{res['rms']:.3g}",
                          f"{res['max']:.3g}", res["units"])
        else:
            table.add_row(name, "-", "-", "-", res.get("reason", ""))
    Console(stderr=True).print(table)
