"""Canonical frames and bases of classes/canonical.py (section 4): rays of each class, in
random view frames, land in the class's subspace once moved to its canonical frame."""

import numpy as np
import pytest

from gencam_cli import classes, plucker, robust
from gencam_cli.errors import InputError
from gencam_cli.simulate import simulate


def _in_subspace(fit, lines_v):
    """Largest deviation of the unit canonical lines from basis @ (their reduced coords)."""
    Lc = plucker.normalize(fit.canonical_lines(lines_v))
    Lc /= np.linalg.norm(Lc, axis=1, keepdims=True)
    return np.abs(Lc[:, list(fit.coords)] @ fit.basis.T - Lc).max()


def _through(points, rng):
    return plucker.from_origins(points, rng.normal(size=points.shape))


def _orthogonal_to(n, m, rng):
    d = rng.normal(size=(m, 3))
    return d - np.outer(d @ n, n) / (n @ n)


@pytest.mark.parametrize("seed", range(5))
def test_every_class_lands_in_its_subspace(seed):
    rng = np.random.default_rng(seed)
    m = 40
    c = rng.normal(size=3) * 5
    assert _in_subspace(classes.central(c), _through(np.tile(c, (m, 1)), rng)) < 1e-12

    u = rng.normal(size=3)
    par = plucker.from_origins(rng.normal(size=(m, 3)) * 5, np.tile(u, (m, 1)))
    assert _in_subspace(classes.central_infinite(u), par) < 1e-12

    p, u = rng.normal(size=3) * 5, rng.normal(size=3)
    on_axis = p + rng.normal(size=(m, 1)) * u
    assert _in_subspace(classes.axial(p, u), _through(on_axis, rng)) < 1e-12

    n = rng.normal(size=3)
    rays = plucker.from_origins(rng.normal(size=(m, 3)) * 5, _orthogonal_to(n, m, rng))
    assert _in_subspace(classes.axial_infinite(n), rays) < 1e-12

    s1 = (rng.normal(size=3) * 5, rng.normal(size=3))
    s2 = (rng.normal(size=3) * 5, rng.normal(size=3))
    q1 = s1[0] + rng.normal(size=(m, 1)) * 3 * s1[1]
    q2 = s2[0] + rng.normal(size=(m, 1)) * 3 * s2[1]
    fit = classes.x_slit(s1, s2)
    assert _in_subspace(fit, plucker.from_origins(q1, q2 - q1)) < 1e-12
    # The second slit's canonical point (0, Y, 0) lies on slit 2 in the view frame.
    P2 = fit.primitives["slits"][1]["point"]
    assert np.linalg.norm(np.cross(P2 - s2[0], s2[1])) / np.linalg.norm(s2[1]) < 1e-12

    for n in (rng.normal(size=3), np.array([0.05, 0.1, 1.0])):
        slit = (rng.normal(size=3), rng.normal(size=3) if n[2] != 1.0 else np.array([0, 0, 1.0]))
        q = slit[0] + rng.normal(size=(m, 1)) * slit[1]
        rays = plucker.from_origins(q, _orthogonal_to(n, m, rng))
        assert _in_subspace(classes.x_slit_infinite(slit, n), rays) < 1e-12

    C = rng.normal(size=6)
    X = rng.normal(size=(m, 3)) * 3
    null_plane = C[3:] + np.cross(X, C[:3])  # directions d at X with d . null_plane = 0
    d = rng.normal(size=(m, 3))
    d -= (np.einsum("ij,ij->i", d, null_plane) / np.einsum("ij,ij->i", null_plane,
                                                              null_plane))[:, None] * null_plane
    rays = plucker.from_origins(X, d)
    assert np.abs(rays @ plucker.OMEGA @ C).max() < 1e-12
    assert _in_subspace(classes.linear_complex(C), rays) < 1e-12


def test_push_broom_orthogonal_scan_planes_uses_the_well_conditioned_form():
    fit = classes.x_slit_infinite((np.zeros(3), np.array([0.0, 0.0, 1.0])), [0.0, 0.0, 1.0])
    assert fit.params["form"] == "a3=V*a2" and fit.params["V"] == pytest.approx(0.0, abs=1e-15)


