"""The scene generator: exact geometry noise-free, the physics of each model, seeded
determinism, the noise and outliers asked for, and the `gencam simulate` command."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings, strategies as st

from gencam_cli import io, plucker
from gencam_cli import simulate as S
from gencam_cli.cli import main
from gencam_cli.errors import InputError

ALL_MODELS = [(c, m) for c in S.CLASSES for m in S.MODELS[c]]
MIXED = [("central", "axial"), ("axial", "central"), ("central", "non_central"),
         ("x_slit", "central"), ("axial", "x_slit_infinite"), ("central_infinite", "axial"),
         ("non_central", "linear_complex"), ("central_1d", "central"),
         ("single_ray", "central_1d"), ("central_plus_1d", "non_central_1d")]

#: Dimension of the span of each class's Plücker vectors (Table 1 as subspaces of line space).
SPAN = {"central": 3, "central_infinite": 3, "axial": 5, "axial_infinite": 5, "x_slit": 4,
        "x_slit_infinite": 4, "non_central": 6, "single_ray": 1, "central_1d": 2,
        "non_central_1d": 3, "central_plus_1d": 4, "linear_complex": 5,
        "elliptic_congruence": 4}

TOL = 1e-12


def E_n(pose):
    """The 6x6 matrix of eq. 5 for ``X_2 = R X_1 + t``."""
    R, t = pose.R_2_1, pose.t_2_1
    return np.block([[-plucker.skew(t) @ R, R], [R, np.zeros((3, 3))]])


def eq5(sim):
    L1 = plucker.normalize(sim.corr.view1.plucker)
    L2 = plucker.normalize(sim.corr.view2.plucker)
    return np.einsum("ni,ij,nj->n", L2, E_n(sim.truth), L1)


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def point_line_distance(points, rays):
    d = unit(rays.directions)
    return np.linalg.norm(np.cross(points - rays.origins, d), axis=-1)


def touch(rays, prims, union=False):
    """The worst distance (or sine, at infinity) between the rays and each primitive."""
    d = unit(rays.directions)
    L = plucker.normalize(rays.plucker)
    out = {}

    def line_dist(p, u):
        return plucker.distance(L, np.broadcast_to(plucker.from_origins(p, u), L.shape)).max()

    if "centers" in prims and rays.camera is not None:
        out["rig_centers"] = point_line_distance(prims["centers"][rays.camera], rays).max()
    if "center" in prims:
        out["center"] = point_line_distance(prims["center"], rays)
    if "direction" in prims:
        out["direction"] = np.linalg.norm(np.cross(d, prims["direction"]), axis=1).max()
    if "axis" in prims:
        out["axis"] = line_dist(prims["axis"]["point"], prims["axis"]["direction"])
    if "plane_normal" in prims:
        out["plane_normal"] = np.abs(d @ prims["plane_normal"]).max()
    for k, slit in enumerate(prims.get("slits", [])):
        out[f"slit{k}"] = (np.abs(d @ slit["plane_normal"]).max() if "plane_normal" in slit
                           else line_dist(slit["point"], slit["direction"]))
    for k, C in enumerate(np.atleast_2d(prims.get("complex", prims.get("complexes",
                                                                         np.zeros((0, 6)))))):
        out[f"complex{k}"] = np.abs(plucker.reciprocal(L, C / np.linalg.norm(C))).max()
    if "plane" in prims:
        n, p = prims["plane"]["normal"], prims["plane"]["point"]
        out["plane"] = np.maximum(np.abs(d @ n), np.abs((rays.origins - p) @ n))
    if union:
        # central_plus_1d: each ray passes through the centre or lies in the plane.
        out["center_or_plane"] = np.minimum(out.pop("center"), out.pop("plane"))
    for key in ("center", "plane", "center_or_plane"):
        if key in out:
            out[key] = out[key].max()
    if "ray" in prims:
        out["ray"] = max(line_dist(prims["ray"]["point"], prims["ray"]["direction"]),
                         np.linalg.norm(np.cross(d, prims["ray"]["direction"]), axis=1).max())
    for k, line in enumerate(prims["lines"]):
        out[f"line{k}"] = np.abs(plucker.reciprocal(L, line / np.linalg.norm(line))).max()
    for k, P in enumerate(prims["points"]):
        if P[3] == 0:
            out[f"point{k}"] = np.linalg.norm(np.cross(d, unit(P[:3])), axis=1).max()
        else:
            out[f"point{k}"] = point_line_distance(P[:3] / P[3], rays).max()
    return out


# --- geometry ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name,model", ALL_MODELS)
def test_every_correspondence_satisfies_eq5_and_touches_the_primitives(name, model):
    sim = S.simulate(name, n=200, seed=11, model1=model)
    assert len(sim.corr) == 200
    assert np.abs(eq5(sim)).max() < TOL
    for cam, rays in ((sim.camera1, sim.corr.view1), (sim.camera2, sim.corr.view2)):
        assert cam.name == name and cam.model == model
        dists = touch(rays, cam.primitives, cam.name == "central_plus_1d")
        if name != "non_central":
            assert dists    # every other class has a primitive (Table 1)
        for key, value in dists.items():
            assert value < TOL, (key, value)


@pytest.mark.parametrize("name,model", ALL_MODELS)
def test_rays_span_the_subspace_of_their_class(name, model):
    """The rays are exactly as special as their class: the span of their Plücker vectors has
    the class's dimension (a stereo rig is not central, a helical set is not axial, ...)."""
    rays, _ = S.simulate_rays(name, 300, seed=5, model=model)
    sv = np.linalg.svd(plucker.normalize(rays.plucker), compute_uv=False)
    sv = sv / sv[0]
    k = SPAN[name]
    assert np.all(sv[k:] < 1e-12), sv
    assert sv[k - 1] > 1e-5, sv


