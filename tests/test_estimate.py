"""The linear estimate of every class and mixed pair (estimate/, extract.py): exact at the
minimal count, errors falling with N under noise, covariant under units and frames, the rig
cases recovered, degeneracies reported."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from gencam_cli import classes, essential, plucker, simulate
from gencam_cli.errors import DegenerateError, InputError
from gencam_cli.estimate import estimate, estimate_linear, fit_from_json
from gencam_cli.rays import CorrespondenceSet

CLASSES = ("non_central", "axial", "axial_infinite", "x_slit", "x_slit_infinite", "central",
           "linear_complex")
MIXED = (("central", "axial"), ("central", "non_central"), ("axial", "x_slit"),
         ("x_slit_infinite", "axial"), ("non_central", "axial_infinite"),
         ("central", "x_slit"))


def true_fit(camera):
    """The ClassFit of a simulated camera's true primitives."""
    name = camera.name
    obj = {"class": "non_central" if name == "linear_complex" else name,
           "linear_complex": name == "linear_complex", **camera.primitives}
    return fit_from_json(obj)


def rotation_error_deg(R, R_true):
    return np.degrees(np.linalg.norm(Rotation.from_matrix(R @ R_true.T).as_rotvec()))


def translation_error(lin, truth):
    """Relative error of t; for an undetermined scale, of the direction of the baseline between
    the canonical origins (the centres), which is what the data fix."""
    if lin.determined["scale"]:
        return np.linalg.norm(lin.pose.t_2_1 - truth.t_2_1) / np.linalg.norm(truth.t_2_1)
    _, tc = essential.canonical_pose(lin.pose.R_2_1, lin.pose.t_2_1, lin.fit1, lin.fit2)
    _, tc_true = essential.canonical_pose(truth.R_2_1, truth.t_2_1, lin.fit1, lin.fit2)
    return np.linalg.norm(tc / np.linalg.norm(tc) - tc_true / np.linalg.norm(tc_true))


def minimal_case(class1, class2, seed):
    fit_probe = simulate.simulate(class1, class2, n=30, seed=seed)
    f1, f2 = true_fit(fit_probe.camera1), true_fit(fit_probe.camera2)
    n_min = essential.factor_map(f1.basis, f2.basis).n_min
    sim = simulate.simulate(class1, class2, n=n_min, seed=seed)
    return sim, true_fit(sim.camera1), true_fit(sim.camera2), n_min


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("cls", CLASSES)
def test_noise_free_minimal_count_is_exact(cls, seed):
    sim, f1, f2, n_min = minimal_case(cls, cls, seed)
    lin = estimate_linear(sim.corr, f1, f2)
    assert lin.n == n_min == lin.n_min
    assert lin.null_dim == 1
    assert lin.determined == {"rotation": True, "translation": True,
                              "scale": cls != "central"}
    assert rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1) < 1e-8
    assert translation_error(lin, sim.truth) < 1e-8


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("pair", MIXED, ids=lambda p: f"{p[0]}-{p[1]}")
def test_noise_free_minimal_count_mixed_pairs(pair, seed):
    sim, f1, f2, n_min = minimal_case(*pair, seed)
    lin = estimate_linear(sim.corr, f1, f2)
    assert lin.E.shape == (f2.dim, f1.dim)
    assert all(lin.determined.values())
    assert rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1) < 1e-8
    assert translation_error(lin, sim.truth) < 1e-8


def test_central_central_unit_baseline_and_cheirality():
    sim = simulate.simulate("central", n=60, seed=4)
    lin = estimate_linear(sim.corr, true_fit(sim.camera1), true_fit(sim.camera2))
    _, tc = essential.canonical_pose(lin.pose.R_2_1, lin.pose.t_2_1, lin.fit1, lin.fit2)
    assert np.linalg.norm(tc) == pytest.approx(1.0, abs=1e-12)
    assert lin.determined == {"rotation": True, "translation": True, "scale": False}
    assert lin.extraction.evidence["in_front"] == 1.0
    assert rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1) < 1e-9


def test_central_infinite_reports_the_rotation_family():
    sim = simulate.simulate("central_infinite", n=40, seed=2)
    lin = estimate_linear(sim.corr, true_fit(sim.camera1), true_fit(sim.camera2))
    assert lin.n_min == 4
    assert not lin.determined["rotation"] and not lin.determined["translation"]
    # The member returned fits the data exactly all the same.
    assert np.abs(residual_alg(sim.corr, lin.pose)).max() < 1e-10


def residual_alg(corr, pose):
    """Eq. 5 with unit directions, per correspondence."""
    L1 = plucker.transform(plucker.normalize(corr.view1.plucker), pose.R_2_1, pose.t_2_1)
    return plucker.reciprocal(L1, plucker.normalize(corr.view2.plucker))


@pytest.mark.parametrize("cls", ("non_central", "axial", "x_slit", "central"))
def test_errors_fall_as_n_grows(cls):
    errs = []
    for n in (60, 2000):
        e = []
        for seed in range(3):
            sim = simulate.simulate(cls, n=n, seed=seed, noise_deg=0.02)
            lin = estimate_linear(sim.corr, true_fit(sim.camera1), true_fit(sim.camera2))
            e.append(rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1))
        errs.append(np.median(e))
    assert errs[1] < 0.5 * errs[0]
    assert errs[1] < 0.5  # degrees, at 0.02 deg of ray noise


