"""classes.fit_class and classes.classify: the paper's camera hierarchy (section 3, Table 1)
recovered from ray sets in random frames, noise-free and noisy; covariance; bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gencam_cli import classes, plucker, simulate
from gencam_cli.errors import DegenerateError, InputError
from gencam_cli.estimate import estimate
from gencam_cli.rays import RaySet

#: simulate's class -> (classify's class, linear_complex flag)
EXPECTED = {name: (name, False) for name in classes.ALL_CLASSES}
EXPECTED["linear_complex"] = ("non_central", True)
EXPECTED["elliptic_congruence"] = ("non_central", True)

#: The fewest rays that determine each class (fewer are fitted exactly by a more constrained
#: class, or leave it untested). central_plus_1d, non_central_1d and non_central need rays
#: from enough of the simulated sub-cameras (rays of two pinholes of a rig are axial).
MINIMAL = {"single_ray": 2, "central_1d": 2, "central": 3, "central_infinite": 3,
           "non_central_1d": 6, "central_plus_1d": 10, "axial": 5, "axial_infinite": 3,
           "x_slit": 5, "x_slit_infinite": 4, "linear_complex": 6, "elliptic_congruence": 6,
           "non_central": 12}


# -- comparing primitives ----------------------------------------------------------------------

def _parallel(u, v, atol):
    """u and v (any dimension) are parallel or antiparallel."""
    u, v = _unit(u), _unit(v)
    return np.linalg.norm(u - (u @ v) * v) < atol


def _same_line(l1, l2, atol):
    p1, u1 = np.asarray(l1["point"]), _unit(l1["direction"])
    p2 = np.asarray(l2["point"])
    return _parallel(u1, l2["direction"], atol) and np.linalg.norm(np.cross(p2 - p1, u1)) < atol


def _same_plane(p1, p2, atol):
    n1 = _unit(p1["normal"])
    return (_parallel(n1, p2["normal"], atol)
            and abs(n1 @ (np.asarray(p2["point"]) - p1["point"])) < atol)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def assert_same_primitives(got: dict, truth: dict, atol: float):
    """Every primitive of ``got`` (classify's) equals the simulated truth's, as geometry."""
    for key, value in got.items():
        if key == "center":
            np.testing.assert_allclose(value, truth["center"], atol=atol)
        elif key in ("direction", "plane_normal"):
            assert _parallel(value, truth[key], atol), (key, value, truth[key])
        elif key in ("axis", "ray"):
            assert _same_line(value, truth[key], atol), (key, value, truth[key])
        elif key == "plane":
            assert _same_plane(value, truth["plane"], atol), (value, truth["plane"])
        elif key == "slits":
            finite_got = [s for s in value if "point" in s]
            finite_true = [s for s in truth["slits"] if "point" in s]
            assert len(finite_got) == len(finite_true)
            for s in finite_got:
                assert any(_same_line(s, t, atol) for t in finite_true), (s, finite_true)
            for s, t in zip([s for s in value if "plane_normal" in s],
                            [t for t in truth["slits"] if "plane_normal" in t]):
                assert _parallel(s["plane_normal"], t["plane_normal"], atol)
        elif key == "complex":
            C_true = truth["complex"] if "complex" in truth else None
            if C_true is not None:
                assert _parallel(value, C_true, atol)
            else:   # elliptic congruence: a complex of the pencil of two
                C1, C2 = truth["complexes"]
                A = np.column_stack([C1, C2])
                resid = value - A @ np.linalg.lstsq(A, value, rcond=None)[0]
                assert np.linalg.norm(resid) < atol * np.linalg.norm(value)
        else:
            raise AssertionError(f"unexpected primitive {key}")


def _check(rays, cam, name, atol=1e-9, tol=None):
    result = classes.classify(rays, tol=tol)
    assert (result.name, result.linear_complex) == EXPECTED[name], result.residuals
    assert (result.fit is None) == (result.name in classes.DEGENERATE_CLASSES)
    assert_same_primitives(result.primitives, cam.primitives, atol)
    return result


# -- noise-free --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", simulate.CLASSES)
@pytest.mark.parametrize("seed", range(3))
def test_every_class_and_its_primitive_noise_free(name, seed):
    rays, cam = simulate.simulate_rays(name, 300, seed=seed)
    result = _check(rays, cam, name)
    assert result.tol_default
    # The decision's evidence: the null-space dimension that Table 1 gives each class.
    null = {"single_ray": 5, "central_1d": 4, "central": 3, "central_infinite": 3,
            "non_central_1d": 3, "central_plus_1d": 2, "x_slit": 2, "x_slit_infinite": 2,
            "axial": 1, "axial_infinite": 1, "linear_complex": 1, "elliptic_congruence": 2,
            "non_central": 0}[name]
    assert result.null_dim == null, result.singular_values


@pytest.mark.parametrize("name", simulate.CLASSES)
def test_the_fewest_rays_that_determine_each_class(name):
    for seed in range(4):
        rays, cam = simulate.simulate_rays(name, MINIMAL[name], seed=seed)
        _check(rays, cam, name)


def test_pencil_types_are_reported():
    for name, kind in (("x_slit", "hyperbolic"), ("x_slit_infinite", "hyperbolic"),
                       ("central_plus_1d", "pencil_of_lines"), ("elliptic_congruence",
                                                                "elliptic")):
        rays, _ = simulate.simulate_rays(name, 200, seed=4)
        out = classes.classify(rays).to_json()
        assert out["pencil"]["type"] == kind


def test_parabolic_congruence_is_axial_about_its_double_line():
    """Rays meeting a line l and lying in a linear complex C that contains l: the pencil
    (l, C) touches the quadric only at l (a double root)."""
    rng = np.random.default_rng(0)
    R = Rotation.random(random_state=rng).as_matrix()
    c_a, c_b = np.array([1.0, 0, 1]), np.array([1.0, 0, 0])   # c_b . e_z = 0: Z is in C
    o = np.column_stack([np.zeros(200), np.zeros(200), rng.uniform(-3, 3, 200)])
    w = c_b + np.cross(o, c_a)                 # rays through o in C are orthogonal to w
    d = rng.normal(size=(200, 3))
    d -= (np.einsum("ij,ij->i", d, w) / np.einsum("ij,ij->i", w, w))[:, None] * w
    o = o + rng.uniform(-2, 2, (200, 1)) * d
    result = classes.classify(RaySet.from_origins(o @ R.T + 1.0, d @ R.T))
    assert result.name == "axial" and result.null_dim == 2 and result.pencil == "parabolic"
    assert _same_line(result.primitives["axis"], {"point": np.ones(3), "direction": R[:, 2]},
                      1e-9)
    assert "parabolic" in result.to_json()["pencil"]["note"]


def test_central_plus_1d_with_its_point_at_infinity():
    """Parallel rays (a telecentric camera) plus rays in a plane along them."""
    rng = np.random.default_rng(1)
    R = Rotation.random(random_state=rng).as_matrix()
    m = 60
    d_in_plane = np.column_stack([rng.normal(size=m), np.zeros(m), rng.normal(size=m)])
    o = np.vstack([rng.normal(size=(m, 3)),
                   np.column_stack([rng.normal(size=m), np.zeros(m), rng.normal(size=m)])])
    d = np.vstack([np.tile([0, 0, 1.0], (m, 1)), d_in_plane])
    result = classes.classify(RaySet.from_origins(o @ R.T + 3, d @ R.T))
    assert result.name == "central_plus_1d" and result.pencil == "pencil_of_lines"
    assert _parallel(result.primitives["direction"], R[:, 2], 1e-9)
    assert _same_plane(result.primitives["plane"], {"point": [3, 3, 3], "normal": R[:, 1]},
                       1e-9)


def test_fit_matches_its_canonical_subspace():
    """The chosen ClassFit's canonical frame puts the rays in its subspace (section 4)."""
    for name in classes.MODEL_CLASSES + ("linear_complex",):
        rays, _ = simulate.simulate_rays(name, 200, seed=2)
        fit = classes.classify(rays).fit
        Lc = plucker.normalize(fit.canonical_lines(rays.plucker))
        Lc /= np.linalg.norm(Lc, axis=1, keepdims=True)
        assert np.abs(Lc[:, list(fit.coords)] @ fit.basis.T - Lc).max() < 1e-9, name
        assert fit.residuals["rms"] < 1e-9 and set(fit.residuals) >= {"rms", "max", "units"}


def test_large_n_uses_a_subsample_but_decides_on_all_rays(monkeypatch):
    monkeypatch.setattr(classes.candidates, "FIT_SAMPLE", 500)
    rays, cam = simulate.simulate_rays("x_slit", 3000, seed=5)
    result = _check(rays, cam, "x_slit")
    assert "n_rays" not in result.residuals["x_slit"]     # decided on all rays
    assert result.residuals["single_ray"].get("n_rays") == 500
    full = classes.classify(rays, full_residuals=True)
    assert all("n_rays" not in r for r in full.residuals.values())


# -- noise -------------------------------------------------------------------------------------

NOISY = ["central", "central_infinite", "axial", "axial_infinite", "x_slit", "x_slit_infinite",
         "central_1d", "non_central_1d", "central_plus_1d", "linear_complex"]


@pytest.mark.parametrize("name", NOISY)
def test_noisy_rays_are_classified_when_tol_is_above_the_noise(name):
    sigma = 1e-4   # file units ("metres"; scenes are 2 to 15 deep)
    rays, cam = simulate.simulate_rays(name, 400, seed=7, noise=sigma,
                                       noise_deg=np.degrees(sigma / 5))
    result = _check(rays, cam, name, atol=50 * sigma, tol=10 * sigma)
    assert not result.tol_default and result.tol == 10 * sigma
    # Below the noise, the class no longer fits: a more general one is chosen.
    strict = classes.classify(rays, tol=sigma / 100)
    assert (strict.name, strict.linear_complex) != (result.name, result.linear_complex)


@pytest.mark.parametrize("seed", range(4))
def test_noisy_stereo_pair_is_axial_not_a_collapsed_x_slit(seed):
    """Rays of two pinholes meet only the baseline; an x_slit fit can put its second slit
    through one centre and near the other, just within tol: it must not be taken."""
    sigma = 1e-4
    rays, cam = simulate.simulate_rays("axial", 1000, seed=seed, model="stereo", noise=sigma)
    _check(rays, cam, "axial", atol=100 * sigma, tol=5 * sigma)


@pytest.mark.parametrize("name", ["central", "axial", "x_slit"])
def test_primitive_error_falls_with_n(name):
    sigma = 1e-3

    def error(n, seed):
        rays, cam = simulate.simulate_rays(name, n, seed=seed, noise=sigma)
        got = classes.fit_class(rays, name).primitives
        truth = cam.primitives
        if name == "central":
            return np.linalg.norm(got["center"] - truth["center"])
        lines = [got["axis"]] if name == "axial" else got["slits"]
        true_lines = [truth["axis"]] if name == "axial" else truth["slits"]
        err = 0.0
        for line in lines:
            p = line["point"]
            err += min(np.linalg.norm(np.cross(p - t["point"], _unit(t["direction"])))
                       + 5 * np.linalg.norm(np.cross(_unit(line["direction"]),
                                                     _unit(t["direction"])))
                       for t in true_lines)
        return err

    small = np.median([error(100, s) for s in range(5)])
    large = np.median([error(4000, s) for s in range(5)])
    assert large < small / 3, (small, large)


def test_primitive_error_falls_with_n_past_the_subsample(monkeypatch):
    """Lines fitted on a subsample are polished on all rays."""
    monkeypatch.setattr(classes.candidates, "FIT_SAMPLE", 300)
    sigma = 1e-3

    def error(n, seed):
        rays, cam = simulate.simulate_rays("axial", n, seed=seed, noise=sigma)
        ax, true = classes.fit_class(rays, "axial").primitives["axis"], cam.primitives["axis"]
        return (np.linalg.norm(np.cross(ax["point"] - true["point"], _unit(true["direction"])))
                + 5 * np.linalg.norm(np.cross(ax["direction"], _unit(true["direction"]))))

    small = np.median([error(300, s) for s in range(5)])
    large = np.median([error(10000, s) for s in range(5)])
    assert large < small / 3, (small, large)


# -- covariance --------------------------------------------------------------------------------

@st.composite
def similarities(draw):
    q = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
    if np.linalg.norm(q) < 1e-3:
        q = np.array([0.0, 0.0, 0.0, 1.0])
    t = np.array(draw(st.lists(st.floats(-100, 100), min_size=3, max_size=3)))
    scale = 10 ** draw(st.floats(-3, 3))
    return Rotation.from_quat(q).as_matrix(), t, scale


def _moved(rays, R, t, scale):
    return RaySet.from_origins(scale * (rays.origins @ R.T + t), rays.directions @ R.T)


def _moved_primitives(prims, R, t, scale):
    out = {}
    for key, v in prims.items():
        if key == "center":
            out[key] = scale * (R @ v + t)
        elif key in ("direction", "plane_normal"):
            out[key] = R @ v
        elif key in ("axis", "ray"):
            out[key] = {"point": scale * (R @ v["point"] + t), "direction": R @ v["direction"]}
        elif key == "plane":
            out[key] = {"point": scale * (R @ v["point"] + t), "normal": R @ v["normal"]}
        elif key == "slits":
            out[key] = [{"plane_normal": R @ s["plane_normal"]} if "plane_normal" in s else
                        {"point": scale * (R @ s["point"] + t), "direction": R @ s["direction"]}
                        for s in v]
        elif key == "complex":
            C = plucker.transform(v, R, t)
            out[key] = np.concatenate([C[:3], scale * C[3:]])
    return out


def _slid(rays, rng):
    """The same rays with their origins slid along them, so that the extent (which for a
    pinhole's rays, all starting at the centre, is only the rounding) is a real length."""
    d = rays.directions / np.linalg.norm(rays.directions, axis=1, keepdims=True)
    return RaySet.from_origins(rays.origins + rng.uniform(-3, 3, (len(d), 1)) * d, d)


_COV_SETS = {name: _slid(simulate.simulate_rays(name, 80, seed=3)[0],
                         np.random.default_rng(3))
             for name in ["central", "central_infinite", "axial", "axial_infinite", "x_slit",
                          "x_slit_infinite", "central_1d", "non_central_1d",
                          "central_plus_1d", "single_ray", "linear_complex"]}


@pytest.mark.parametrize("name", sorted(_COV_SETS))
@settings(max_examples=10, deadline=None)
@given(sim=similarities())
def test_rigid_motions_and_units_move_the_primitive_and_keep_the_class(name, sim):
    R, t, scale = sim
    rays = _COV_SETS[name]
    before = classes.classify(rays)
    after = classes.classify(_moved(rays, R, t, scale))
    assert (after.name, after.linear_complex) == (before.name, before.linear_complex)
    assert after.extent == pytest.approx(scale * before.extent, rel=1e-9)
    expected = _moved_primitives(before.primitives, R, t, scale)
    size = scale * (1 + np.linalg.norm(t) + 10)
    assert_same_primitives(after.primitives, {**expected, "complexes": None}, 1e-8 * size
                           if name != "linear_complex" else 1e-7)


# -- fit_class ---------------------------------------------------------------------------------

def test_fit_class_on_a_subclass_fits_exactly():
    """Central rays are axial for any line through the centre: the forced fit has ~0
    residual and its axis passes through the centre."""
    rays, cam = simulate.simulate_rays("central", 200, seed=1)
    fit = classes.fit_class(rays, "axial")
    assert fit.name == "axial" and fit.residuals["rms"] < 1e-9
    ax = fit.primitives["axis"]
    assert np.linalg.norm(np.cross(cam.primitives["center"] - ax["point"],
                                   ax["direction"])) < 1e-8


def test_fit_class_reports_misfit_in_its_residuals():
    rays, _ = simulate.simulate_rays("non_central", 300, seed=1)
    fit = classes.fit_class(rays, "central")
    assert fit.residuals["rms"] > 1e-3 and fit.residuals["units"] == "file units"
    assert classes.fit_class(rays, "axial_infinite").residuals["units"] == "radians"


def test_fit_class_refuses_what_it_cannot_fit():
    rays, _ = simulate.simulate_rays("elliptic_congruence", 100, seed=1)
    with pytest.raises(DegenerateError, match="no two real lines") as info:
        classes.fit_class(rays, "x_slit")
    assert len(info.value.evidence["singular_values"]) == 6
    with pytest.raises(InputError, match="degenerate class"):
        classes.fit_class(rays, "central_1d")
    with pytest.raises(InputError, match="unknown class"):
        classes.fit_class(rays, "pinhole")


# -- small and bad input -----------------------------------------------------------------------

def test_one_ray_is_too_few():
    rays = RaySet.from_origins(np.zeros((1, 3)), [[0, 0, 1.0]])
    with pytest.raises(InputError, match="at least 2"):
        classes.classify(rays)


def test_identical_rays_are_a_single_ray_camera():
    rays = RaySet.from_origins(np.tile([1.0, 2.0, 3.0], (5, 1)), np.tile([0, 1.0, 1.0], (5, 1)))
    result = classes.classify(rays)
    assert result.name == "single_ray" and result.fit is None
    assert _same_line(result.primitives["ray"], {"point": [1, 2, 3], "direction": [0, 1, 1]},
                      1e-12)


def test_two_skew_rays_are_non_central():
    rays = RaySet.from_origins([[0, 0, 0], [1, 0, 0]], [[0, 0, 1.0], [0, 1, 0]])
    result = classes.classify(rays)
    assert result.name == "non_central" and "x_slit" in result.untested


def test_four_generic_rays_do_not_claim_x_slit():
    """Four generic lines always have two transversals: x_slit is untested, not chosen."""
    rng = np.random.default_rng(0)
    rays = RaySet.from_origins(rng.normal(size=(4, 3)), rng.normal(size=(4, 3)))
    result = classes.classify(rays)
    assert result.name == "non_central" and {"x_slit", "axial"} <= set(result.untested)
    assert result.residuals["x_slit"]["tested"] is False


@pytest.mark.parametrize("bad, message", [(np.nan, "non-finite"), (np.inf, "non-finite")])
def test_non_finite_rays_are_refused(bad, message):
    L = simulate.simulate_rays("central", 10, seed=0)[0].plucker.copy()
    L[7, 4] = bad
    with pytest.raises(InputError, match=f"ray 7: {message}"):
        classes.classify(RaySet(np.zeros((10, 3)), L[:, :3], L))


def test_zero_direction_is_refused():
    L = simulate.simulate_rays("central", 10, seed=0)[0].plucker.copy()
    L[3] = 0.0
    with pytest.raises(InputError, match="ray 3: zero direction"):
        classes.classify(RaySet(np.zeros((10, 3)), L[:, :3], L))


@pytest.mark.parametrize("tol", [-1.0, np.nan, np.inf])
def test_bad_tolerance_is_refused(tol):
    rays, _ = simulate.simulate_rays("central", 10, seed=0)
    with pytest.raises(InputError, match="tolerance"):
        classes.classify(rays, tol=tol)


def test_default_tolerance_is_relative_to_the_extent():
    rays, _ = simulate.simulate_rays("axial", 100, seed=0)
    result = classes.classify(rays)
    assert result.tol_default
    assert result.tol == pytest.approx(classes.default_tol(rays))
    assert 1e-9 * result.extent <= result.tol < 2e-9 * result.extent + 1e-13


def test_central_rays_with_origins_at_the_centre():
    """Every origin at the centre: no spatial extent; still central, centre exact."""
    rng = np.random.default_rng(3)
    c = np.array([1000.0, -2000.0, 500.0])
    rays = RaySet.from_origins(np.tile(c, (50, 1)), rng.normal(size=(50, 3)))
    result = classes.classify(rays)
    assert result.name == "central"
    np.testing.assert_allclose(result.primitives["center"], c, atol=1e-9)


def test_to_json_has_the_contract_keys():
    rays, _ = simulate.simulate_rays("x_slit_infinite", 100, seed=0)
    out = classes.classify(rays).to_json()
    assert out["class"] == "x_slit_infinite" and out["n_rays"] == 100
    assert {"slits", "canonical_frame", "residuals", "singular_values", "null_dim", "tol",
            "tol_default"} <= set(out)
    assert set(out["residuals"]) == set(classes.CANDIDATES) | {"linear_complex"}
    assert out["residuals"]["x_slit_infinite"]["parts"]["slit_at_infinity"]["units"] == "radians"


def test_parallel_coplanar_rays_are_central_1d_with_the_centre_at_infinity():
    rng = np.random.default_rng(8)
    R = Rotation.random(random_state=rng).as_matrix()
    o = np.column_stack([rng.normal(size=12), np.zeros(12), rng.normal(size=12)]) @ R.T + 5
    rays = RaySet.from_origins(o, np.tile(R[:, 2], (12, 1)))
    result = classes.classify(rays)
    assert result.name == "central_1d" and "center" not in result.primitives
    assert _parallel(result.primitives["direction"], R[:, 2], 1e-12)
    assert _same_plane(result.primitives["plane"], {"point": [5, 5, 5], "normal": R[:, 1]},
                       1e-12)


@pytest.mark.parametrize("name", ["axial", "x_slit", "non_central_1d", "x_slit_infinite"])
def test_far_from_the_origin_the_default_tol_stays_relative_to_the_extent(name):
    rays, cam = simulate.simulate_rays(name, 200, seed=0)
    moved = RaySet.from_origins(rays.origins + 1e6, rays.directions)
    result = classes.classify(moved)
    assert result.name == name
    assert result.extent == pytest.approx(classes.classify(rays).extent, rel=1e-6)
    assert result.tol < 1e-7     # 1e-9 x extent plus the rounding of 1e6 coordinates


# -- noisy rays at the tolerances estimate's noise ladder uses ----------------------------------

#: Sample-data noise (README): 1 mm and 0.057 deg (0.5 px), but none in position for the rays
#: of one centre (the line camera, the single ray).
LADDER_NOISE = {"x_slit_infinite": (1e-3, 0.057), "axial_infinite": (1e-3, 0.057),
                "non_central_1d": (1e-3, 0.057), "central_plus_1d": (1e-3, 0.057),
                "central_1d": (0.0, 0.057), "single_ray": (0.0, 0.057)}


@pytest.mark.parametrize("name", sorted(LADDER_NOISE))
@pytest.mark.parametrize("seed", range(3))
def test_noisy_rays_are_their_class_at_1e_2_of_their_extent(name, seed):
    """At the loosest tolerance of estimate's ladder (1e-2 x extent) 1 mm and 1e-3 rad of
    noise are well within it; angles (a slit at infinity, a plane's tilt) must count as
    lengths do, not be held to a tolerance that shrinks as the lever grows."""
    noise, noise_deg = LADDER_NOISE[name]
    rays, cam = simulate.simulate_rays(name, 300, seed=seed, noise=noise, noise_deg=noise_deg)
    extent = classes.classify(rays).extent
    result = classes.classify(rays, 1e-2 * extent)
    assert result.name == name, result.residuals
    # Lengths within 1e-2 of the extent, angles within 1e-2 rad.
    assert result.tol / result.lever == pytest.approx(1e-2)


@pytest.mark.parametrize("name", ["x_slit_infinite", "axial_infinite", "non_central_1d"])
def test_angle_residuals_do_not_grow_with_the_tolerance(name):
    """A fitted primitive does not depend on the tolerance, nor should its residual: up to
    1e-2 x extent the lever (angles x lever) is the extent."""
    noise, noise_deg = LADDER_NOISE[name]
    rays, _ = simulate.simulate_rays(name, 300, seed=11, noise=noise, noise_deg=noise_deg)
    extent = classes.classify(rays).extent
    rms = [classes.classify(rays, k * extent).residuals[name]["rms"] for k in (1e-3, 1e-2)]
    assert rms[1] == pytest.approx(rms[0], rel=1e-9)


def test_the_angle_tolerance_is_capped_where_rays_have_no_extent():
    """Rays through one point from origins at that point (extent ~ the noise): a tolerance
    near the extent must not make every angle negligible (they would be one ray)."""
    rng = np.random.default_rng(5)
    d = rng.normal(size=(200, 3))
    o = np.array([1.0, 2.0, 3.0]) + 1e-3 * rng.normal(size=(200, 3))
    result = classes.classify(RaySet.from_origins(o, d), tol=1e-2)
    assert result.name == "central"
    assert result.tol / result.lever <= 1e-2


# -- from classify JSON, and the degenerate rows' error -------------------------------------------

@pytest.mark.parametrize("name", ["central", "central_infinite", "axial", "axial_infinite",
                                  "x_slit", "x_slit_infinite", "linear_complex", "non_central"])
def test_class_fit_from_its_classify_json_is_the_same_subspace(name):
    rays, _ = simulate.simulate_rays(name, 200, seed=4)
    result = classes.classify(rays)
    fit = classes.ClassFit.from_json(result.to_json(), "rays.csv")
    assert fit.name == result.fit.name and fit.coords == result.fit.coords
    np.testing.assert_allclose(fit.R_c_v, result.fit.R_c_v, atol=1e-12)
    np.testing.assert_allclose(fit.t_c_v, result.fit.t_c_v, atol=1e-9)
    # The rays lie in the rebuilt subspace: zero in the canonical coordinates left out.
    L_c = fit.canonical_lines(rays.plucker)
    rest = [i for i in range(6) if i not in fit.coords]
    L_back = L_c[:, list(fit.coords)] @ fit.basis.T
    np.testing.assert_allclose(L_back[:, rest], L_c[:, rest], atol=1e-8)


@pytest.mark.parametrize("obj, message", [
    ({"class": "central_1d"}, "rays.json: class central_1d is a degenerate class"),
    ({"class": "pinhole"}, "rays.json: expected a classify result"),
    ({"class": "axial", "axis": {"point": [0, 0, 0]}}, "missing axis.direction"),
    ({"class": "central", "center": [0, "x", 0]}, "center is not numeric"),
    ({"class": "central", "center": [0, np.nan, 0]}, "must be a finite vector"),
])
def test_class_fit_from_json_names_the_file_and_what_is_wrong(obj, message):
    with pytest.raises(InputError, match=message):
        classes.ClassFit.from_json(obj, "rays.json")


def test_degenerate_error_carries_the_classification_evidence():
    rays, _ = simulate.simulate_rays("non_central_1d", 300, seed=2, noise=1e-3,
                                     noise_deg=0.057)
    c = classes.classify(rays, 1e-2 * classes.classify(rays).extent)
    err = classes.degenerate_error(c, 2, "pair.h5", rel_tol=1e-2)
    assert isinstance(err, DegenerateError)
    assert str(err).startswith("pair.h5: the rays of view 2 are of the degenerate class "
                               "non_central_1d (Table 1) within 0.01 of their extent")
    assert err.evidence["class"] == "non_central_1d" and err.evidence["view"] == 2
    assert err.evidence["null_dim"] == c.null_dim == 3
    assert err.evidence["tol_relative"] == pytest.approx(1e-2)
    assert err.evidence["singular_values"] == c.singular_values.tolist()
    plain = classes.degenerate_error(c, 1)
    assert str(plain).startswith("the rays of view 1") and "within" not in str(plain)


# -- what estimate makes of the noisy classes (it classifies again at 1e-4..1e-2) -------------

def _rotation_error_deg(R, R_true):
    return np.degrees(np.linalg.norm(Rotation.from_matrix(R @ R_true.T).as_rotvec()))


@pytest.mark.parametrize("seed", [31, 32])
def test_noisy_push_broom_is_estimated_as_x_slit_infinite(seed):
    """Once offered x_slit_infinite, estimate takes it (it was axial or non_central, wrong by
    140-180 deg while reporting the rotation determined)."""
    sim = simulate.simulate("x_slit_infinite", n=300, seed=seed, noise=1e-3, noise_deg=0.057)
    result = estimate(sim.corr)
    assert result.model == {"view1": "x_slit_infinite", "view2": "x_slit_infinite"}
    assert all(result.determined.values())
    assert _rotation_error_deg(result.pose.R_2_1, sim.truth.R_2_1) < 0.5


@pytest.mark.parametrize("name, noise, seed", [("non_central_1d", 1e-3, 40),
                                               ("non_central_1d", 1e-3, 41),
                                               ("central_1d", 0.0, 1),
                                               ("central_1d", 0.0, 5)])
def test_noisy_rays_of_a_degenerate_row_make_estimate_refuse(name, noise, seed):
    """Rays in one plane (within 1e-2 of their extent) give no pose: estimate says so rather
    than answer one (it answered wrongly by 90-170 deg, 'rotation determined')."""
    sim = simulate.simulate(name, n=300, seed=seed, noise=noise, noise_deg=0.057)
    with pytest.raises(DegenerateError, match=f"degenerate class {name} ") as info:
        estimate(sim.corr)
    assert info.value.evidence["class"] == name


# -- the package's layout ----------------------------------------------------------------------

def test_every_public_name_is_importable_from_the_package():
    """classes is a package (canonical, frame, primitives, candidates, classification): the
    names other modules, tests, bench/ and scripts/ use stay ``gencam_cli.classes.X``."""
    import gencam_cli.classes as pkg
    from gencam_cli.classes import (ALL_CLASSES, CANDIDATES, DEGENERATE_CLASSES,  # noqa: F401
                                    LINEAR_COMPLEX, MODEL_CLASSES, ClassFit, Classification,
                                    axial, axial_infinite, central, central_infinite,
                                    classify, default_tol, degenerate_error, extent,
                                    fit_class, linear_complex, non_central, x_slit,
                                    x_slit_infinite)
    assert all(hasattr(pkg, name) for name in pkg.__all__)
    assert callable(pkg.classify) and pkg.classify.__module__ == "gencam_cli.classes.classification"


def test_sine_is_exact_near_parallel():
    """The sine of rays against a line direction keeps its digits down to 1e-12 (the cross
    product below 1e-4, where sqrt(1 - cos^2) has lost them)."""
    from gencam_cli.classes.primitives import _sine
    u = np.array([0.0, 0.0, 1.0])
    angles = np.array([1e-12, 1e-8, 1e-5, 1e-3, 0.5, 1.5])
    a = np.column_stack([np.sin(angles), np.zeros(6), np.cos(angles)])
    np.testing.assert_allclose(_sine(a, u, a @ u), np.sin(angles), rtol=1e-9)


def test_a_zero_chart_step_gives_the_line_back():
    from gencam_cli.classes.primitives import _chart_step, _line_chart
    p, u = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.6, 0.8])
    q, v = _chart_step(p, u, *_line_chart(u), np.zeros(4))
    np.testing.assert_allclose(v, u, atol=1e-15)
    assert abs(q @ u) < 1e-15 and np.linalg.norm(np.cross(q - p, u)) < 1e-14


