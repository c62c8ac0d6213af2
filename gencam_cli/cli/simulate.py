"""``gencam simulate``: write a seeded simulated correspondence set (or ray set) to a file."""

from __future__ import annotations

import click

from .. import io, simulate as sim
from ._common import ANGLE_DEG, DISTANCE, SEED, Command, FiniteFloat, handle_errors

#: Most correspondences one simulate call writes (about 1 GB of float64 in memory; larger
#: sets are better written in pieces, as HDF5 groups).
MAX_N = 10_000_000


@click.command("simulate", cls=Command)
@click.option("--class1", "class1", required=True, metavar="CLASS", type=click.Choice(sim.CLASSES),
              help=f"Camera class of view 1: {', '.join(sim.CLASSES)}.")
@click.option("--class2", "class2", default=None, metavar="CLASS", type=click.Choice(sim.CLASSES),
              help="Camera class of view 2 (default: --class1, the same camera moved).")
@click.option("--model1", default=None, metavar="MODEL",
              help="Physical model of view 1 (default: the first listed): " + "; ".join(
                  f"{c}: {', '.join(m)}" for c, m in sim.MODELS.items() if len(m) > 1) + ".")
@click.option("--model2", default=None, metavar="MODEL", help="Physical model of view 2.")
@click.option("--n", "n", type=click.IntRange(1, MAX_N), default=100, show_default=True,
              help="Number of correspondences (rays with --rays).")
@click.option("--noise", type=DISTANCE, default=0.0, show_default=True,
              help="Std per axis of each ray's displacement orthogonal to itself "
                   "(file units).")
@click.option("--noise-deg", type=ANGLE_DEG, default=0.0, show_default=True,
              help="Std per axis of each ray direction's tilt (degrees).")
@click.option("--outliers", type=FiniteFloat(0.0, 1.0, max_open=True), default=0.0,
              show_default=True,
              help="Share in [0, 1) of correspondences replaced by wrong matches.")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Random seed: the same seed writes the same file.")
@click.option("--scene", type=click.Choice(sim.SCENES), default="random", show_default=True,
              help="random (a viewing volume) or planar (a calibration board).")
@click.option("--motion", type=click.Choice(sim.MOTIONS), default="general", show_default=True,
              help="general (rotation and translation) or translation (R = I).")
@click.option("--rig-pairs", "rig_pairs", type=click.Choice(sim.RIG_PAIRS), default="any",
              show_default=True,
              help="For a rig: any, same (each match within one camera) or cross.")
@click.option("--canonical", is_flag=True,
              help="Views in their classes' canonical frames instead of random frames.")
@click.option("--rays", "rays_only", is_flag=True,
              help="Write the ray set of view 1 only (input for classify).")
@click.option("--form", type=click.Choice(["origins", "plucker"]), default="origins",
              show_default=True, help="Columns: origin + direction, or Plücker (a, b).")
@click.option("-o", "--output", default="-", show_default=True, metavar="FILE",
              help="Output: .csv, .h5 (optionally FILE.h5:/group), or - for CSV on stdout.")
@handle_errors
def simulate_command(class1, class2, model1, model2, n, noise, noise_deg, outliers, seed, scene,
                     motion, rig_pairs, canonical, rays_only, form, output):
    """Simulate two views of a scene and write their ray correspondences.

    The truth pose is stored with the data: the HDF5 group ``truth``, or NAME.truth.json
    beside a CSV file (none on stdout).

    \b
    Examples:
      gencam simulate --class1 axial --n 200 --noise-deg 0.05 -o axial.h5
      gencam simulate --class1 central --class2 axial --n 100 -o - | gencam estimate -
      gencam simulate --class1 x_slit --rays --n 300 -o slit_rays.csv
    """
    result = sim.simulate(class1, class2, n=n, noise=noise, noise_deg=noise_deg,
                          outliers=outliers, seed=seed, scene=scene, motion=motion,
                          rig_pairs=rig_pairs, canonical=canonical, model1=model1,
                          model2=model2)
    if rays_only:
        io.write_rays(output, result.corr.view1, form=form)
    else:
        io.write_correspondences(output, result.corr, form=form)