@pytest.mark.parametrize("class1,class2", MIXED)
def test_mixed_pairs_satisfy_eq5(class1, class2):
    sim = S.simulate(class1, class2, n=150, seed=2)
    assert sim.camera1.name == class1 and sim.camera2.name == class2
    assert np.abs(eq5(sim)).max() < TOL
    for cam, rays in ((sim.camera1, sim.corr.view1), (sim.camera2, sim.corr.view2)):
        union = cam.name == "central_plus_1d"
        assert max(touch(rays, cam.primitives, union).values(), default=0.0) < TOL


@settings(max_examples=25, deadline=None)
@given(st.sampled_from(S.CLASSES), st.sampled_from(S.CLASSES), st.integers(0, 2 ** 32 - 1),
       st.sampled_from(S.MOTIONS), st.booleans())
def test_any_pair_any_seed_is_exact(class1, class2, seed, motion, canonical):
    sim = S.simulate(class1, class2, n=40, seed=seed, motion=motion, canonical=canonical)
    assert np.abs(eq5(sim)).max() < TOL
    # Each scene point lies on its ray in view 1 and, moved, on its ray in view 2.
    X1 = sim.points1
    X2 = X1 @ sim.truth.R_2_1.T + sim.truth.t_2_1
    scale = 1.0 + np.linalg.norm(X1, axis=1).max()
    assert point_line_distance(X1, sim.corr.view1).max() < TOL * scale
    assert point_line_distance(X2, sim.corr.view2).max() < TOL * scale
    if motion == "translation":
        np.testing.assert_allclose(sim.truth.R_2_1, np.eye(3), atol=1e-14)