@pytest.mark.parametrize("cls", CLASSES)
def test_noisy_estimate_is_bounded_against_truth(cls):
    sim = simulate.simulate(cls, n=1000, seed=11, noise_deg=0.01)
    lin = estimate_linear(sim.corr, true_fit(sim.camera1), true_fit(sim.camera2))
    assert rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1) < 1.0
    assert translation_error(lin, sim.truth) < 0.2


def test_too_few_correspondences_is_an_input_error():
    sim = simulate.simulate("axial", n=15, seed=0)
    with pytest.raises(InputError, match="model axial needs at least 16 correspondences, got 15"):
        estimate_linear(sim.corr, true_fit(sim.camera1), true_fit(sim.camera2))


# --- covariance ---------------------------------------------------------------------------


def _scaled(corr, k):
    from gencam_cli.rays import RaySet
    v1 = RaySet.from_origins(corr.view1.origins * k, corr.view1.directions)
    v2 = RaySet.from_origins(corr.view2.origins * k, corr.view2.directions)
    return CorrespondenceSet(v1, v2)


@pytest.mark.parametrize("cls", ("non_central", "x_slit", "axial"))
def test_units_scale_t_and_nothing_else(cls):
    sim = simulate.simulate(cls, n=300, seed=3, noise_deg=0.05)
    base = estimate(sim.corr, model=cls)
    mm = estimate(_scaled(sim.corr, 1000.0), model=cls)
    np.testing.assert_allclose(mm.pose.R_2_1, base.pose.R_2_1, atol=1e-9)
    np.testing.assert_allclose(mm.pose.t_2_1, 1000.0 * base.pose.t_2_1, rtol=1e-7)


@pytest.mark.parametrize("cls, k", [("non_central", 1e-20), ("non_central", 1e15),
                                    ("axial", 1e-20), ("x_slit", 1e15), ("central", 1e-20),
                                    ("central", 1e12)])
def test_default_pipeline_is_covariant_under_extreme_units(cls, k):
    """The robust estimate and refinement in units 1e-20 or 1e15 times the file's: the same
    rotation and verdict, t scaled (for central views its direction between the centres).
    Each failed once: rays below 1e-12 units were taken for central ones (an absolute
    tolerance), Levenberg-Marquardt's step lost the rotation's columns of a Jacobian whose
    t columns were 1e30 times larger, and the precision of central views 1e10 units from the
    frame origin cancelled to noise."""
    # Without wrong matches: every residual is far inside the inlier threshold, so that no
    # row sits on its edge, where the last bits that any change of units moves decide.
    sim = simulate.simulate(cls, n=200, seed=4, noise_deg=0.05)
    base = estimate(sim.corr, robust=None, refine=True)
    assert "refine" in base.robust   # the JSON parts the robust stage added
    moved = estimate(_scaled(sim.corr, k), robust=None, refine=True)
    assert moved.determined == base.determined
    np.testing.assert_allclose(moved.pose.R_2_1, base.pose.R_2_1, atol=1e-8)
    if cls != "central":
        np.testing.assert_allclose(moved.pose.t_2_1 / k, base.pose.t_2_1, rtol=1e-7)
    else:
        tc0, tc1 = (essential.canonical_pose(e.pose.R_2_1, e.pose.t_2_1, e.linear.fit1,
                                             e.linear.fit2)[1] for e in (base, moved))
        # t in the view frames is the centres' offset plus the unit baseline: 1e12 units from
        # the frame origin it carries the baseline to a few of its own ulps only.
        ulp = np.spacing(np.abs(moved.pose.t_2_1).max())
        np.testing.assert_allclose(tc1, tc0, atol=1e-7 + 4.0 * ulp)


# Each class twice (it was 8 examples over the 3 classes drawn at random: 480 s of the suite
# on a loaded machine, each example two forced-model estimates with their sub-class checks).
@pytest.mark.parametrize("cls", ("non_central", "axial", "central"))
@settings(max_examples=2, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_rigid_change_of_a_view_frame_changes_the_pose_accordingly(seed, cls):
    rng = np.random.default_rng(seed)
    sim = simulate.simulate(cls, n=200, seed=seed % 1000, noise_deg=0.03)
    Rb = Rotation.random(random_state=rng).as_matrix()
    tb = rng.normal(size=3) * 5
    moved = CorrespondenceSet(sim.corr.view1, sim.corr.view2.transformed(Rb, tb))
    base = estimate(sim.corr, model=cls)
    new = estimate(moved, model=cls)
    # X_2' = Rb X_2 + tb = (Rb R) X_1 + (Rb t + tb)
    np.testing.assert_allclose(new.pose.R_2_1, Rb @ base.pose.R_2_1, atol=1e-8)
    if cls != "central":
        np.testing.assert_allclose(new.pose.t_2_1, Rb @ base.pose.t_2_1 + tb, atol=1e-7)
    else:
        _, tc0 = essential.canonical_pose(base.pose.R_2_1, base.pose.t_2_1, base.linear.fit1,
                                          base.linear.fit2)
        _, tc1 = essential.canonical_pose(new.pose.R_2_1, new.pose.t_2_1, new.linear.fit1,
                                          new.linear.fit2)
        # The canonical frames differ by the rotation of the view frame only for central.
        Rc = new.linear.fit2.R_c_v @ Rb @ base.linear.fit2.R_c_v.T
        np.testing.assert_allclose(tc1, Rc @ tc0, atol=1e-8)


# --- rigs ---------------------------------------------------------------------------------


@pytest.mark.parametrize("pairs", ("cross", "same", "any"))
def test_stereo_pair_is_axial(pairs):
    sim = simulate.simulate("axial", n=80, seed=5, model1="stereo", rig_pairs=pairs)
    result = estimate(sim.corr)
    assert result.model == {"view1": "axial", "view2": "axial"}
    assert all(result.determined.values())
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 1e-8
    assert translation_error(result.linear, sim.truth) < 1e-8


def test_locally_central_rig_recovered_from_the_rank_16_system():
    sim = simulate.simulate("non_central", n=80, seed=6, rig_pairs="same")
    lin = estimate_linear(sim.corr, classes.non_central(), classes.non_central())
    assert lin.null_dim == 2 and lin.unknowns == 18  # rank 16 (Li, Hartley, Kim 2008)
    assert all(lin.determined.values())
    assert rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1) < 1e-8
    assert translation_error(lin, sim.truth) < 1e-8


