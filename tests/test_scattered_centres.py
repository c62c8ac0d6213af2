"""A pinhole calibrated as a general camera: its rays' origins scatter about the centre by
the calibration's noise, so the rays' extent (which the noise ladder's tolerances are
relative to) is that scatter and they are non-central at every rung. The non-central fit
then took the scatter for parallax and drifted to |t| ~ 1e10 with the translation
undetermined; the rays through the centres fix its direction
(:func:`selection.centres_fit_as_well`, a nested test of the refined fits)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from gencam_cli import essential, io, simulate
from gencam_cli.estimate import estimate
from gencam_cli.rays import CorrespondenceSet, RaySet

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
CENTRAL = {"view1": "central", "view2": "central"}


def rotation_deg(Ra, Rb):
    return float(np.degrees(Rotation.from_matrix(Ra @ Rb.T).magnitude()))


def baseline_error_deg(pose, truth, c1, c2):
    """Angle between the displacements ``R c1 + t - c2`` of the true centres under the two
    poses: what a central pair's translation determines."""
    d, d_true = (p.R_2_1 @ c1 + p.t_2_1 - c2 for p in (pose, truth))
    cosine = d @ d_true / np.linalg.norm(d) / np.linalg.norm(d_true)
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


def scattered(seed, noise, outliers=0.0):
    """A central pair with origins moved by ``noise`` (file units, across the rays) and
    0.05 deg on the directions, and the noise-free centres of its views."""
    sim = simulate.simulate("central", n=300, seed=seed, noise=noise, noise_deg=0.05,
                            outliers=outliers)
    exact = simulate.simulate("central", n=300, seed=seed, outliers=outliers)
    return sim, exact.corr.view1.origins[0], exact.corr.view2.origins[0]


@pytest.mark.parametrize("noise", [1e-3, 1e-2])
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("outliers", [0.0, 0.3])
def test_pinhole_with_scattered_origins_is_central(noise, seed, outliers):
    sim, c1, c2 = scattered(seed, noise, outliers)
    result = estimate(sim.corr, robust=None, refine=True)          # `gencam estimate`
    assert result.model == CENTRAL
    assert result.determined == {"rotation": True, "translation": True, "scale": False}
    evidence = result.selection["centres"]
    assert evidence["nested_test"]["pass"] and evidence["rows_clean"]
    assert max(evidence["rms_distance"]) < 5 * noise
    assert any("of a centre (the scatter of their origins)" in w for w in result.warnings)
    # Within 4 of the reported standard deviations, and the unit baseline of central pairs.
    precision = result.robust["refine"]["precision"]
    assert rotation_deg(result.pose.R_2_1, sim.truth.R_2_1) < 4 * precision["rotation_std_deg"]
    across_deg = np.degrees(precision["t_std_across"] / precision["displacement_norm"])
    assert baseline_error_deg(result.pose, sim.truth, c1, c2) < 4 * across_deg
    assert precision["displacement_norm"] == pytest.approx(1.0, abs=1e-2)


def test_the_linear_estimate_of_scattered_origins_is_central():
    sim, c1, c2 = scattered(0, 1e-3)
    result = estimate(sim.corr)                         # the library's linear default
    assert result.model == CENTRAL
    assert result.determined == {"rotation": True, "translation": True, "scale": False}
    assert rotation_deg(result.pose.R_2_1, sim.truth.R_2_1) < 4 * \
        result.precision["rotation_std_deg"]


def test_both_forms_of_scattered_origins_give_the_same_pose():
    sim, _, _ = scattered(1, 1e-3)
    lines = CorrespondenceSet(RaySet.from_plucker(sim.corr.view1.plucker),
                              RaySet.from_plucker(sim.corr.view2.plucker), sim.truth)
    a, b = (estimate(c, robust=None, refine=True) for c in (sim.corr, lines))
    assert a.model == b.model == CENTRAL and a.determined == b.determined
    std = a.robust["refine"]["precision"]["rotation_std_deg"]
    assert rotation_deg(a.pose.R_2_1, b.pose.R_2_1) < std