@pytest.mark.parametrize("name, n", [("non_central", 600), ("axial", 9000)])
def test_classifying_again_at_other_tolerances_reuses_the_line_fits(monkeypatch, name, n):
    """The line fits of a ray set are made once for every tolerance it is classified at
    (estimate's noise ladder), and the answers are those of a fresh classification (9000
    rays: the coarse subsample stage too)."""
    from gencam_cli.classes import primitives
    rays = simulate.simulate(name, n=n, noise_deg=0.05, seed=4).corr.view1
    calls = []
    real = primitives._refine_line
    monkeypatch.setattr(primitives, "_refine_line",
                        lambda r, p, u, **kw: calls.append(1) or real(r, p, u, **kw))
    e = classes.extent(rays)
    tols = (1e-4 * e, 1e-3 * e, 1e-2 * e)
    again = [classes.classify(rays, tol) for tol in tols]
    once = len(calls)
    assert once > 0
    classes.classify(rays, tols[0])
    assert len(calls) == once          # nothing refitted
    for tol, c in zip(tols, again):
        fresh = classes.classify(RaySet.from_origins(rays.origins.copy(),
                                                     rays.directions.copy()), tol)
        assert c.name == fresh.name
        # Same computations on copies: equal but for rounding (BLAS may take other paths
        # for other memory), never for a different fit.
        np.testing.assert_allclose(c.singular_values, fresh.singular_values, rtol=1e-12,
                                   atol=1e-15)
        _assert_close_tree(c.residuals, fresh.residuals)