def test_pose_is_a_rotation_with_a_sensible_baseline():
    sim = S.simulate("axial", n=50, seed=4)
    R = sim.truth.R_2_1
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    R_m, t_m = sim.motion
    angle = np.degrees(np.arccos((np.trace(R_m) - 1) / 2))
    assert 5.0 - 1e-9 <= angle <= 20.0 + 1e-9
    # The camera moves between the views: a baseline of 0.1 to 0.3 scene depth.
    center1 = sim.camera1.R_v_b @ sim.camera1._body.viewpoint() + sim.camera1.t_v_b
    center2_in_1 = sim.truth.inverse().R_2_1 @ (
        sim.camera2.R_v_b @ sim.camera2._body.viewpoint() + sim.camera2.t_v_b) \
        + sim.truth.inverse().t_2_1
    assert 0.1 * 5.0 - 1e-9 <= np.linalg.norm(center2_in_1 - center1) <= 0.3 * 5.0 + 1e-9


def test_canonical_frames_give_the_papers_ray_forms():
    """Section 4: in canonical frames the rays have the paper's special coordinates."""
    def lines(name, **kw):
        return plucker.normalize(S.simulate(name, n=100, seed=3, canonical=True, **kw)
                                 .corr.view1.plucker)

    assert np.abs(lines("central")[:, 3:]).max() < TOL                    # (a, 0)
    L = lines("central_infinite")                                         # (0 0 a3 b1 b2 0)
    assert np.abs(L[:, [0, 1, 5]]).max() < TOL
    assert np.abs(lines("axial")[:, 5]).max() < TOL                       # b3 = 0
    assert np.abs(lines("axial", model1="stereo")[:, 5]).max() < TOL
    assert np.abs(lines("axial_infinite")[:, 0]).max() < TOL              # a1 = 0
    L = lines("x_slit")
    slit2 = S.make_camera("x_slit", canonical=True).primitives["slits"][1]
    Y, (X, _, Z) = slit2["point"][1], slit2["direction"]
    W = Y * Z / X
    assert np.abs(L[:, 5]).max() < TOL
    assert np.abs(L[:, 3] - (W * L[:, 0] - Y * L[:, 2])).max() < TOL      # b1 = W a1 - Y a3
    L = lines("x_slit_infinite")
    n = S.make_camera("x_slit_infinite", canonical=True).primitives["slits"][1]["plane_normal"]
    theta = np.arctan2(n[2], n[1])
    assert np.abs(L[:, 1] + np.tan(theta) * L[:, 2]).max() < 1e-11       # a2 = -tan(T) a3
    assert np.abs(L[:, 5]).max() < TOL


# --- physics of the models --------------------------------------------------------------------

@pytest.mark.parametrize("name,model", [("axial", "sphere_mirror"),
                                        ("non_central", "ellipsoid_mirror")])
def test_mirror_rays_obey_the_reflection_law(name, model):
    """Forward tracing checks the inverse problem: the pinhole's ray to the mirror point,
    reflected about the surface normal there, is the ray that sees the scene point."""
    cam = S.make_camera(name, np.random.default_rng(1), model=model, canonical=True)
    X = cam.sample_points(500, np.random.default_rng(2))
    rays = cam.rays_through(X)
    M = rays.origins
    body = cam._body
    if model == "sphere_mirror":
        assert np.abs(np.linalg.norm(M - body.S, axis=1) - body.r).max() < TOL
    else:
        x_e = (M - body.S) @ body.R_b_e
        assert np.abs(np.sum((x_e / body.A) ** 2, axis=1) - 1).max() < TOL
    incoming = unit(M)                         # from the pinhole at the body origin
    normal = body.normal_at(M)
    reflected = incoming - 2 * np.sum(incoming * normal, axis=1)[:, None] * normal
    assert np.linalg.norm(np.cross(reflected, rays.directions), axis=1).max() < 1e-10
    assert np.all(np.sum(reflected * rays.directions, axis=1) > 0)
    assert point_line_distance(X, rays).max() < TOL * 20


def test_sphere_mirror_rays_meet_the_canonical_z_axis():
    rays = S.make_camera("axial", canonical=True).sample_rays(200, np.random.default_rng(0))
    assert np.abs(rays.plucker[:, 5]).max() < TOL