def test_locally_central_rig_in_pure_translation_has_no_scale():
    sim = simulate.simulate("non_central", n=80, seed=6, rig_pairs="same", motion="translation")
    lin = estimate_linear(sim.corr, classes.non_central(), classes.non_central())
    assert lin.null_dim >= 2
    assert lin.determined["rotation"] and lin.determined["translation"]
    assert not lin.determined["scale"]
    assert rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1) < 1e-8
    t, tt = lin.pose.t_2_1, sim.truth.t_2_1
    assert abs(abs(t @ tt) / (np.linalg.norm(t) * np.linalg.norm(tt)) - 1) < 1e-10


def test_axial_locally_central_rig_stereo_tracked_over_time():
    sim = simulate.simulate("axial", n=80, seed=7, model1="stereo", rig_pairs="same")
    lin = estimate_linear(sim.corr, true_fit(sim.camera1), true_fit(sim.camera2))
    assert lin.null_dim >= 2
    assert all(lin.determined.values())
    assert rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1) < 1e-8
    assert translation_error(lin, sim.truth) < 1e-8


# --- degeneracies -------------------------------------------------------------------------


def test_forced_model_more_general_than_the_data_answers_with_the_right_class():
    sim = simulate.simulate("central", n=60, seed=8)
    result = estimate(sim.corr, model="non_central")
    assert result.model == {"view1": "central", "view2": "central"}
    assert any("more general than the data" in w for w in result.warnings)
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 1e-8
    with pytest.raises(DegenerateError, match="more general than the data") as info:
        estimate(sim.corr, model="non_central", strict=True)
    assert info.value.evidence["null_dim"] > 1
    assert info.value.result["model"] == {"view1": "central", "view2": "central"}


def test_axial_data_under_a_non_central_model():
    sim = simulate.simulate("axial", n=60, seed=9)
    result = estimate(sim.corr, model="non_central")
    assert result.model == {"view1": "axial", "view2": "axial"}
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 1e-8


def test_linear_complex_uses_its_reduced_system():
    sim = simulate.simulate("linear_complex", n=60, seed=10)
    # The 17-point system is degenerate on these rays ...
    lin17 = estimate_linear(sim.corr, classes.non_central(), classes.non_central())
    assert lin17.null_dim >= 2
    # ... and the classified linear complex gives the 16-point system.
    result = estimate(sim.corr)
    assert result.linear.fit1.name == classes.LINEAR_COMPLEX
    assert result.linear.n_min == 16 and result.linear.null_dim == 1
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 1e-8


def test_planar_scene_is_detected():
    sim = simulate.simulate("central", n=60, seed=12, scene="planar")
    lin = estimate_linear(sim.corr, true_fit(sim.camera1), true_fit(sim.camera2))
    assert lin.null_dim == 3  # as for the classic 8-point method
    result = estimate(sim.corr)
    assert any("planar" in w for w in result.warnings)
    assert not result.determined["rotation"]
    with pytest.raises(DegenerateError, match="homography"):
        estimate(sim.corr, strict=True)


# --- noisy rays, classified by default --------------------------------------------------


@pytest.mark.parametrize("cls", ("axial", "x_slit", "axial_infinite"))
def test_noisy_rays_get_their_class_not_the_noise_free_non_central(cls):
    # 1 mm and 0.057 deg (0.5 px) of noise: at the noise-free default tolerance classify
    # calls the rays non_central, whose 17-point system is degenerate on them.
    sim = simulate.simulate(cls, n=300, seed=21, noise=1e-3, noise_deg=0.057)
    assert classes.classify(sim.corr.view1).name == "non_central"
    result = estimate(sim.corr)
    assert result.model == {"view1": cls, "view2": cls}
    assert result.selection["tolerance_relative"] > 0
    assert any("noise-free default tolerance" in w for w in result.warnings)
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 0.5
    # A tolerance given by the user decides instead.
    forced = estimate(sim.corr, tol=1e-12)
    assert forced.model["view1"] == "non_central" and forced.selection is None


