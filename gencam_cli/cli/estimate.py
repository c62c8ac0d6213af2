"""``gencam estimate``: the relative pose of two views from ray correspondences."""

from __future__ import annotations

import click

from ..errors import DegenerateError, InputError
from ._batch import batch_options, estimate_many, same_rig_option
from ._common import (ANGLE_DEG, DISTANCE, PROBABILITY, SEED, Command, check_side_csv, fail,
                      handle_errors, side_csv_option, warn, write_json)

#: Fewest correspondences any pose can come from: Table 3's smallest minimum (two
#: central_infinite views, 4). Fewer is bad input (exit 2), whatever the rays' class: the rays
#: of 2 or 3 correspondences always look degenerate, which would otherwise read as an answer.
MIN_CORRESPONDENCES = 4

#: Most RANSAC samples --max-iterations accepts (a thousand times the default; the
#: confidence rule stops far earlier on data with a usable inlier share).
MAX_ITERATIONS = 10_000_000

_CLASSES = ("non_central", "axial", "axial_infinite", "x_slit", "x_slit_infinite", "central",
            "central_infinite")


@click.command("estimate", cls=Command)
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
@click.option("--tol", type=DISTANCE, default=None, metavar="D",
              help="Tolerance (file units) when classifying the views' rays; give the noise "
                   "level for measured rays (see `gencam classify --help`).")
@click.option("--strict", is_flag=True,
              help="Exit 1 (printing the result) when the data cannot determine what the model "
                   "asks: a model more general than the data, a degenerate configuration, a "
                   "part of the pose not fixed to the precision of --max-rotation-std-deg / "
                   "--max-t-std.")
@click.option("--robust/--no-robust", default=None,
              help="LO-RANSAC against wrong matches (default: on with at least twice the "
                   "linear minimum of correspondences). --no-robust --no-refine gives the "
                   "plain linear estimate.")
@click.option("--refine/--no-refine", default=True, show_default=True,
              help="Refine the pose on the inliers (angular error), with standard deviations "
                   "and the Jacobian's verdict on what the data determine.")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Seeds the RANSAC sampler: the same seed gives the same output.")
@click.option("--confidence", type=PROBABILITY, default=0.999, show_default=True,
              help="RANSAC stops when an all-inlier sample was drawn with this probability.")
@click.option("--max-iterations", type=click.IntRange(1, MAX_ITERATIONS), default=10_000,
              show_default=True, help="At most this many RANSAC samples.")
@click.option("--threshold", type=DISTANCE, default=None, metavar="D",
              help="Inlier limit on the ray-to-ray distance after moving ray 1 into view 2 "
                   "(file units).")
@click.option("--threshold-deg", type=ANGLE_DEG, default=None, metavar="DEG",
              help="Inlier limit on the angular residual (degrees; default 0.35, about 3 px "
                   "at 500 px).")
@click.option("--max-rotation-std-deg", type=click.FloatRange(min=0, min_open=True),
              default=None, metavar="DEG",
              help="The rotation counts as determined only when its refined standard deviation "
                   "about every axis is within DEG (default 1).")
@click.option("--max-t-std", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="F",
              help="The translation (scale) counts as determined only when the refined "
                   "standard deviation of t across (along) t is within F |t| (default 0.2).")
@side_csv_option("--inliers-out", "FILE.csv",
                 "Write the inlier mask (index,inlier) to FILE.csv instead of the JSON.")
@batch_options
@same_rig_option
@handle_errors
def estimate_command(correspondences, model, model1, model2, classify1, classify2, tol, strict,
                     robust, refine, seed, confidence, max_iterations, threshold, threshold_deg,
                     max_rotation_std_deg, max_t_std, inliers_out, output, many, same_rig):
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
    check_side_csv("--inliers-out", inliers_out, output)
    names = batch.expand_inputs(correspondences)
    fits = None
    if classify1 or classify2:
        fits = _fits(estimate_mod, io, classify1, classify2)
    options = dict(model=model, model1=model1, model2=model2, fits=fits, strict=strict, tol=tol,
                   robust=robust, refine=refine, seed=seed, confidence=confidence,
                   max_iterations=max_iterations, threshold=threshold,
                   threshold_deg=threshold_deg, max_rotation_std_deg=max_rotation_std_deg,
                   max_t_std=max_t_std)
    if many.wanted(names, output):
        if inliers_out is not None:
            raise click.UsageError("--inliers-out takes a single input (the mask of one pair)")
        return estimate_many(names, output, many, same_rig, **options)
    corr = io.read_correspondences(names[0])
    if len(corr) < MIN_CORRESPONDENCES:
        raise InputError(f"{corr.name}: {len(corr)} correspondence{'s' * (len(corr) != 1)}: "
                         f"at least {MIN_CORRESPONDENCES} are needed for any pose (two "
                         f"central_infinite views; other classes need more, Table 3)")
    try:
        result = estimate_mod.estimate(corr, **options)
    except DegenerateError as e:
        # The answer is "the data cannot give this", with its evidence: printed as a batch
        # record prints it (and exit 1), not only said on stderr.
        write_json({"input": corr.name, **(e.result or {}), "error": str(e),
                    "evidence": e.evidence}, output)
        fail(_named(corr.name, str(e)), e.exit_code)
    for message in result.warnings:
        warn(f"{corr.name}: {message}" if corr.name else message)
    out = {"input": corr.name, **result.to_json()}
    if inliers_out is not None:
        import numpy as np

        from ..serialize import mask_from_json
        from .check import write_per_ray
        mask = mask_from_json(out, len(corr))
        for key in ("inlier_mask", "outlier_indices"):
            out.pop(key, None)
        mask = np.ones(len(corr), dtype=bool) if mask is None else mask
        write_per_ray({"index": np.arange(len(corr)), "inlier": mask.astype(np.int64)},
                      inliers_out)
        out["inliers_out"] = inliers_out
    write_json(out, output)


def _named(name: str, message: str) -> str:
    """``message`` beginning with the input's name, as every error line does (some of the
    estimator's messages already carry it; those are left as they are)."""
    if not name or message.startswith(f"{name}: "):
        return message
    return f"{name}: {message}"


def _fits(estimate_mod, io, classify1, classify2):
    """The two views' ClassFits from classify JSON files; one file serves both views (the
    same camera, moved: each view's rays are in that camera's own frame)."""
    path1, path2 = classify1 or classify2, classify2 or classify1
    return _fit(estimate_mod, io, path1), _fit(estimate_mod, io, path2)


def _fit(estimate_mod, io, path):
    """One view's ClassFit from a classify JSON; whatever its shape, an InputError naming it."""
    obj = io.read_json(path)
    import numpy as np

    where = "<stdin>" if path == "-" else path
    io.check_json_range(obj, where)
    try:
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            return estimate_mod.fit_from_json(obj, where)
    except InputError:
        raise
    except (ArithmeticError, IndexError, KeyError, TypeError, ValueError) as e:
        raise InputError(f"{where}: not a usable classify result: "
                         f"{type(e).__name__}: {str(e).splitlines()[0][:200]}") from None
