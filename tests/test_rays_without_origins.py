"""Rays given as Plücker lines (issue 10, case 4): their points are derived, so cheirality,
the angular residual and model selection use only the lines (or a central view's centre),
and the same rays in both forms give the same pose within the noise."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gencam_cli import io, raypairs, refine, residuals, simulate
from gencam_cli.estimate import estimate
from gencam_cli.rays import CorrespondenceSet, RaySet

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def as_lines(corr: CorrespondenceSet) -> CorrespondenceSet:
    """The same correspondences as a file of Plücker columns gives them."""
    return CorrespondenceSet(RaySet.from_plucker(corr.view1.plucker, corr.view1.camera),
                             RaySet.from_plucker(corr.view2.plucker, corr.view2.camera),
                             corr.truth, corr.name)


def rotation_deg(Ra, Rb):
    return float(np.degrees(Rotation.from_matrix(Ra @ Rb.T).magnitude()))


def test_derived_points_are_intrinsic_to_the_rays():
    """The viewpoint of a central camera's lines is its centre; for any rays it moves with
    them under a change of frame (not the foot from whatever the frame's origin is)."""
    sim = simulate.simulate("central", n=50, seed=4)
    rays = RaySet.from_plucker(sim.corr.view1.plucker)
    assert rays.points_derived and not sim.corr.view1.points_derived
    centre = sim.corr.view1.origins[0]
    assert np.allclose(rays.viewpoint, centre, atol=1e-9)
    assert np.allclose(rays.origins, centre, atol=1e-9)

    rig = simulate.simulate("non_central", n=80, seed=5).corr.view1
    R = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    t = np.array([40.0, -7.0, 12.0])
    moved_then_derived = RaySet.from_plucker(rig.transformed(R, t).plucker)
    derived_then_moved = RaySet.from_plucker(rig.plucker).transformed(R, t)
    assert np.allclose(moved_then_derived.origins, derived_then_moved.origins, atol=1e-9)
    assert np.allclose(moved_then_derived.viewpoint_distance2(),
                       derived_then_moved.viewpoint_distance2(), atol=1e-8)


@pytest.mark.parametrize("as_plucker", [False, True])
def test_one_angular_residual_for_check_and_refinement(as_plucker):
    """check's angle_deg is refine's r / sqrt(2), in degrees, for both forms of the rays."""
    sim = simulate.simulate("axial", n=150, noise_deg=0.2, outliers=0.3, seed=6)
    corr = as_lines(sim.corr) if as_plucker else sim.corr
    rng = np.random.default_rng(0)
    for _ in range(3):
        R = Rotation.from_rotvec(rng.normal(scale=0.05, size=3)).as_matrix() \
            @ corr.truth.R_2_1
        t = corr.truth.t_2_1 + rng.normal(scale=0.1, size=3)
        res = residuals.residuals(corr, type(corr.truth)(R, t))
        r = raypairs.ray_residuals(raypairs.RayPairs.from_correspondences(corr), R, t)
        assert np.allclose(res.angle_deg, np.degrees(np.abs(r) / np.sqrt(2.0)), rtol=1e-9,
                           atol=1e-12)
        assert np.allclose(res.angle_deg, np.sqrt((res.angle1_deg ** 2
                                                   + res.angle2_deg ** 2) / 2), rtol=1e-9)


def test_a_rig_given_as_lines_casts_no_false_cheirality_vote():
    """At the true pose, rays of a 4-camera rig in a random frame are never "behind" when
    given as lines (the feet from the frame's origin put half of them behind), and their
    angular residual is that of the rays with origins within the noise."""
    sim = simulate.simulate("non_central", n=300, noise_deg=0.057, seed=1, model1="rig",
                            options1={"n_cameras": 4})
    with_origins = residuals.check(sim.corr, "truth")
    as_line = residuals.check(as_lines(sim.corr), "truth")
    assert with_origins["behind"] == 0
    assert as_line["behind"] == 0
    assert as_line["angle_deg"]["rms"] == pytest.approx(with_origins["angle_deg"]["rms"],
                                                        rel=0.25)


BOTH_FORMS = [("central", None, None, None, 0.0), ("axial", None, None, None, 0.0),
              ("axial_infinite", None, None, None, 0.0), ("x_slit", None, None, None, 0.0),
              ("x_slit_infinite", None, None, None, 0.0),
              ("non_central", None, "rig", {"n_cameras": 4}, 0.3),
              ("central", "axial", None, None, 0.0)]


@pytest.mark.parametrize("class1,class2,model,options,outliers", BOTH_FORMS,
                         ids=lambda v: str(v))
def test_same_rays_in_both_forms_give_the_same_pose_within_the_noise(class1, class2, model,
                                                                     options, outliers):
    """Refined (and robust, with outliers), the two forms of the same rays agree within the
    reported standard deviation of the rotation, and pick the same classes."""
    sim = simulate.simulate(class1, class2, n=200, noise_deg=0.057, outliers=outliers, seed=0,
                            model1=model, options1=options)
    robust = outliers > 0
    a = estimate(sim.corr, robust=robust, refine=True)
    b = estimate(as_lines(sim.corr), robust=robust, refine=True)
    assert a.model == b.model
    std = max(np.linalg.norm(r.robust["refine"]["std"]["rotation_deg"]) for r in (a, b))
    assert rotation_deg(a.pose.R_2_1, b.pose.R_2_1) < std
    assert rotation_deg(b.pose.R_2_1, sim.corr.truth.R_2_1) < 4 * std
    assert a.determined == b.determined


def test_axial_rays_as_lines_keep_their_class_in_the_linear_estimate():
    """`--no-robust --no-refine` on an axial set as Plücker lines picked another class (here
    non_central; x_slit in the issue): the feet from a far frame origin changed the rays'
    extent, hence the ladder's tolerances, and the angles model selection compares."""
    sim = simulate.simulate("axial", n=200, noise=1e-3, noise_deg=0.057, seed=1)
    a, b = estimate(sim.corr), estimate(as_lines(sim.corr))
    assert a.model == b.model
    assert rotation_deg(a.pose.R_2_1, b.pose.R_2_1) < 0.05


SAMPLES = sorted(p.name for p in (ROOT / "sample_data").iterdir()
                 if p.suffix in (".csv", ".h5"))


@pytest.mark.parametrize("name", SAMPLES)
def test_both_forms_of_every_sample_give_the_same_pose(name):
    """Every sample_data correspondence file, read and given again as Plücker lines: the
    linear estimate (`--no-robust --no-refine`, the part that runs on every file quickly)
    answers the same classes, the same verdict and the same pose within the noise."""
    from gencam_cli.errors import DegenerateError

    corr = io.read_correspondences(str(ROOT / "sample_data" / name))
    results = []
    for c in (corr, as_lines(corr)):
        try:
            results.append(estimate(c))
        except DegenerateError as error:   # a degenerate sample: the same refusal
            results.append(type(error).__name__)
    a, b = results
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
        return
    assert a.model == b.model and a.determined == b.determined
    if a.determined["rotation"]:
        error = rotation_deg(a.pose.R_2_1, corr.truth.R_2_1) if corr.truth else 0.0
        assert rotation_deg(a.pose.R_2_1, b.pose.R_2_1) <= max(0.25 * error, 1e-6)