def test_refined_selection_keeps_the_class_the_rays_fit_whatever_the_linear_rms():
    """Refined, the pose fits the rays as given whatever they are called: the class is the
    one their geometry fits within the ladder's tolerance, not the one whose linear
    estimator happened to do better. 100 noisy rays of an axial rig (1 mm on the origins):
    the nested test on the linear poses rejected the axis in two of these three sets."""
    sim = simulate.simulate("axial", n=300, noise=1e-3, seed=5)
    rules = []
    for k in range(3):
        corr = sim.corr.subset(slice(100 * k, 100 * k + 100))
        refined = estimate(corr, robust=None, refine=True)
        assert refined.model == {"view1": "axial", "view2": "axial"}
        assert refined.selection["rule"] == "most_specific"
        assert all(refined.determined.values())
        linear = estimate(corr)
        assert linear.selection["rule"] == "nested_test"
        chosen = next(c for c in linear.selection["candidates"]
                      if c["model"] == linear.model)
        assert chosen["nested_test"]["pass"]
        rules.append(linear.model["view1"])
    assert rules.count("non_central") == 2     # the linear estimators' verdict


def test_refined_selection_still_tests_two_central_views():
    """Two central views fix the scale (5 unknowns against 6): a nested model, which the
    refined rule still tests; every other rung is kept by specificity alone."""
    from types import SimpleNamespace

    from gencam_cli.estimate.selection import _refined_choice

    def cand(k, name):
        fit = SimpleNamespace(name=name)
        return (k, SimpleNamespace(fit1=fit, fit2=fit), 1.0)

    passed, failed = {"pass": True}, {"pass": False}
    cands = [cand(0.0, "non_central"), cand(1e-3, "axial"), cand(1e-2, "central")]
    assert _refined_choice(cands, [passed, failed, failed]) is cands[1]
    assert _refined_choice(cands, [passed, failed, passed]) is cands[2]
    assert _refined_choice(cands[:2], [failed, failed]) is cands[1]


def test_noisy_rays_of_one_line_are_degenerate():
    sim = simulate.simulate("single_ray", n=100, seed=22, noise_deg=0.05)
    with pytest.raises(DegenerateError, match="degenerate class"):
        estimate(sim.corr)


def test_refit_from_a_given_rotation_without_search():
    sim = simulate.simulate("axial", n=200, seed=23, noise_deg=0.02)
    f1, f2 = true_fit(sim.camera1), true_fit(sim.camera2)
    full = estimate_linear(sim.corr, f1, f2)
    R0 = Rotation.from_rotvec([0.02, -0.01, 0.03]).as_matrix() @ sim.truth.R_2_1
    quick = estimate_linear(sim.corr, f1, f2, R_init=R0, search=False)
    np.testing.assert_allclose(quick.pose.R_2_1, full.pose.R_2_1, atol=1e-8)
    np.testing.assert_allclose(quick.pose.t_2_1, full.pose.t_2_1, atol=1e-7)


def test_noisy_stereo_pair_tracked_over_time():
    # Pixel noise keeps every ray through its camera's centre: the spurious solutions of the
    # locally-central rig stay exact while the true one is only near-null; cheirality finds it.
    sim = simulate.simulate("axial", n=300, seed=24, model1="stereo", rig_pairs="same",
                            noise_deg=0.057)
    lin = estimate_linear(sim.corr, true_fit(sim.camera1), true_fit(sim.camera2))
    assert all(lin.determined.values())
    assert lin.extraction.evidence["in_front"] > 0.9
    assert rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1) < 0.5
    assert translation_error(lin, sim.truth) < 0.1


# --- what classify's evidence tells the estimate ------------------------------------------


def test_noisy_elliptic_congruence_says_why_the_17_point_system_is_degenerate():
    sim = simulate.simulate("elliptic_congruence", n=300, seed=25, noise=1e-3, noise_deg=0.057)
    result = estimate(sim.corr)
    assert result.model == {"view1": "non_central", "view2": "non_central"}
    ev = result.selection["congruence"]
    assert ev["type"] == "elliptic" and ev["null_dim"] == 2
    assert ev["form_eigenvalues"][0] * ev["form_eigenvalues"][1] > 0   # no real line
    assert any("elliptic linear congruence" in w and "17-point system is degenerate" in w
               for w in result.warnings)
    assert "congruence" in result.to_json()["model_selection"]


def test_rays_without_a_congruence_get_no_congruence_warning():
    sim = simulate.simulate("axial", n=300, seed=21, noise=1e-3, noise_deg=0.057)
    result = estimate(sim.corr)
    assert "congruence" not in result.selection
    assert not any("congruence" in w for w in result.warnings)


def test_a_degenerate_row_raises_the_same_evidence_at_a_given_tol_and_on_the_ladder():
    sim = simulate.simulate("non_central_1d", n=300, seed=40, noise=1e-3, noise_deg=0.057)
    with pytest.raises(DegenerateError) as ladder:
        estimate(sim.corr)
    tol = 1e-2 * classes.extent(sim.corr.view1)
    with pytest.raises(DegenerateError) as given:
        estimate(sim.corr, tol=tol)
    assert set(ladder.value.evidence) == set(given.value.evidence)
    assert ladder.value.evidence["class"] == given.value.evidence["class"] == "non_central_1d"
    assert "within 0.01 of their extent" in str(ladder.value)
    assert "within" not in str(given.value)


# --- forced models more general than noisy rays (section 3) -------------------------------

TOO_GENERAL = (("x_slit_infinite", "axial"), ("axial", "non_central"),
               ("central", "non_central"), ("x_slit", "non_central"),
               ("x_slit_infinite", "non_central"), ("central", "axial"))