def _assert_close_tree(a, b, rtol=1e-10):
    """Nested dicts/lists of the same keys and strings, their numbers within ``rtol``."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_close_tree(a[k], b[k], rtol)
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _assert_close_tree(x, y, rtol)
    elif isinstance(a, float):
        assert b == pytest.approx(a, rel=rtol, abs=1e-15)
    else:
        assert a == b


# -- the floor of line fits --------------------------------------------------------------------

def _line_rms(rays, line):
    """RMS distance (file units) of rays (RaySet) from a line {"point", "direction"}."""
    L = plucker.from_origins(np.asarray(line["point"], float)[None],
                             _unit(line["direction"])[None])
    return float(np.sqrt(np.mean(plucker.distance(rays.plucker, L) ** 2)))


@pytest.mark.parametrize("name, model, noise", [
    ("non_central", "rig", 0.0), ("non_central", "ellipsoid_mirror", 0.0),
    ("axial", None, 1e-3), ("x_slit", None, 1e-3), ("axial_infinite", None, 1e-3),
    ("central_infinite", None, 0.0), ("linear_complex", None, 1e-3)])
def test_no_line_comes_closer_to_the_rays_than_the_floor(name, model, noise):
    """The floor of the line fits is a lower bound on every line's RMS distance to the rays:
    below the least-squares axis (fitted in full), below random lines and lines through two
    of the rays."""
    from gencam_cli.classes.frame import _frame
    from gencam_cli.classes.primitives import _line_floor
    rays, _ = simulate.simulate_rays(name, 400, seed=3, model=model, noise=noise)
    fr = _frame(rays)
    floor = _line_floor(fr.M, fr.n) * fr.s
    axial = classes.fit_class(rays, "axial") if name != "central_infinite" else None
    if axial is not None:
        assert floor <= axial.residuals["rms"] * (1 + 1e-9)
    rng = np.random.default_rng(0)
    for _ in range(50):
        i, j = rng.choice(len(rays), 2, replace=False)
        p = rays.origins[i] + rng.normal() * rays.directions[i]
        q = rays.origins[j] + rng.normal() * rays.directions[j]
        assert floor <= _line_rms(rays, {"point": p, "direction": q - p}) * (1 + 1e-9)


@pytest.mark.parametrize("name", ["axial", "x_slit", "x_slit_infinite", "central"])
def test_the_floor_is_zero_for_rays_that_touch_a_line(name):
    """Noise-free rays of a class with a line (or, central, every line through the centre)
    have a floor of 0 despite the squared system's rounding: their fits are never cut short."""
    from gencam_cli.classes.frame import _frame
    from gencam_cli.classes.primitives import _line_floor
    rays, _ = simulate.simulate_rays(name, 500, seed=2)
    fr = _frame(rays)
    assert _line_floor(fr.M, fr.n) == 0.0