def test_pinhole_distortion_round_trips():
    cam = S.Pinhole(np.zeros(3))
    rng = np.random.default_rng(0)
    px = np.column_stack([rng.uniform(0, 640, 1000), rng.uniform(0, 480, 1000)])
    d = cam.rays_from_pixels(px)
    back, ok = cam.project(d * 3.0)
    assert ok.all()
    assert np.abs(back - px).max() < 1e-9
    # Distortion is real: the undistorted pinhole would put corners elsewhere.
    corner = np.array([[0.0, 0.0]])
    ideal = S.Pinhole(np.zeros(3), k1=0.0, k2=0.0).rays_from_pixels(corner)
    assert np.linalg.norm(np.cross(ideal, cam.rays_from_pixels(corner))) > 1e-2


def test_points_outside_the_view_are_refused():
    cam = S.make_camera("central", canonical=True)
    behind = np.array([[0.0, 0.0, -3.0], [0.0, 0.0, 3.0]])
    seen, _ = cam.visible(behind)
    assert seen.tolist() == [False, True]
    with pytest.raises(InputError, match="not seen"):
        cam.rays_through(behind)


# --- scenes, rigs, noise, outliers ------------------------------------------------------------

def test_planar_scene_points_are_coplanar():
    for name in ("central", "axial", "non_central"):
        sim = S.simulate(name, n=200, seed=7, scene="planar")
        X = sim.points1 - sim.points1.mean(axis=0)
        sv = np.linalg.svd(X, compute_uv=False)
        assert sv[2] < 1e-12 * sv[0]
        assert sv[1] > 1e-2 * sv[0]
        assert np.abs(eq5(sim)).max() < TOL


def test_planar_scene_refuses_cameras_that_see_a_plane_or_a_line():
    with pytest.raises(InputError, match="planar scene"):
        S.simulate("central_1d", "central", scene="planar")


@pytest.mark.parametrize("model", ["stereo", "rig"])
def test_rig_pairs_same_cross_any(model):
    name = "axial" if model == "stereo" else "non_central"
    same = S.simulate(name, n=200, seed=1, model1=model, rig_pairs="same").corr
    cross = S.simulate(name, n=200, seed=1, model1=model, rig_pairs="cross").corr
    anyp = S.simulate(name, n=200, seed=1, model1=model, rig_pairs="any").corr
    assert np.array_equal(same.view1.camera, same.view2.camera)
    assert np.all(cross.view1.camera != cross.view2.camera)
    assert (anyp.view1.camera == anyp.view2.camera).any()
    assert (anyp.view1.camera != anyp.view2.camera).any()
    # Locally central: each correspondence within one camera, whose centre both rays pass
    # through (in their own view frames).
    sim = S.simulate(name, n=100, seed=1, model1=model, rig_pairs="same")
    c1 = sim.camera1.primitives["centers"][sim.corr.view1.camera]
    assert point_line_distance(c1, sim.corr.view1).max() < TOL


def test_same_seed_is_bit_identical_and_seeds_differ():
    kw = dict(n=120, noise=1e-3, noise_deg=0.05, outliers=0.2, model1="ellipsoid_mirror")
    a = S.simulate("non_central", seed=9, **kw)
    b = S.simulate("non_central", seed=9, **kw)
    c = S.simulate("non_central", seed=10, **kw)
    for x, y in ((a.corr.view1.plucker, b.corr.view1.plucker),
                 (a.corr.view2.origins, b.corr.view2.origins),
                 (a.truth.R_2_1, b.truth.R_2_1), (a.truth.t_2_1, b.truth.t_2_1),
                 (a.points1, b.points1), (a.inlier, b.inlier)):
        assert np.array_equal(x, y)
    assert not np.array_equal(a.corr.view1.plucker, c.corr.view1.plucker)
    r1, _ = S.simulate_rays("x_slit", 50, seed=3)
    r2, _ = S.simulate_rays("x_slit", 50, seed=3)
    assert np.array_equal(r1.plucker, r2.plucker)