@pytest.mark.parametrize("data,model", TOO_GENERAL, ids=lambda v: v)
def test_noisy_rays_under_a_too_general_forced_model_get_the_specific_class(data, model):
    # 1 mm and 0.057 deg of noise: the forced system's exact null space is 1-dimensional, and
    # the pose from it was up to ~150 deg off (x_slit_infinite under axial), marked determined.
    sim = simulate.simulate(data, n=300, seed=31, noise=1e-3, noise_deg=0.057)
    result = estimate(sim.corr, model=model)
    assert any("more general than the data" in w for w in result.warnings)
    forced_dim = classes.non_central().dim if model == "non_central" \
        else classes.fit_class(sim.corr.view1, model).dim
    assert result.linear.fit1.dim < forced_dim and result.linear.fit2.dim < forced_dim
    assert result.selection["forced"] == {"view1": model, "view2": model}
    assert len(result.selection["forced_smallest_singular_values"]) == 4
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 1.0
    assert result.determined["rotation"]


@pytest.mark.parametrize("data,model", TOO_GENERAL[:2], ids=lambda v: v)
def test_noisy_rays_under_a_too_general_forced_model_strict_is_degenerate(data, model):
    sim = simulate.simulate(data, n=300, seed=32, noise=1e-3, noise_deg=0.057)
    with pytest.raises(DegenerateError, match="more general than the data") as info:
        estimate(sim.corr, model=model, strict=True)
    evidence = info.value.evidence
    assert evidence["model_selection"]["forced"] == {"view1": model, "view2": model}
    assert len(evidence["smallest_singular_values"]) == 4
    chosen = info.value.result
    assert chosen["model"] != {"view1": model, "view2": model}
    assert rotation_error_deg(np.array(chosen["R"]), sim.truth.R_2_1) < 1.0


@pytest.mark.parametrize("data", ("axial", "non_central"))
def test_a_forced_model_is_judged_on_a_sample_of_many_rays(data):
    """Beyond twice the coarse sample of the line fits, the sub-classes of a forced
    non_central model are fitted on it first, then polished in a few passes over the rest
    (``primitives._POLISH_PASSES``), and compared on a sample of the rows: axial rays are
    still found too specific for it, and a rig's non-central rays keep it."""
    from gencam_cli.classes import primitives

    n = 3 * primitives._COARSE_SAMPLE
    sim = simulate.simulate(data, n=n, seed=37, noise=1e-3, noise_deg=0.057)
    result = estimate(sim.corr, model="non_central")
    swapped = any("more general than the data" in w for w in result.warnings)
    assert swapped == (data == "axial")
    assert result.model == {"view1": data, "view2": data}
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 0.1


@pytest.mark.parametrize("data,model,seed", [
    ("central", "non_central", 0), ("central", "axial", 1), ("non_central", "non_central", 1),
    ("axial", "axial", 0), ("x_slit", "x_slit", 2)])
def test_a_determined_forced_model_judges_its_sub_classes_from_its_pose(data, model, seed,
                                                                        monkeypatch):
    """When the forced model's system fixes the pose, its sub-classes are extracted from it
    without the rotation search: the verdict (swapped or kept) and the pose are those of the
    search. These seeds take that path (their forced systems are not degenerate); central
    rays forced more general are swapped, the others kept."""
    from gencam_cli.estimate import selection

    sim = simulate.simulate(data, n=300, seed=seed, noise=1e-3, noise_deg=0.057)
    assert not selection._degenerate(estimate_linear(
        sim.corr, *(classes.non_central() if model == "non_central" else
                    classes.fit_class(v, model) for v in (sim.corr.view1, sim.corr.view2))))
    fast = estimate(sim.corr, model=model)
    real = selection.estimate_linear
    monkeypatch.setattr(selection, "estimate_linear",
                        lambda *a, R_init=None, search=True, **k: real(*a, **k))
    searched = estimate(sim.corr, model=model)
    assert fast.model == searched.model
    assert any("more general" in w for w in fast.warnings) == (data == "central")
    assert rotation_error_deg(fast.pose.R_2_1, searched.pose.R_2_1) < 1e-9
    np.testing.assert_allclose(fast.pose.t_2_1, searched.pose.t_2_1, atol=1e-9)


def test_push_broom_rays_forced_axial_robust_and_refined():
    # The reported case, through the robust stage and refinement as `gencam estimate` runs it.
    sim = simulate.simulate("x_slit_infinite", n=300, seed=33, noise=1e-3, noise_deg=0.057)
    result = estimate(sim.corr, model="axial", robust=None, refine=True)
    assert result.model == {"view1": "x_slit_infinite", "view2": "x_slit_infinite"}
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 1.0


@pytest.mark.parametrize("cls", ("axial", "x_slit_infinite", "non_central", "central"))
def test_an_honest_forced_model_is_left_untouched(cls):
    sim = simulate.simulate(cls, n=300, seed=34, noise=1e-3, noise_deg=0.057)
    result = estimate(sim.corr, model=cls)
    assert result.model == {"view1": cls, "view2": cls}
    assert result.selection is None
    assert not any("more general than the data" in w for w in result.warnings)
    fits = [classes.non_central() if cls == "non_central" else classes.fit_class(v, cls)
            for v in (sim.corr.view1, sim.corr.view2)]
    plain = estimate_linear(sim.corr, *fits)
    np.testing.assert_array_equal(result.pose.R_2_1, plain.pose.R_2_1)
    np.testing.assert_array_equal(result.pose.t_2_1, plain.pose.t_2_1)
    assert rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 1.0