def test_a_fit_the_floor_rules_out_is_short_and_reports_its_own_residual(monkeypatch):
    """On rays that no line comes near (a 4-pinhole rig), the line fits stop after a few
    passes: the class is the same as with full fits, and each line class's reported residual
    is the true RMS distance of the rays to the primitive it reports, above the floor."""
    from gencam_cli.classes import primitives
    from gencam_cli.classes.frame import _frame
    rays, _ = simulate.simulate_rays("non_central", 800, seed=5, model="rig")
    fr = _frame(rays)
    floor = primitives._line_floor(fr.M, fr.n) * fr.s
    passes = []
    real = primitives._refine_line
    monkeypatch.setattr(primitives, "_refine_line", lambda r, p, u, max_passes=400: (
        passes.append(max_passes) or real(r, p, u, max_passes=max_passes)))
    short = classes.classify(rays, seed=1)
    assert passes and set(passes) == {primitives._FLOOR_PASSES}
    for key in ("axial", "x_slit_infinite"):
        fit = short.fits[key]
        res = fit.residuals["parts"]["slit"] if key == "x_slit_infinite" else fit.residuals
        line = (fit.primitives["axis"] if key == "axial" else fit.primitives["slits"][0])
        assert _line_rms(rays, line) == pytest.approx(res["rms"], rel=1e-9)
        assert res["rms"] >= floor
    for i, slit in enumerate(short.fits["x_slit"].primitives["slits"]):
        got = short.fits["x_slit"].residuals["parts"][f"slit{i + 1}"]["rms"]
        assert _line_rms(rays, slit) == pytest.approx(got, rel=1e-9) and got >= floor
    monkeypatch.setattr(primitives, "_FLOOR_MARGIN", np.inf)   # no floor: full fits
    passes.clear()
    full = classes.classify(rays, seed=1)
    assert set(passes) == {400}
    assert (full.name, full.linear_complex) == (short.name, short.linear_complex)
    np.testing.assert_allclose(full.singular_values, short.singular_values, rtol=1e-12)