def test_noise_magnitudes_are_as_specified():
    n = 4000
    clean = S.simulate("non_central", n=n, seed=21)
    noisy = S.simulate("non_central", n=n, seed=21, noise=0.01)
    tilted = S.simulate("non_central", n=n, seed=21, noise_deg=0.1)
    # The noise-free geometry is drawn first, so the same seed gives the same clean rays.
    for view in ("view1", "view2"):
        L0 = getattr(clean.corr, view).plucker
        # Position: a 2-D Gaussian of std 0.01 per axis orthogonal to the ray: the line moves
        # by a Rayleigh distance with rms 0.01 * sqrt(2); the direction is untouched.
        moved = getattr(noisy.corr, view)
        dist = plucker.distance(L0, moved.plucker)
        assert np.sqrt(np.mean(dist ** 2)) == pytest.approx(0.01 * np.sqrt(2), rel=0.05)
        assert np.abs(unit(moved.directions) - unit(getattr(clean.corr, view).directions)).max() \
            < 1e-15
        # Direction: a tilt of std 0.1 deg per axis: rms angle 0.1 * sqrt(2) deg.
        d0 = unit(getattr(clean.corr, view).directions)
        d1 = unit(getattr(tilted.corr, view).directions)
        angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(d0, d1), axis=1),
                                      np.sum(d0 * d1, axis=1)))
        assert np.sqrt(np.mean(angle ** 2)) == pytest.approx(0.1 * np.sqrt(2), rel=0.05)
        assert np.array_equal(getattr(tilted.corr, view).origins,
                              getattr(clean.corr, view).origins)
    res = np.abs(eq5(noisy))
    assert np.median(res) > 1e-4          # noise really reaches the constraint


@pytest.mark.parametrize("share", [0.0, 0.1, 0.35])
def test_outlier_share_and_outliers_are_wrong(share):
    n = 200
    sim = S.simulate("axial", n=n, seed=5, outliers=share)
    assert (~sim.inlier).sum() == round(share * n)
    res = np.abs(eq5(sim))
    assert res[sim.inlier].max() < TOL
    if share:
        assert res[~sim.inlier].min() > 1e-6
    # The view-1 ray still sees the scene point, outlier or not, and a wrong match is still a
    # ray of camera 2 (it meets the mirror's axis): wrong only as a pair.
    assert point_line_distance(sim.points1, sim.corr.view1).max() < 1e-11
    assert max(touch(sim.corr.view2, sim.camera2.primitives).values()) < TOL


def test_bad_options_raise_input_errors():
    for kwargs, match in ((dict(class1="pinhole"), "unknown camera class"),
                          (dict(class1="central", n=0), "n must be"),
                          (dict(class1="central", outliers=1.0), "outliers"),
                          (dict(class1="central", outliers=-0.1), "outliers"),
                          (dict(class1="central", noise=-1.0), "noise"),
                          (dict(class1="central", scene="board"), "scene"),
                          (dict(class1="axial", model1="cone"), "unknown model"),
                          (dict(class1="non_central", options1=dict(n_cameras=2)), "3 cameras")):
        with pytest.raises(InputError, match=match):
            S.simulate(**kwargs)


def test_simulate_rays_returns_the_camera_and_its_rays():
    rays, cam = S.simulate_rays("x_slit_infinite", 80, seed=1, noise_deg=0.0)
    assert len(rays) == 80 and cam.name == "x_slit_infinite"
    assert max(touch(rays, cam.primitives, cam.name == "central_plus_1d").values()) < TOL
    assert np.allclose(np.linalg.norm(rays.directions, axis=1), 1.0)


# --- the command ------------------------------------------------------------------------------

