"""``gencam estimate``: the relative pose of two views from ray correspondences."""

from __future__ import annotations

import click

from ._batch import batch_options, estimate_many, same_rig_option, wants_batch
from ._common import handle_errors, warn, write_json

_CLASSES = ("non_central", "axial", "axial_infinite", "x_slit", "x_slit_infinite", "central",
            "central_infinite")


@click.command("estimate")
@click.argument("correspondences", metavar="CORR...", nargs=-1, required=True)
@click.option("--model", type=click.Choice(_CLASSES), default=None,
              help="Force this camera class for both views (default: classify each view's "
                   "rays).")
@click.option("--model1", type=click.Choice(_CLASSES), default=None,
              help="Force the class of view 1 (mixed pairs).")
@click.option("--model2", type=click.Choice(_CLASSES), default=None,
              help="Force the class of view 2 (mixed pairs).")
@click.option("--classify1", default=None, metavar="C.json",
              help="View 1's class from a `gencam classify` result of the whole camera.")
@click.option("--classify2", default=None, metavar="C.json",
              help="View 2's class from a `gencam classify` result (default: the file of "
                   "--classify1: the same camera, moved).")
@click.option("--tol", type=float, default=None, metavar="D",
              help="Tolerance (file units) when classifying the views' rays; give the noise "
                   "level for measured rays (see `gencam classify --help`).")
@click.option("--strict", is_flag=True,
              help="Exit 1 (printing the result) when the data cannot determine what the model "
                   "asks: a model more general than the data, a degenerate configuration.")
@click.option("-o", "--output", default="-", show_default=True, metavar="OUT",
              help="Where the JSON goes (- for stdout).")
@batch_options
@same_rig_option
@handle_errors
def estimate_command(correspondences, model, model1, model2, classify1, classify2, tol, strict,
                     output, jobs, scheduler, resume, progress, jsonl, same_rig):
    """Estimate the pose X2 = R X1 + t of the two views in CORR (CSV, HDF5, - for stdin).

    Many inputs (several files, quoted globs, directories, HDF5 files of many groups) give
    JSON Lines, one record per pair with its "input", in input order (see --jobs, --resume).

    Each view's rays are moved into the canonical frame of its camera class (section 4), the
    reduced essential matrix is estimated linearly (Table 3: non_central 17 correspondences,
    axial 16, axial_infinite 11, x_slit 13, x_slit_infinite 10, central 8, central_infinite
    4; mixed pairs alike) and R, t are extracted. The JSON says what the data determine
    ("determined": two central views fix R and the direction of t, not its length) with the
    evidence (singular values, null-space dimension).

    By default each view's class comes from classifying its rays; when that leaves a view
    non-central (noisy rays look non-central at the noise-free default tolerance) the views are
    classified again at looser tolerances and the most specific classes whose estimate fits as
    well are used ("model_selection" in the JSON). --model, --tol or --classify1 decide instead.

    \b
    Examples:
      gencam estimate pair.csv
      gencam estimate rig.h5 --model axial -o pose.json
      gencam classify cam.csv > cam.json && gencam estimate pair.csv --classify1 cam.json
      gencam simulate --class1 central --n 50 -o - | gencam estimate - | gencam check ...
      gencam estimate 'recordings/**/*.h5' --jobs 4 -o poses.jsonl --resume
    """
    from .. import batch
    from .. import estimate as estimate_mod
    from .. import io

    if (classify1 or classify2) and (model or model1 or model2):
        raise click.UsageError("give either --model/--model1/--model2 or --classify1/--classify2")
    names = batch.expand_inputs(correspondences)
    fits = None
    if classify1 or classify2:
        fits = _fits(estimate_mod, io, classify1, classify2)
    options = dict(model=model, model1=model1, model2=model2, fits=fits, strict=strict, tol=tol)
    if wants_batch(names, output, jsonl, resume):
        return estimate_many(names, output, dict(jobs=jobs, scheduler=scheduler, resume=resume,
                                                 progress=progress), same_rig, **options)
    corr = io.read_correspondences(names[0])
    result = estimate_mod.estimate(corr, **options)
    for message in result.warnings:
        warn(f"{corr.name}: {message}" if corr.name else message)
    write_json({"input": corr.name, **result.to_json()}, output)


def _fits(estimate_mod, io, classify1, classify2):
    """The two views' ClassFits from classify JSON files; one file serves both views (the
    same camera, moved: each view's rays are in that camera's own frame)."""
    path1, path2 = classify1 or classify2, classify2 or classify1
    return (estimate_mod.fit_from_json(io.read_json(path1), path1),
            estimate_mod.fit_from_json(io.read_json(path2), path2))