def test_short_fits_are_kept_apart_from_full_ones():
    """Rays classified first where the floor rules lines out (the default tolerance) and then
    where it does not (a tolerance above the noise) get the answer of a fresh classification
    at that tolerance: the short fits are not reused for it."""
    rays, _ = simulate.simulate_rays("axial", 600, seed=6, noise=1e-3)
    tol = 5e-3
    classes.classify(rays)
    again = classes.classify(rays, tol)
    fresh = classes.classify(RaySet.from_origins(rays.origins.copy(),
                                                 rays.directions.copy()), tol)
    assert again.name == fresh.name == "axial"
    _assert_close_tree(again.residuals, fresh.residuals)


def test_a_ray_set_is_normalised_once_and_its_closed_forms_fitted_once(monkeypatch):
    """The frame (one pass over the rays), the singular values and the candidates that do
    not depend on the tolerance (all but the line fits) are made once per ray set, however
    many tolerances it is classified at; a copy of the rays gets its own."""
    from gencam_cli.classes import candidates, frame
    rays, _ = simulate.simulate_rays("non_central", 700, seed=8, model="rig", noise=1e-3)
    made = []
    real = frame._new_frame
    monkeypatch.setattr(frame, "_new_frame", lambda r: made.append(r) or real(r))
    e = classes.extent(rays)
    answers = [classes.classify(rays, k * e) for k in (1e-4, 1e-3, 1e-2)]
    assert len(made) == 1
    fr = frame._frame(rays)
    ctx, sample = candidates._context(fr, 0, rays=rays)
    ctx2, _ = candidates._context(fr, 0, 1e-2, 1.0, rays=rays)
    for name in ("central_plus_1d", "central_1d", "single_ray", "linear_complex"):
        assert candidates._FITTERS[name](fr, sample, ctx) is candidates._FITTERS[name](
            fr, sample, ctx2)
    np.testing.assert_array_equal(ctx.fits["singular_values"], answers[0].singular_values)
    copy = RaySet.from_origins(rays.origins.copy(), rays.directions.copy())
    fresh = classes.classify(copy, 1e-3 * e)
    assert len(made) == 2
    _assert_close_tree(answers[1].residuals, fresh.residuals)