def test_rays_forced_central_that_miss_one_point_are_said_so():
    """An axial camera forced central (found by a QA pass): through the fitted centre the
    noise-free rays fit only a pose 0.6 deg off, with 40 of 200 rows rejected and a small
    std. The rays as given fit that far better (F test), the answer says so with the
    evidence, and ``strict`` refuses it."""
    sim = simulate.simulate("axial", n=200, seed=35)
    result = estimate(sim.corr, model="central", robust=None, refine=True)
    misfit = result.robust["refine"]["central_misfit"]
    assert misfit["F"] > misfit["critical"] and misfit["rms_angle_deg_as_given"] < 1e-9
    assert any("do not pass through one point" in w for w in result.warnings)
    with pytest.raises(DegenerateError, match="do not pass through one point") as info:
        estimate(sim.corr, model="central", robust=None, refine=True, strict=True)
    assert info.value.evidence["central_misfit"]["dof"] == misfit["dof"]


def test_a_forced_model_is_not_swapped_for_a_central_one_its_rays_miss():
    """A noise-free rig forced axial (found by a QA pass): the linear estimates of axial and
    central fit about as badly, and the forced model was swapped for central, 1.07 deg off,
    "more general than the data". Under central the rays miss one point, so the forced
    model is kept, and gives the exact pose."""
    from pathlib import Path

    from gencam_cli import io

    corr = io.read_correspondences(str(Path(__file__).resolve().parent.parent / "sample_data"
                                       / "non_central_exact.csv"))
    result = estimate(corr, model="axial", robust=None, refine=True)
    assert result.model == {"view1": "axial", "view2": "axial"}
    assert any("the forced model is kept" in w for w in result.warnings)
    assert rotation_error_deg(result.pose.R_2_1, corr.truth.R_2_1) < 1e-8


@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_central_rays_forced_central_fit_their_centre(noise):
    """Rays of a central camera, exact or with 1 mm of noise on their origins (which makes
    the rays' extent the noise itself), fit through their centre as well as given: no
    misfit, whatever the class is called."""
    sim = simulate.simulate("central", n=200, seed=36, noise=noise, noise_deg=0.05)
    for model in ("central", None):
        result = estimate(sim.corr, model=model, robust=None, refine=True)
        assert "central_misfit" not in result.robust["refine"]
        assert not any("one point" in w for w in result.warnings)


def test_system_gap_of_the_data_classes_and_of_a_too_general_model():
    """The gap that lets given classes stand without extracting a pose: clear for the
    data's own classes, absent for a model more general than the rays (section 3)."""
    from gencam_cli.estimate.linear import system_gap

    sim = simulate.simulate("axial", n=120, seed=37, noise_deg=0.02)
    axial = [classes.fit_class(v, "axial") for v in (sim.corr.view1, sim.corr.view2)]
    assert system_gap(sim.corr, *axial)
    assert not system_gap(sim.corr, classes.non_central(), classes.non_central())


# --- issue 10, point 6: two central views and a candidate space of dimension >= 2 ----------

@pytest.mark.parametrize("dim", [2, 3])
def test_central_views_from_a_candidate_space_keep_a_unit_baseline(dim):
    """E = -[t]x R does not depend on the length of t: whatever the candidate space, two
    central views give t at unit length with "scale" false (it came out t = 0 with "scale"
    true, and a 0/0 in the residual of that pose vector)."""
    import warnings

    from gencam_cli import extract

    sim = simulate.simulate("central", n=100, noise_deg=0.05, seed=1)
    corr = sim.corr
    f1, f2 = true_fit(sim.camera1), true_fit(sim.camera2)
    cond1, cond2 = essential.conditioning(f1, f2, corr.view1.plucker, corr.view2.plucker)
    emap = essential.factor_map(cond1.basis, cond2.basis)
    sol = essential.solve_rays(corr.view1.plucker, corr.view2.plucker, cond1, cond2, emap)
    zeros = np.zeros((len(corr), 3))
    cheirality = extract.Cheirality(cond1.lines(corr.view1.plucker), zeros,
                                    cond2.lines(corr.view2.plucker), zeros)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        ext = extract.extract(emap, sol.vectors[:, -dim:], cheirality, unit=2.5)
        residual = sol.residual(emap.Mw @ essential.pose_vector(ext.R, ext.t))
    assert ext.determined["scale"] is False
    assert np.linalg.norm(ext.t) == pytest.approx(2.5, rel=1e-12)
    assert np.isfinite(residual)
    R, t = essential.similarity_pose(ext.R, ext.t, f1, cond1, f2, cond2)
    assert rotation_error_deg(R, corr.truth.R_2_1) < 1.0
    assert ext.evidence["in_front"] > 0.9


# --- issue 10, point 7: an elliptic linear congruence is no reduced system -----------------

@pytest.mark.parametrize("seed", [0, 3])
def test_linear_estimate_on_an_elliptic_congruence_does_not_claim_the_rotation(seed):
    """The 17-point system is degenerate on rays spanning 4 dimensions of line space: the
    linear estimate (tens of degrees off) must not say the rotation is determined, and
    ``strict`` exits 1 with the evidence."""
    sim = simulate.simulate("elliptic_congruence", n=300, noise=1e-3, noise_deg=0.057,
                            seed=seed)
    result = estimate(sim.corr)
    assert "congruence" in result.selection
    error = rotation_error_deg(result.pose.R_2_1, sim.corr.truth.R_2_1)
    assert not result.determined["rotation"] or error < 1.0, error
    assert any("congruence" in w for w in result.warnings)
    with pytest.raises(DegenerateError):
        estimate(sim.corr, strict=True)