def test_command_writes_files_that_read_back(tmp_path):
    runner = CliRunner()
    h5 = tmp_path / "axial.h5"
    r = runner.invoke(main, ["simulate", "--class1", "axial", "--model1", "stereo", "--n", "60",
                             "--seed", "4", "-o", str(h5)])
    assert r.exit_code == 0, r.output
    assert r.stdout == ""
    corr = io.read_correspondences(str(h5))
    sim = S.simulate("axial", n=60, seed=4, model1="stereo")
    assert np.array_equal(corr.view1.origins, sim.corr.view1.origins)
    assert np.array_equal(corr.view2.camera, sim.corr.view2.camera)
    assert np.array_equal(corr.truth.R_2_1, sim.truth.R_2_1)

    csv = tmp_path / "mixed.csv"
    r = runner.invoke(main, ["simulate", "--class1", "central", "--class2", "axial", "--n", "30",
                             "--noise-deg", "0.05", "--outliers", "0.1", "-o", str(csv)])
    assert r.exit_code == 0, r.output
    corr = io.read_correspondences(str(csv))
    sim = S.simulate("central", "axial", n=30, noise_deg=0.05, outliers=0.1)
    assert np.array_equal(corr.view2.directions, sim.corr.view2.directions)
    assert np.array_equal(corr.truth.t_2_1, sim.truth.t_2_1)
    assert (tmp_path / "mixed.truth.json").exists()


def test_command_rays_and_stdout(tmp_path):
    runner = CliRunner()
    r = runner.invoke(main, ["simulate", "--class1", "x_slit", "--rays", "--n", "25", "-o", "-"])
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[0] == "ox,oy,oz,dx,dy,dz" and len(lines) == 26
    path = tmp_path / "rays.csv"
    path.write_text(r.stdout)
    rays = io.read_rays(str(path))
    assert np.array_equal(rays.plucker, S.simulate("x_slit", n=25).corr.view1.plucker)

    r = runner.invoke(main, ["simulate", "--class1", "central", "--n", "5", "--form", "plucker"])
    assert r.exit_code == 0
    assert r.stdout.splitlines()[0].startswith("ax1,ay1,az1,bx1,by1,bz1,ax2")


@pytest.mark.parametrize("args,word", [
    (["--class1", "fisheye"], "'--class1': 'fisheye' is not one of"),
    (["--class1", "central", "--n", "0"], "'--n': 0 is not in the range"),
    (["--class1", "central", "--outliers", "1"], "outliers"),
    (["--class1", "central", "--outliers", "-0.5"], "outliers"),
    (["--class1", "central", "--class2", "central_1d", "--scene", "planar"], "planar scene"),
    (["--class1", "central", "--rig-pairs", "both"], "'--rig-pairs': 'both' is not one of"),
])
def test_command_bad_options_exit_2_with_one_line(args, word):
    r = CliRunner().invoke(main, ["simulate", *args, "-o", "-"])
    assert r.exit_code == 2
    assert r.stdout == ""
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gencam: error:") and word in err[0]


# --- sample_data ------------------------------------------------------------------------------

#: How far regenerated sample data may be from the committed files, in units of the float64
#: rounding (machine epsilon) of each array's largest magnitude. The generator takes each value
#: through a few dozen float64 operations (rotations, normalisations, libm's sin/cos/exp), each
#: rounding to within an ulp of its operands and libm's results differing by an ulp or two
#: between CPUs and library versions; measured: 8.9e-16 (4 ulp of 1.0) between two machines.
#: 64 ulp keeps that margin while any change of the generator (seed, formula, order of draws)
#: moves values by many orders of magnitude more.
REGENERATION_ULPS = 64


def _assert_regenerated(new, old, what: str):
    """``new`` is ``old`` up to the float64 rounding of the generator (exactly, for integers)."""
    new, old = np.asarray(new), np.asarray(old)
    assert new.shape == old.shape and new.dtype.kind == old.dtype.kind, what
    if new.dtype.kind != "f":
        assert np.array_equal(new, old), what
        return
    scale = float(np.max(np.abs(old), initial=1.0))
    limit = REGENERATION_ULPS * np.finfo(np.float64).eps * scale
    worst = float(np.max(np.abs(new - old), initial=0.0))
    assert np.array_equal(np.isnan(new), np.isnan(old)) and worst <= limit, (
        f"{what}: regenerated data differ by up to {worst:.3g} (limit {limit:.3g}): "
        f"run make sample-data")