def test_what_a_caller_does_with_a_classification_does_not_reach_the_next():
    """The memoized candidates serve every classification of a ray set: the primitives,
    fits and singular values handed out are copies."""
    rays, _ = simulate.simulate_rays("central", 300, seed=9, noise=1e-3)
    tol = 1e-2
    first = classes.classify(rays, tol)
    assert first.name == "central"
    center = first.fit.primitives["center"].copy()
    first.fit.primitives["center"][:] = 99.0
    first.primitives["center"][:] = 98.0
    first.singular_values[:] = -1.0
    first.fits["central_1d"]["primitives"]["center"][:] = 97.0
    again = classes.classify(rays, tol)
    np.testing.assert_array_equal(again.fit.primitives["center"], center)
    np.testing.assert_array_equal(again.primitives["center"], center)
    assert (again.singular_values >= 0).all()
    assert not np.any(again.fits["central_1d"]["primitives"]["center"] == 97.0)


def test_the_candidates_canonical_frames_are_built_when_asked_for(monkeypatch):
    """classify builds the chosen class's canonical frame only; every other candidate's is
    built on first access to ``fits``, once, and equals the one built from its primitive;
    the mapping pickles as a plain dict."""
    import pickle

    from gencam_cli.classes import canonical, candidates, classification
    rays, _ = simulate.simulate_rays("non_central", 400, seed=3, model="rig", noise=1e-3)
    built = []
    real = canonical.from_primitive
    monkeypatch.setattr(candidates, "from_primitive",
                        lambda name, get: built.append(name) or real(name, get))
    result = classes.classify(rays, 1e-3 * classes.extent(rays))
    assert built == [result.name]
    axial = result.fits["axial"]
    assert built == [result.name, "axial"]
    assert result.fits["axial"] is axial and built == [result.name, "axial"]
    assert list(result.fits) == list(result.residuals) and len(result.fits) > 5
    direct = real("axial", lambda *keys: np.asarray(axial.primitives["axis"][keys[1]], float))
    np.testing.assert_allclose(axial.R_c_v, direct.R_c_v, rtol=0, atol=1e-15)
    assert axial.residuals["rms"] == result.residuals["axial"]["rms"]
    plain = pickle.loads(pickle.dumps(result.fits))
    assert type(plain) is dict and set(plain) == set(result.fits)
    assert isinstance(result.fits, classification._LazyFits)