# --- issue 10, case 5: model selection by a test on nested models ---------------------------

def test_forced_model_the_data_determine_is_kept():
    """A small rig (3 cameras, radius 0.05) at 0.057 deg, N = 300, forced non_central: its
    system is well determined, so the forced model stands (the fixed factor 1.5 swapped in
    central, 42 % worse in RMS angle, with scale undetermined and a warning calling the
    system multi-dimensional)."""
    sim = simulate.simulate("non_central", n=300, noise_deg=0.057, seed=2, model1="rig",
                            options1={"n_cameras": 3, "radius": 0.05})
    result = estimate(sim.corr, model="non_central")
    assert result.model == {"view1": "non_central", "view2": "non_central"}
    assert result.determined == {"rotation": True, "translation": True, "scale": True}
    assert not any("multi-dimensional" in w for w in result.warnings)
    assert rotation_error_deg(result.pose.R_2_1, sim.corr.truth.R_2_1) < 0.3
    estimate(sim.corr, model="non_central", strict=True)  # no DegenerateError


def test_nested_test_follows_the_sampling_scatter():
    """At N = 300 the RMS of a fit scatters by ~4 %: a specific model 2 % worse passes, one
    42 % worse fails; the margin shrinks with N; noise-free fits tie."""
    from gencam_cli.estimate import nested_test

    assert nested_test(1.02, 9, 1.0, 18, 300)["pass"]
    assert not nested_test(1.42, 9, 1.0, 18, 300)["pass"]
    assert nested_test(1.04, 9, 1.0, 18, 300)["pass"]
    assert not nested_test(1.04, 9, 1.0, 18, 30000)["pass"]
    assert nested_test(3e-13, 9, 1e-13, 18, 300)["pass"]


# --- issue 11: estimate() over one options object --------------------------------------------

def test_options_object_and_keywords_give_the_same_estimate():
    """``estimate(corr, **keywords)`` builds an EstimateOptions; giving one (with keywords
    over it) is the same call; a misspelt keyword or a non-options positional is a TypeError,
    not a silently ignored setting."""
    from gencam_cli.estimate import EstimateOptions

    sim = simulate.simulate("axial", n=60, seed=4, noise_deg=0.01)
    by_keywords = estimate(sim.corr, model="axial", seed=3)
    by_options = estimate(sim.corr, EstimateOptions(model="central", seed=3), model="axial")
    assert by_options.to_json() == by_keywords.to_json()
    with pytest.raises(TypeError, match="modle"):
        estimate(sim.corr, modle="axial")
    with pytest.raises(TypeError, match="EstimateOptions"):
        estimate(sim.corr, "axial")
    with pytest.raises(AttributeError):
        EstimateOptions().model = "axial"  # frozen: one call's options cannot drift