def test_rays_far_from_any_centre_keep_their_class():
    """An elliptic congruence's rays, 0.6 from any point: the linear estimates would have
    preferred the centres (0.57 deg against 4.7 for the 17-point pose); refined, the rays
    as given fit at 0.04 deg and the test rejects them by far."""
    corr = io.read_correspondences(str(ROOT / "sample_data" / "elliptic_congruence.csv"))
    result = estimate(corr)
    assert result.model == {"view1": "non_central", "view2": "non_central"}
    evidence = result.selection["centres"]
    test = evidence["nested_test"]
    assert not test["pass"] and test["F"] > 100 * test["critical"]
    assert evidence["rms_angle_deg_as_given"] < 0.2 * evidence["rms_angle_deg_through_centres"]


def test_wrong_matches_among_the_rows_refuse_the_test():
    """Without a robust stage the rows hold the wrong matches, which inflate both sums alike
    and would pass any test: more than a tenth beyond 3 robust sigmas refuses it."""
    sim = simulate.simulate("non_central", n=300, seed=1, noise_deg=0.1, outliers=0.3)
    result = estimate(sim.corr, robust=False, refine=False)
    assert result.model == {"view1": "non_central", "view2": "non_central"}
    evidence = result.selection["centres"]
    assert not evidence["rows_clean"] and not evidence["nested_test"]["pass"]
    assert evidence["rows_trimmed"] > 0.1 * len(sim.corr)


def _canonical_t(result):
    """The pose's t in the canonical frames of its central views: the unit baseline."""
    return essential.canonical_pose(result.pose.R_2_1, result.pose.t_2_1, result.linear.fit1,
                                    result.linear.fit2)[1]


@pytest.mark.parametrize("k", [1e-3, 1e3])
def test_units_change_no_part_of_the_central_answer(k):
    """Metres to millimetres (and back): the scatter scales with the rays, the verdict and
    the rotation stay, and the unit baseline between the centres stays."""
    sim, _, _ = scattered(0, 1e-3)
    scaled = CorrespondenceSet(RaySet.from_origins(sim.corr.view1.origins * k,
                                                   sim.corr.view1.directions),
                               RaySet.from_origins(sim.corr.view2.origins * k,
                                                   sim.corr.view2.directions))
    base, moved = (estimate(c, robust=None, refine=True) for c in (sim.corr, scaled))
    assert moved.model == base.model == CENTRAL and moved.determined == base.determined
    np.testing.assert_allclose(moved.pose.R_2_1, base.pose.R_2_1, atol=1e-8)
    np.testing.assert_allclose(_canonical_t(moved), _canonical_t(base), atol=1e-7)


@settings(max_examples=3, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_a_rigid_change_of_view_2_moves_the_central_answer_with_it(seed):
    rng = np.random.default_rng(seed)
    sim, _, _ = scattered(seed % 50, 1e-3)
    Rb = Rotation.random(random_state=rng).as_matrix()
    tb = rng.normal(size=3) * 5
    moved = CorrespondenceSet(sim.corr.view1, sim.corr.view2.transformed(Rb, tb))
    base, new = (estimate(c, robust=None, refine=True) for c in (sim.corr, moved))
    assert new.model == base.model == CENTRAL and new.determined == base.determined
    # X_2' = Rb X_2 + tb: R' = Rb R, and the baseline turns with view 2's canonical frame.
    np.testing.assert_allclose(new.pose.R_2_1, Rb @ base.pose.R_2_1, atol=1e-8)
    Rc = new.linear.fit2.R_c_v @ Rb @ base.linear.fit2.R_c_v.T
    np.testing.assert_allclose(_canonical_t(new), Rc @ _canonical_t(base), atol=1e-7)