def test_classifying_again_reuses_the_line_candidates_and_their_passes_over_all_rays(
        monkeypatch):
    """At every tolerance a ray set is classified at again, the line candidates (axial,
    x_slit, x_slit_infinite) of the same line fits, their residual sums over all rays and
    the chosen class's polished lines are reused, not made again; the answers are those of
    a fresh classification of a copy of the rays."""
    from gencam_cli.classes import candidates, classification
    rays = simulate.simulate("axial", n=classes.FIT_SAMPLE + 4000, noise_deg=0.01,
                             seed=5).corr.view1
    made, passes, polished = [], [], []
    real = candidates._axial_candidate
    monkeypatch.setattr(candidates, "_axial_candidate",
                        lambda fr, lines: made.append(1) or real(fr, lines))
    real_acc = classification._accumulate
    monkeypatch.setattr(classification, "_accumulate", lambda c, chunks, acc=None: (
        passes.append(c.name), real_acc(c, chunks, acc))[1])
    real_polish = classification._polish_lines
    monkeypatch.setattr(classification, "_polish_lines",
                        lambda fr, lines: polished.append(1) or real_polish(fr, lines))
    e = classes.extent(rays)
    tols = (1e-4 * e, 1e-3 * e, 1e-2 * e)
    first = [classes.classify(rays, tol) for tol in tols]
    assert first[-1].name == "axial" and "n_rays" not in first[-1].residuals["axial"]
    counts = len(made), len(passes), len(polished)
    assert counts[0] >= 1 and "axial" in passes and counts[2] >= 1
    again = [classes.classify(rays, tol) for tol in tols]
    assert (len(made), len(passes), len(polished)) == counts
    copy = RaySet.from_origins(rays.origins.copy(), rays.directions.copy())
    for tol, a, b in zip(tols, first, again):
        fresh = classes.classify(copy, tol)
        assert a.name == b.name == fresh.name
        _assert_close_tree(a.to_json(), b.to_json(), rtol=0)
        _assert_close_tree(b.to_json(), fresh.to_json())


