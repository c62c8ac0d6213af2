"""Write ``sample_data/expected/``: the baseline that ``tests/test_regression.py`` holds
``estimate`` to.

For every correspondence sample of :data:`gencam_cli.sample_data.FILES` this runs
``gencam estimate FILE`` (in-process, :data:`MODES`: the defaults, robust estimation and
refinement, and the plain linear estimate of the paper, ``--no-robust --no-refine``), measures
each estimate's errors against the file's truth, and checks the truth and each estimate on the
data with limits derived from the sample's noise (:func:`limits`). Regenerate after a
deliberate change of the estimator or of sample_data, and review the diff::

    .venv/bin/python tests/make_expected.py

The noise model behind the limits
---------------------------------
``simulate`` moves each ray by a 2-D Gaussian of std ``noise`` (file units) orthogonally to
itself and tilts it about its origin by a 2-D Gaussian of std ``noise_deg`` per axis. Along the
common normal of a correspondence (orthogonal to both rays) each ray then moves by
``N(0, noise^2 + tan(noise_deg)^2 D^2)`` where D is the distance from its origin to where the
rays meet, so at the truth the ray-ray distance of correspondence i is ``|N(0, s_i^2)|`` with::

    s_i^2 = 2 noise^2 + tan(noise_deg)^2 (D1_i^2 + D2_i^2)

and each ray misses the midpoint by ``s_i / 2`` seen from at least ``min(D1_i, D2_i)``: the
angular residual is about ``s_i / (2 min(D1_i, D2_i))``. The predicted RMS values are the
root means of these over the sample; measured at the truth they agree within 0.90 to 1.11 on
every sample whose rays see a volume.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from click.testing import CliRunner  # noqa: E402

from gencam_cli import io, plucker, residuals, sample_data, simulate  # noqa: E402
from gencam_cli.cli import main as gencam  # noqa: E402
from gencam_cli.rays import Pose  # noqa: E402

SAMPLES = ROOT / "sample_data"
EXPECTED = SAMPLES / "expected"

#: How ``gencam estimate`` runs on each sample: its defaults, and the linear estimate alone.
MODES = {"default": [], "linear": ["--no-robust", "--no-refine"]}

#: Noise-free samples: the residuals are rounding, ~1e-13 in scenes up to 15 units deep; the
#: project's noise-free standard is ~1e-9 relative (DEVELOPERS.md), i.e. 1e-8 file units and
#: 1e-7 degrees (1.7e-9 rad).
EXACT_DISTANCE = 1e-8
EXACT_ANGLE_DEG = 1e-7
#: The truth's RMS residuals over 300 correspondences scatter by ~5 % around the noise model's
#: prediction (the RMS of 300 squared Gaussians; 0.90 to 1.11 observed): 1.25 is > 4 sigma.
TRUTH_FACTOR = 1.25
#: A maximum-likelihood pose fits the noisy data at the prediction (times sqrt(1 - k/N));
#: a linear estimate minimises an algebraic error instead and fits somewhat worse (1.0 to 1.15
#: of the prediction on the well-posed samples). 1.5 leaves it that room while a pose error of
#: the order of the noise, or a wrong class, fails.
ESTIMATE_FACTOR = 1.5
#: With wrong matches: a correct pose puts the true inliers within 4 x the predicted RMS angle
#: (a Gaussian beyond 4 sigma: 6e-5), so at least 95 % of the (1 - outliers) share of them.
OUTLIER_ANGLE_FACTOR = 4.0
OUTLIER_INLIER_SHARE = 0.95


def entries() -> list:
    """The correspondence samples (not the single ray sets for classify)."""
    return [e for e in sample_data.FILES if not e.rays]


def expected_path(entry) -> Path:
    return EXPECTED / (entry.path.replace("/", "_") + ".json")


def noise_prediction(corr, entry) -> dict:
    """Predicted RMS ray-ray distance and angular residual at the truth (module docstring)."""
    pose = corr.truth
    L1 = plucker.transform(plucker.normalize(corr.view1.plucker), pose.R_2_1, pose.t_2_1)
    L2 = plucker.normalize(corr.view2.plucker)
    p1, p2 = plucker.closest_points(L1, L2)
    meet = 0.5 * (p1 + p2)
    D1 = plucker.norm(meet - (corr.view1.origins @ pose.R_2_1.T + pose.t_2_1))
    D2 = plucker.norm(meet - corr.view2.origins)
    s2 = 2 * entry.noise ** 2 + math.tan(math.radians(entry.noise_deg)) ** 2 * (D1**2 + D2**2)
    return {"distance_rms": float(np.sqrt(np.mean(s2))),
            "angle_rms_deg": float(np.degrees(np.sqrt(np.mean(s2 / (4 * np.minimum(D1, D2)
                                                                     ** 2)))))}


def limits(entry, prediction: dict | None, scale_determined: bool, truth_rms_deg: float):
    """``(truth_limits, estimate_limits, why)``: keyword arguments of ``residuals.check``."""
    outliers = entry.kwargs.get("outliers", 0.0)
    if entry.noise == 0 and entry.noise_deg == 0:
        exact = {"max_angle_deg": EXACT_ANGLE_DEG}
        if scale_determined:
            exact["max_distance"] = EXACT_DISTANCE
        return ({"max_distance": EXACT_DISTANCE, "max_angle_deg": EXACT_ANGLE_DEG}, exact,
                "noise-free: every residual is rounding; 1e-9 relative to the scene (1e-8 "
                "file units, 1e-7 deg) for the truth and the estimate")
    if prediction is None:
        return ({}, {"max_rms_angle_deg": ESTIMATE_FACTOR * truth_rms_deg},
                "every ray is (nearly) the same line, so where rays meet, and the noise model "
                "with it, is undefined: the truth is not judged, and the estimate must fit "
                f"the data within {ESTIMATE_FACTOR} x the truth's RMS angle")
    s, a = prediction["distance_rms"], prediction["angle_rms_deg"]
    truth = {"max_rms": TRUTH_FACTOR * s, "max_rms_angle_deg": TRUTH_FACTOR * a}
    why = (f"noise model: RMS distance {s:.3g}, RMS angle {a:.3g} deg; the truth within "
           f"{TRUTH_FACTOR} x (sampling scatter ~5 %)")
    if outliers:
        est = {"max_angle_deg": OUTLIER_ANGLE_FACTOR * a,
               "min_inliers": OUTLIER_INLIER_SHARE * (1 - outliers)}
        why += (f" on the simulator's inliers; the estimate on all: "
                f"{OUTLIER_INLIER_SHARE:.0%} of the {1 - outliers:.0%} inliers within "
                f"{OUTLIER_ANGLE_FACTOR} x the RMS angle")
    else:
        est = {"max_rms_angle_deg": ESTIMATE_FACTOR * a}
        if scale_determined:
            est["max_rms"] = ESTIMATE_FACTOR * s
        why += (f"; the estimate within {ESTIMATE_FACTOR} x (room for a linear, "
                f"non-maximum-likelihood fit)")
    return truth, est, why


def pose_errors(out: dict, corr) -> dict:
    """Rotation error (deg) and translation error of an estimate (its JSON) against the truth;
    None for what the data do not determine. Translation: relative error
    ``|t - t_true| / |t_true|``, or with undetermined scale the angle (deg) between the
    baselines, ``b = t - (c2 - R c1)`` from the centres the estimate fitted (``t`` is only a
    member of the family ``c2 - R c1 + lambda b``)."""
    truth, det = corr.truth, out["determined"]
    R, t = np.array(out["R"]), np.array(out["t"])
    rotation = (float(np.degrees(Rotation.from_matrix(R @ truth.R_2_1.T).magnitude()))
                if det["rotation"] else None)
    translation, measure = None, None
    if det["translation"] and det["scale"]:
        translation = float(np.linalg.norm(t - truth.t_2_1) / np.linalg.norm(truth.t_2_1))
        measure = "relative"
    elif det["translation"] and det["rotation"]:
        frames = out.get("frames", {})
        if "center" in frames.get("view1", {}) and "center" in frames.get("view2", {}):
            c1, c2 = np.array(frames["view1"]["center"]), np.array(frames["view2"]["center"])
            b = t - (c2 - R @ c1)
            b_true = truth.t_2_1 - (c2 - truth.R_2_1 @ c1)
            cos = b @ b_true / (np.linalg.norm(b) * np.linalg.norm(b_true))
            translation = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
            measure = "baseline_direction_deg"
    return {"rotation_deg": rotation, "translation": translation,
            "translation_measure": measure}


def _check_record(corr, pose, kwargs: dict, determined=None) -> dict:
    result = residuals.check(corr, pose, determined=determined, **kwargs)
    return {"limits": kwargs, "pass": result["pass"], "inliers": result["inliers"],
            "distance": result["distance"], "angle_deg": result["angle_deg"]}


def run_estimate(path: str, mode: str) -> tuple[int, dict | None, str]:
    """``gencam estimate PATH`` with the options of ``mode``: (exit code, JSON or None, the
    last line on stderr with the repository's path cut out)."""
    run = CliRunner().invoke(gencam, ["estimate", str(ROOT / path), *MODES[mode]])
    lines = run.stderr.strip().splitlines()
    message = lines[-1].replace(f"{ROOT}{os.sep}", "") if lines else ""
    try:
        out = json.loads(run.stdout) if run.stdout.strip() else None
    except ValueError:
        out = None
    return run.exit_code, out, message


def _estimate_record(path, mode, corr, est_limits_of) -> dict:
    code, out, message = run_estimate(path, mode)
    record = {"exit_code": code}
    if code != 0 or out is None:
        record["message"] = message
        return record
    det = dict(out["determined"])
    record.update({"model": out["model"], "determined": det, "R": out["R"], "t": out["t"],
                   "n_inliers": out.get("n_inliers"), "warnings": out.get("warnings", []),
                   "errors": pose_errors(out, corr)})
    pose = Pose(np.array(out["R"]), np.array(out["t"]))
    record["check"] = _check_record(corr, pose, est_limits_of(det["scale"]), det)
    return record


def _sample(entry):
    """(path, correspondences, correspondences to judge the truth on, limits_of(scale))."""
    path = f"sample_data/{entry.path}"
    corr = io.read_correspondences(str(ROOT / path))
    truth_set = corr
    if entry.kwargs.get("outliers"):
        sim = simulate.simulate(entry.class1, entry.class2, n=entry.n, noise=entry.noise,
                                noise_deg=entry.noise_deg, seed=entry.seed, **entry.kwargs)
        # The same generator on another machine differs in the last bits (~1e-15), a
        # different one (seed, formula) at the scale of the scene.
        if not np.allclose(sim.corr.view1.origins, corr.view1.origins, rtol=1e-12, atol=1e-12):
            raise RuntimeError(f"{path} differs from its generator: run make sample-data")
        truth_set = corr.subset(sim.inlier)
    single_line = entry.class1 == "single_ray"
    prediction = None if single_line else noise_prediction(truth_set, entry)
    truth_rms_deg = residuals.check(truth_set, "truth")["angle_deg"]["rms"]

    def limits_of(scale_determined):
        return limits(entry, prediction, scale_determined, truth_rms_deg)

    return path, corr, truth_set, prediction, limits_of


def evaluate_truth(entry) -> dict:
    """The sample, its noise prediction and the check of its truth."""
    path, _, truth_set, prediction, limits_of = _sample(entry)
    truth_limits, _, why = limits_of(True)
    return {"input": path, "class1": entry.class1, "class2": entry.class2 or entry.class1,
            "noise": {"position": entry.noise, "direction_deg": entry.noise_deg,
                      "outliers": entry.kwargs.get("outliers", 0.0)},
            "generated_by": "tests/make_expected.py", "noise_prediction": prediction,
            "why": why, "truth_check": _check_record(truth_set, "truth", truth_limits)}


def evaluate_estimate(entry, mode: str) -> dict:
    """``gencam estimate`` in ``mode`` on the sample, its errors and its check."""
    path, corr, _, _, limits_of = _sample(entry)
    return _estimate_record(path, mode, corr, lambda scale: limits_of(scale)[1])


def evaluate(entry) -> dict:
    """The record of one sample (what is stored in its expected file)."""
    record = evaluate_truth(entry)
    record["estimates"] = {mode: evaluate_estimate(entry, mode) for mode in MODES}
    return record


def main() -> int:
    EXPECTED.mkdir(exist_ok=True)
    keep = set()
    for entry in entries():
        record = evaluate(entry)
        target = expected_path(entry)
        target.write_text(json.dumps(record, indent=2) + "\n")
        keep.add(target.name)
        verdict = f"truth {'ok' if record['truth_check']['pass'] else 'OVER'}"
        for mode, est in record["estimates"].items():
            if est["exit_code"] != 0:
                verdict += f"; {mode}: exit {est['exit_code']}"
            else:
                verdict += (f"; {mode}: {'ok' if est['check']['pass'] else 'OVER'} "
                            f"{est['errors']['rotation_deg']}")
        print(f"{entry.path:32s} {verdict}", file=sys.stderr)
    for stale in EXPECTED.glob("*.json"):
        if stale.name not in keep:
            os.unlink(stale)
    return 0


if __name__ == "__main__":
    sys.exit(main())