def test_units_scale_the_parameters_that_are_lengths():
    s1, s2 = ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]), ([1.0, 2.0, 0.5], [1.0, 0.3, 0.2])
    f_m = classes.x_slit(s1, s2)
    f_mm = classes.x_slit([np.multiply(s1[0], 1000), s1[1]], [np.multiply(s2[0], 1000), s2[1]])
    assert f_mm.params["Y"] == pytest.approx(1000 * f_m.params["Y"], rel=1e-12)
    assert f_mm.params["W"] == pytest.approx(1000 * f_m.params["W"], rel=1e-12)
    np.testing.assert_allclose(f_mm.R_c_v, f_m.R_c_v, atol=1e-12)


def test_coplanar_slits_are_refused():
    with pytest.raises(InputError, match="meet or are parallel"):
        classes.x_slit(([0, 0, 0], [0, 0, 1]), ([0, 0, 5], [1, 0, 0]))


def _every_model_class(rng):
    """One ClassFit of each class of MODEL_CLASSES and the linear complex, random primitives."""
    p, u, n = rng.normal(size=3) * 5, rng.normal(size=3), rng.normal(size=3)
    slit2 = (rng.normal(size=3) * 5, rng.normal(size=3))
    return [classes.central(p), classes.central_infinite(u), classes.axial(p, u),
            classes.axial_infinite(n), classes.x_slit((p, u), slit2),
            classes.x_slit_infinite((p, u), n), classes.linear_complex(rng.normal(size=6)),
            classes.non_central()]


@pytest.mark.parametrize("seed", range(3))
def test_from_json_and_from_primitive_rebuild_the_same_frame(seed):
    """ClassFit.from_json and from_primitive (what classify uses) are one dispatch: the same
    canonical frame and basis from the same primitive."""
    from functools import reduce
    from operator import getitem
    for fit in _every_model_class(np.random.default_rng(seed)):
        obj = fit.to_json()
        if fit.name == classes.LINEAR_COMPLEX:
            obj["linear_complex"] = True
        rebuilt = [classes.ClassFit.from_json(obj),
                   classes.from_primitive(fit.name, lambda *keys: reduce(getitem, keys,
                                                                         fit.primitives))]
        for other in rebuilt:
            assert other.name == fit.name and other.coords == fit.coords
            np.testing.assert_allclose(other.R_c_v, fit.R_c_v, atol=1e-12)
            np.testing.assert_allclose(other.t_c_v, fit.t_c_v, atol=1e-10)
            np.testing.assert_allclose(other.basis, fit.basis, atol=1e-10)


def test_from_primitive_refuses_a_degenerate_row():
    with pytest.raises(ValueError, match="single_ray has no canonical frame"):
        classes.from_primitive("single_ray", lambda *keys: np.zeros(3))


def test_from_json_names_the_missing_key():
    with pytest.raises(InputError, match=r"^rays.json: class x_slit: missing slits\.1\.point$"):
        classes.ClassFit.from_json({"class": "x_slit", "slits": [
            {"point": [0, 0, 0], "direction": [0, 0, 1]}, {"direction": [1, 0, 0]}]},
            "rays.json")


def test_classify_does_not_import_scipy():
    """gencam classify's import of the classes package stays free of scipy.spatial (0.4 s of
    every run)."""
    import subprocess
    import sys
    code = ("import sys, gencam_cli.classes, gencam_cli.cli.classify; "
            "print(any(m.startswith('scipy.spatial') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_identity_frame_keeps_the_rays_themselves():
    """A non-central class's canonical frame is the identity: the robust stage's move into it
    keeps the rays themselves (moving a million rays by it cost 0.3 s and 190 MB), and any
    other frame still moves them (against the transform written out)."""
    sim = simulate("non_central", n=50, seed=3)
    rays = sim.corr.view1
    assert rays.transformed(np.eye(3), np.zeros(3)) is rays
    fit = classes.non_central()
    corr_c = robust.to_canonical(sim.corr, fit, fit)
    assert corr_c.view1 is sim.corr.view1 and corr_c.view2 is sim.corr.view2
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t = np.array([0.0, 0.0, 1e-300])   # tiny but not zero: a move
    moved = rays.transformed(R, t)
    assert moved is not rays
    np.testing.assert_allclose(moved.origins, rays.origins @ R.T + t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(moved.directions, rays.directions @ R.T, rtol=0, atol=1e-15)