def test_the_line_rows_are_the_signed_distances_and_their_jacobian_in_the_chart():
    """_line_rows: the residuals are _line_signed's, and the Jacobian is the central finite
    difference of them along the chart of _chart_step (step 1e-6: error ~1e-10)."""
    from gencam_cli.classes.frame import _Rays
    from gencam_cli.classes.primitives import _chart_step, _line_chart, _line_rows, _line_signed
    rng = np.random.default_rng(12)
    a = rng.normal(size=(50, 3))
    a /= np.linalg.norm(a, axis=1)[:, None]
    b = np.cross(rng.normal(size=(50, 3)), a)
    rays = _Rays(a, b)
    u = _unit([0.2, -0.5, 0.8])
    p = np.cross(u, [0.3, 1.0, -0.4])
    e1, e2 = _line_chart(u)
    ok, res, J = _line_rows(a, b, p, u, e1, e2)
    assert ok.all()
    np.testing.assert_allclose(res, _line_signed(rays, p, u), rtol=1e-12, atol=1e-14)
    h = 1e-6
    for k in range(4):
        dx = np.zeros(4)
        dx[k] = h
        plus, minus = _chart_step(p, u, e1, e2, dx), _chart_step(p, u, e1, e2, -dx)
        fd = (_line_signed(rays, *plus) - _line_signed(rays, *minus)) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=0, atol=1e-7 * (1 + np.abs(fd).max()))


def test_a_line_fit_makes_each_lines_chart_once(monkeypatch):
    """_refine_line retracts each step in the chart its line was evaluated in, made once per
    line (not again for the step); the fit reaches a line within the noise of the axis."""
    from gencam_cli.classes import frame, primitives
    rays = simulate.simulate("axial", n=300, noise_deg=0.05, seed=6).corr.view1
    fr = frame._frame(rays)
    charts, rows = [], []
    real_chart, real_rows = primitives._line_chart, primitives._line_rows
    monkeypatch.setattr(primitives, "_line_chart", lambda u: charts.append(1) or real_chart(u))
    monkeypatch.setattr(primitives, "_line_rows",
                        lambda *args: rows.append(1) or real_rows(*args))
    sample = fr.rays()
    p0, u0 = primitives._as_line(plucker.OMEGA @ frame._eigh(fr.M)[1][:, 0])
    p, u = primitives._refine_line(sample, p0 + 0.01, _unit(u0 + 0.01))
    assert len(rows) > 2 and len(charts) == len(rows)
    rms = np.sqrt(np.mean(primitives._line_signed(sample, p, u) ** 2)) * fr.s
    assert rms < 0.05 * fr.s