def test_estimate_does_not_import_scipy_optimize():
    """The linear estimate's polish is the project's own (extract._polishes): a fresh process
    that runs the default estimate (classification, robust stage, refinement) never imports
    scipy.optimize (~0.1 s of start-up)."""
    import subprocess
    import sys
    code = ("import sys\n"
            "from gencam_cli.estimate import estimate\n"
            "from gencam_cli.simulate import simulate\n"
            "estimate(simulate('axial', n=60, seed=1, noise=1e-3).corr)\n"
            "print(sorted(m for m in sys.modules if m.startswith('scipy.optimize')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_estimate_from_a_file_imports_no_scipy(tmp_path):
    """What ``gencam estimate`` runs (read a file, classify, select the model by the F-test,
    robust stage, refinement) imports no scipy at all: scipy.special alone (the F quantile)
    cost 0.2-0.3 s of every process, its quantiles are gencam_cli.stats'."""
    import subprocess
    import sys

    from gencam_cli import io

    path = str(tmp_path / "rig.h5")
    io.write_correspondences(path, simulate.simulate("non_central", n=120, seed=2,
                                                     noise_deg=0.1, outliers=0.2).corr)
    code = ("import sys\n"
            "from gencam_cli import io\n"
            "from gencam_cli.estimate import estimate\n"
            f"r = estimate(io.read_correspondences({path!r}), robust=None, refine=True)\n"
            "assert r.selection is not None, 'the noise ladder (and its F-test) did not run'\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout


def test_residual_summary_beyond_the_sample_size_is_a_seeded_sample(monkeypatch):
    """Beyond RESIDUAL_SAMPLE rows the summary is a sample's, and says so; its median angle
    is the full set's within the sampling scatter of a median (a few times
    1.25 sigma / sqrt(n))."""
    from gencam_cli import residuals
    from gencam_cli.estimate import pipeline

    sim = simulate.simulate("axial", n=2000, seed=5, noise_deg=0.05)
    monkeypatch.setattr(pipeline, "RESIDUAL_SAMPLE", 500)
    result = estimate(sim.corr, robust=False, refine=False)
    summary = result.residuals
    assert summary["sampled"] and summary["n_sampled"] == 500
    assert summary["n_correspondences"] == 2000
    full = residuals.check(sim.corr, result.pose)["angle_deg"]
    scatter = 1.2533 * full["rms"] / np.sqrt(500)
    assert abs(summary["angle_deg"]["median"] - full["median"]) < 4 * scatter
    again = estimate(sim.corr, robust=False, refine=False).residuals
    np.testing.assert_allclose(again["angle_deg"]["median"], summary["angle_deg"]["median"],
                               rtol=1e-12)


def test_residual_summary_of_inliers_samples_among_them(monkeypatch):
    """After robust estimation the summary is of the inliers; beyond RESIDUAL_SAMPLE of them
    it is a seeded sample drawn among their indices, the same rows as a sample of the
    inliers' own subset (nothing outside the inliers, nothing copied first)."""
    from gencam_cli import residuals
    from gencam_cli.estimate import pipeline

    sim = simulate.simulate("non_central", n=400, seed=4, noise_deg=0.05, outliers=0.3)
    monkeypatch.setattr(pipeline, "RESIDUAL_SAMPLE", 100)
    res = estimate(sim.corr, robust=True, refine=True)
    inl = np.asarray(res.robust["inlier_mask"], bool)
    summary = res.residuals
    assert summary["on"] == "inliers" and summary["sampled"]
    assert summary["n_correspondences"] == int(inl.sum()) and summary["n_sampled"] == 100
    inliers = sim.corr.subset(inl)
    pick = np.sort(np.random.default_rng(0).choice(len(inliers), 100, replace=False))
    expected = residuals.check(inliers.subset(pick), res.pose, determined=res.determined)
    for key in ("rms", "median", "p90", "max"):   # the same rows: equal to rounding
        np.testing.assert_allclose(summary["angle_deg"][key], expected["angle_deg"][key],
                                   rtol=1e-12)


def test_linear_system_notes_say_which_rows_they_judge():
    """Wrong matches make the linear system of all rows look nearly degenerate; when the
    robust stage then rejects them, the note says it judged all rows (so that a sound,
    determined robust pose does not read as taken from a degenerate system); without
    wrong matches (nothing rejected) the linear notes stand as they are."""
    sim = simulate.simulate("non_central", n=300, seed=1, noise_deg=0.1, outliers=0.3)
    res = estimate(sim.corr, robust=None, refine=True)
    rejected = int(np.count_nonzero(~np.asarray(res.robust["inlier_mask"], bool)))
    degenerate = [w for w in res.warnings if "degenerate" in w]
    assert rejected > 0 and degenerate and all(res.determined.values())
    assert all(w.startswith(f"linear estimate on all 300 correspondences, {rejected} of "
                            "which robust estimation then rejected: ") for w in degenerate)
    # The linear estimate that only seeds RANSAC was extracted from the exact null space;
    # alone, the same system's larger candidate spaces are searched.
    skipped = res.linear.extraction.evidence["near_spaces_skipped"]
    assert res.linear.null_dim == 1 and res.linear.rank_deficient and skipped
    assert any("without searching the larger candidate spaces" in w for w in degenerate)
    linear = estimate(sim.corr, robust=False, refine=False)
    assert "near_spaces_skipped" not in linear.linear.extraction.evidence
    assert sorted(linear.linear.extraction.evidence["null_dim_tried"]) == \
        sorted(str(m) for m in [1] + skipped)
    notes = [w for w in linear.warnings if "degenerate" in w]
    assert len(notes) == 1 and "candidate space, where it fits the data best" in notes[0]


def test_given_classes_the_data_determine_skip_the_subclass_check(monkeypatch):
    """Given classes (a camera's classification, a batch's --same-rig) whose linear system on
    the inliers has a clear gap are kept without estimating every sub-class pair (which cost
    a shared-class batch 0.6 s a pair, four times a classified one), nor even their own
    (the system's singular values say it; 0.84-0.99x a pair, paired); the same classes forced
    by name still get the check; the pose is the same either way."""
    from gencam_cli.estimate import selection

    sim = simulate.simulate("non_central", n=200, seed=1, noise_deg=0.11, outliers=0.3)
    fits = (classes.classify(sim.corr.view1).fit, classes.classify(sim.corr.view2).fit)
    assert fits[0].name == fits[1].name == "non_central"
    calls = []
    real = selection.estimate_linear
    monkeypatch.setattr(selection, "estimate_linear",
                        lambda *a, **k: calls.append(a[1].name + "/" + a[2].name) or real(*a, **k))
    given = estimate(sim.corr, fits=fits, robust=None, refine=True)
    assert calls == []      # the system's gap on the inliers alone: no pose extracted
    calls.clear()
    forced = estimate(sim.corr, model="non_central", robust=None, refine=True)
    assert len(calls) > 1                               # every sub-class pair, by name
    assert given.model == forced.model == {"view1": "non_central", "view2": "non_central"}
    np.testing.assert_allclose(given.pose.R_2_1, forced.pose.R_2_1, atol=1e-9)


@pytest.mark.parametrize("noise_deg", [0.0, 0.05])
def test_given_classes_more_general_than_the_data_still_give_way(noise_deg):
    """Given non-central classes on rays of an axial camera: the linear system is (nearly)
    degenerate on them (section 3), so the sub-classes are tried and axial answers, with the
    warning that says why."""
    sim = simulate.simulate("axial", n=300, seed=3, noise_deg=noise_deg, outliers=0.2)
    res = estimate(sim.corr, fits=(classes.non_central(), classes.non_central()),
                   robust=None, refine=True)
    assert res.model == {"view1": "axial", "view2": "axial"}
    assert any("more general than the data" in w for w in res.warnings)