def _csv_parts(text: str):
    """(the comment and header lines, the data rows as a float array) of a sample CSV."""
    lines = text.splitlines()
    head = [line for line in lines if line.startswith("#")]
    rest = [line for line in lines if not line.startswith("#") and line.strip()]
    rows = np.array([[float(x) for x in line.split(",")] for line in rest[1:]])
    return head + rest[:1], rows


def _json_numbers(obj, out=None) -> tuple[list, list]:
    """(the structure with numbers blanked, the numbers in order) of a JSON document."""
    out = [] if out is None else out
    if isinstance(obj, dict):
        return {k: _json_numbers(v, out)[0] for k, v in obj.items()}, out
    if isinstance(obj, list):
        return [_json_numbers(v, out)[0] for v in obj], out
    if isinstance(obj, (int, float)) and not isinstance(obj, bool):
        out.append(float(obj))
        return "#", out
    return obj, out


def test_sample_data_is_what_the_generator_writes(tmp_path):
    """The committed sample_data/ regenerates (so it never drifts from the code) up to the
    float64 rounding of another machine (:data:`REGENERATION_ULPS`), stays small, and every
    correspondence file reads back with its truth."""
    import json
    import os
    from pathlib import Path
    from gencam_cli import sample_data

    import h5py

    def h5_contents(path):
        out = {}
        with h5py.File(path, "r") as f:
            f.visititems(lambda name, obj: out.__setitem__(name, obj[()])
                         if isinstance(obj, h5py.Dataset) else None)
        return out

    repo = Path(__file__).resolve().parents[1] / "sample_data"
    written = sample_data.write_all(str(tmp_path))
    total = 0
    for path in written:
        rel = os.path.relpath(path, tmp_path)
        if path.endswith(".h5"):
            # Compare the data, not the bytes: another HDF5 library may lay them out otherwise.
            new, old = h5_contents(path), h5_contents(repo / rel)
            assert new.keys() == old.keys(), rel
            for key in new:
                _assert_regenerated(new[key], old[key], f"{rel}:{key}")
        elif path.endswith(".csv"):
            (new_head, new_rows), (old_head, old_rows) = (
                _csv_parts(Path(p).read_text()) for p in (path, repo / rel))
            assert new_head == old_head, rel
            for column in range(new_rows.shape[1] if new_rows.ndim == 2 else 0):
                _assert_regenerated(new_rows[:, column], old_rows[:, column],
                                    f"{rel} column {new_head[-1].split(',')[column]}")
            assert new_rows.shape == old_rows.shape, rel
        elif path.endswith(".json"):
            (new_shape, new_values), (old_shape, old_values) = (
                _json_numbers(json.loads(Path(p).read_text())) for p in (path, repo / rel))
            assert new_shape == old_shape, rel
            _assert_regenerated(np.array(new_values), np.array(old_values), rel)
        else:  # the README: text, exactly
            assert (repo / rel).read_bytes() == Path(path).read_bytes(), rel
        total += os.path.getsize(path)
    assert total < 5 * 2 ** 20
    for entry in sample_data.FILES:
        if entry.rays:
            assert len(io.read_rays(str(tmp_path / entry.path))) == entry.n
            continue
        corr = io.read_correspondences(str(tmp_path / entry.path))
        assert len(corr) == entry.n and corr.truth is not None
        if entry.noise == entry.noise_deg == 0 and not entry.kwargs.get("outliers"):
            L1, L2 = plucker.normalize(corr.view1.plucker), plucker.normalize(corr.view2.plucker)
            assert np.abs(np.einsum("ni,ij,nj->n", L2, E_n(corr.truth), L1)).max() < TOL
