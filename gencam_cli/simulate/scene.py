"""Two views of one scene: the motion between the cameras, the points both see, outliers,
noise, and the seeded :func:`simulate` and :func:`simulate_rays` that put them together."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..catalog import CLASSES, DEGENERATE, MODELS, MOTIONS, RIG_PAIRS, SCENES
from ..errors import InputError
from ..rays import CorrespondenceSet, Pose, RaySet
from .body import _rejection_sample, _through
from .camera import SimCamera, _build, _place, _random_frame, make_camera
from .degenerate import _LineRig
from .geometry import _random_directions, _rotate, _unit


@dataclass(frozen=True, eq=False)
class Simulation:
    """A simulated two-view scene.

    Attributes
    ----------
    corr : CorrespondenceSet
        The rays (view frames, unit directions), ``truth`` the true Pose
        (``X_2 = R_2_1 @ X_1 + t_2_1``).
    camera1, camera2 : SimCamera
        The cameras in their view frames (the same physical camera when the classes match:
        then ``camera2`` is ``camera1`` with view 2's frame equal to view 1's relative to it).
    points1 : ndarray, shape (N, 3)
        The scene points in view-1 coordinates (for outliers: the point ray 1 sees).
    inlier : ndarray of bool, shape (N,)
        False for the correspondences replaced by wrong matches.
    motion : tuple of ndarray
        ``(R_b1_b2, t_b1_b2)``: camera 2's body frame in camera 1's body frame.
    """

    corr: CorrespondenceSet
    camera1: SimCamera
    camera2: SimCamera
    points1: np.ndarray
    inlier: np.ndarray
    motion: tuple

    @property
    def truth(self) -> Pose:
        return self.corr.truth


def _random_motion(rng, kind, body1, body2, degenerate):
    """Camera 2's body in camera 1's body, ``X_b1 = R @ X_b2 + t``: camera 2 looks where
    camera 1 looks (its look direction turned onto camera 1's), from camera 1's viewpoint moved
    by a baseline of 0.1 to 0.3 of the scene depth, turned by 5 to 20 deg about a random axis
    through that viewpoint. ``degenerate`` in {None, "planar", "screw"} keeps the plane Y = 0
    (rotation about Y, baseline in the plane) or the Z axis (rotation about and translation
    along Z) of two degenerate cameras (whose supports are there, looking along +Z)."""
    angle = np.radians(rng.uniform(5.0, 20.0)) * rng.choice([-1.0, 1.0])
    baseline = rng.uniform(0.1, 0.3) * max(body1.depth, body2.depth)
    if degenerate == "planar":
        axis, phi = np.array([0.0, 1.0, 0.0]), rng.uniform(0, 2 * np.pi)
        t = baseline * np.array([np.cos(phi), 0.0, np.sin(phi)])
    elif degenerate == "screw":
        axis = np.array([0.0, 0.0, 1.0])
        t = baseline * np.array([0.0, 0.0, rng.choice([-1.0, 1.0])])
    else:
        axis = _random_directions(rng, 1)[0]
        t = baseline * _random_directions(rng, 1)[0]
    if kind == "translation":
        angle = 0.0
    R_align = np.eye(3)
    if body1 is not body2 and not np.allclose(body1.look, body2.look):
        R_align = Rotation.align_vectors([body1.look], [body2.look])[0].as_matrix()
    R = Rotation.from_rotvec(axis * angle).as_matrix() @ R_align
    if degenerate == "screw":
        return R, t
    return R, body1.viewpoint() + t - R @ body2.viewpoint()


def _apply_noise(rays: RaySet, noise, noise_deg, rng) -> RaySet:
    """Move each origin orthogonally to its ray by a 2-D Gaussian of std ``noise`` per axis
    (file units) and tilt each direction by a 2-D Gaussian of std ``noise_deg`` per axis
    (degrees, tangent plane): the line moves by a Rayleigh(noise) distance, the direction by a
    Rayleigh(noise_deg) angle."""
    d = _unit(rays.directions)
    n = len(d)
    helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = _unit(np.cross(d, helper))
    e2 = np.cross(d, e1)
    g = rng.standard_normal((n, 4))
    o = rays.origins + noise * (g[:, :1] * e1 + g[:, 1:2] * e2)
    tan = np.tan(np.radians(noise_deg))
    d = _unit(d + tan * (g[:, 2:3] * e1 + g[:, 3:4] * e2))
    return RaySet.from_origins(o, d, rays.camera)


def simulate(class1, class2=None, *, n=100, noise=0.0, noise_deg=0.0, outliers=0.0, seed=0,
             scene="random", motion="general", rig_pairs="any", canonical=False, model1=None,
             model2=None, options1=None, options2=None, name="") -> Simulation:
    """Two views of a scene: N ray correspondences with their true pose.

    Parameters
    ----------
    class1, class2 : str
        Camera classes (:data:`CLASSES`) of views 1 and 2; ``class2`` defaults to ``class1``,
        and then both views are the same physical camera, moved.
    n : int
        Number of correspondences.
    noise : float
        Std per axis of each ray's displacement orthogonal to itself (file units).
    noise_deg : float
        Std per axis of each ray direction's tilt (degrees).
    outliers : float in [0, 1)
        Share of correspondences whose view-2 ray is replaced by the ray through another,
        random scene point (``round(outliers * n)`` of them, at random places).
    seed : int
        Seeds ``numpy.random.default_rng``: the same seed gives bit-identical output.
    scene : {"random", "planar"}
        Scene points in the camera's viewing volume, or on one plane (a calibration board).
    motion : {"general", "translation"}
        A random rotation of 5-20 deg and baseline of 0.1-0.3 scene depth, or no rotation
        (``R_2_1 = I``; for two different cameras view 2's frame is turned to make it so, so
        with ``canonical`` only view 1 is then in its canonical frame). Two degenerate views
        (:data:`DEGENERATE`) get a motion that keeps what they see: planar (about the plane's
        normal, within it), or a screw along the ray for two single_ray views.
    rig_pairs : {"any", "same", "cross"}
        For a rig seen in both views: each view picks any sub-camera that sees the point, or
        the same sub-camera in both views (locally central), or different ones.
    canonical : bool
        Put the views in their classes' canonical frames instead of random frames.
    model1, model2, options1, options2
        Physical model and its options per view (see :func:`make_camera`).

    Returns
    -------
    Simulation
    """
    class2 = class1 if class2 is None else class2
    if class2 == class1:
        model2 = model1 if model2 is None else model2
        options2 = options1 if options2 is None else options2
    _check_options(class1, class2, n, noise, noise_deg, outliers, scene, motion, rig_pairs)
    rng = np.random.default_rng(seed)
    same = class1 == class2 and model1 == model2 and options1 == options2
    body1 = _build(class1, model1, **(options1 or {}))
    body2 = body1 if same else _build(class2, model2, **(options2 or {}))
    frame1, frame2 = _view_frames(body1, body2, same, canonical, rng)
    if scene == "planar" and min(body1.support_dim, body2.support_dim) < 3:
        raise InputError(f"a planar scene needs cameras that see a 3-D region, not "
                         f"{class1 if body1.support_dim < 3 else class2}")
    R_b1_b2, t_b1_b2 = _random_motion(rng, motion, body1, body2,
                                      _degenerate_motion(class1, class2))
    if motion == "translation" and not same:
        # R_2_1 = R_v2_b2 R_b1_b2^T R_v1_b1^T must be I.
        frame2 = (frame1[0] @ R_b1_b2, frame2[1])
    cam1, cam2 = _place(body1, *frame1), _place(body2, *frame2)

    bodies = _TwoBodies(body1, body2, R_b1_b2, t_b1_b2, same, scene, rig_pairs)
    X_b1, rays1, rays2, inlier = _correspondences(bodies, n, outliers, rng)
    view1 = _noisy(cam1._rays(*rays1), noise, noise_deg, rng)
    view2 = _noisy(cam2._rays(*rays2), noise, noise_deg, rng)
    truth = _pose(frame1, frame2, (R_b1_b2, t_b1_b2))
    points1 = _rotate(X_b1, frame1[0]) + frame1[1]
    corr = CorrespondenceSet(view1, view2, truth, name or f"simulated:{class1}/{class2}:{seed}")
    return Simulation(corr, cam1, cam2, points1, inlier, (R_b1_b2, t_b1_b2))


def _view_frames(body1, body2, same, canonical, rng):
    """The body -> view frames ``(R_v_b (3, 3), t_v_b (3,))`` of views 1 and 2: the classes'
    canonical frames, or random ones (a rotation, a shift of about the scene depth). A rig is
    one rigid body, so the same camera keeps the same body -> view frame in both views."""
    if canonical:
        return (body1.R_c_b, body1.t_c_b), (body2.R_c_b, body2.t_c_b)
    frame1 = _random_frame(rng, body1.depth)
    return frame1, (frame1 if same else _random_frame(rng, body2.depth))


def _degenerate_motion(class1, class2):
    """Two degenerate views (:data:`DEGENERATE`) need a motion that keeps their support:
    ``"screw"`` for two single rays, ``"planar"`` otherwise; None for any other pair."""
    if class1 in DEGENERATE and class2 in DEGENERATE:
        return "screw" if class1 == class2 == "single_ray" else "planar"
    return None


def _noisy(rays: RaySet, noise, noise_deg, rng) -> RaySet:
    """:func:`_apply_noise` when there is noise to apply, else the rays themselves."""
    return _apply_noise(rays, noise, noise_deg, rng) if noise or noise_deg else rays


def _pose(frame1, frame2, motion) -> Pose:
    """R_2_1, t_2_1 from X_v1 = R1 X_b1 + t1, X_b1 = Rm X_b2 + tm, X_v2 = R2 X_b2 + t2."""
    (R1, t1), (R2, t2), (Rm, tm) = frame1, frame2, motion
    R_2_1 = R2 @ Rm.T @ R1.T
    t_2_1 = t2 - R_2_1 @ (R1 @ tm + t1)
    return Pose(R_2_1, t_2_1)


@dataclass(frozen=True, eq=False)
class _TwoBodies:
    """The two cameras in their body frames, as the scene points are drawn.

    Attributes
    ----------
    body1, body2 : _Model
        The cameras of views 1 and 2 (the same object when ``same``).
    R_b1_b2, t_b1_b2 : ndarray, shapes (3, 3), (3,)
        Camera 2's body frame in camera 1's: ``X_b1 = R_b1_b2 @ X_b2 + t_b1_b2``.
    same : bool
        One physical camera, moved.
    scene, rig_pairs : str
        As in :func:`simulate`.
    """

    body1: object
    body2: object
    R_b1_b2: np.ndarray
    t_b1_b2: np.ndarray
    same: bool
    scene: str
    rig_pairs: str


def _correspondences(bodies: _TwoBodies, n, outliers, rng):
    """The n correspondences in body frames, with ``round(outliers * n)`` wrong matches.

    Returns ``X_b1`` (n, 3), the scene points in body-1 coordinates; each view's rays
    ``(origins (n, 3), directions (n, 3), sub-cameras (n,))`` in its body frame; and
    ``inlier`` (n,) bool, False where view 2's ray was replaced by the ray through another
    scene point (drawn at random places, after the inliers).
    """
    X_b1, rays1, (o2, d2, c2) = _common_points(bodies, n, rng)
    n_out = int(round(outliers * n))
    inlier = np.ones(n, bool)
    if n_out:
        where = rng.choice(n, n_out, replace=False)
        _, _, (o_w, d_w, c_w) = _common_points(bodies, n_out, rng)
        o2[where], d2[where], c2[where] = o_w, d_w, c_w
        inlier[where] = False
    return X_b1, rays1, (o2, d2, c2), inlier


def _common_points(bodies: _TwoBodies, n, rng, max_rounds=400):
    """n scene points (body-1 frame) seen by both cameras, with both rays (body frames):
    ``X (n, 3), (o1, d1, k1), (o2, d2, k2)``."""
    body1, body2 = bodies.body1, bodies.body2
    # Draw candidates where the more constrained camera looks (its support), else half from
    # each camera's scene.
    sources = [1] if body1.support_dim < body2.support_dim else \
        [2] if body2.support_dim < body1.support_dim else [1, 2]
    board = _board(bodies, rng) if bodies.scene == "planar" else None

    def draw(round_, m):
        X = _candidates(bodies, board, sources[round_ % len(sources)], m, rng)
        X2 = (X - bodies.t_b1_b2) @ bodies.R_b1_b2
        k1 = body1.choose(X, rng)
        k2 = _sub_cameras_2(bodies, k1, X2, rng)
        r1, r2 = _through(body1, X, k1), _through(body2, X2, k2)
        return (X, r1[0], r1[1], k1, r2[0], r2[1], k2), r1[2] & r2[2]

    count, points = _rejection_sample(n, draw, max_rounds)
    if count < n:
        raise InputError(f"could not find {n} scene points seen by both the {body1.model} and the "
                         f"{body2.model} camera (found {count})")
    X, o1, d1, k1, o2, d2, k2 = points
    return X, (o1, d1, k1), (o2, d2, k2)


def _board(bodies: _TwoBodies, rng):
    """A board (calibration target) through a point both cameras see, facing camera 1 within
    ~25 deg, half a scene distance wide: ``(center (3,), e1 (3,), e2 (3,), half)`` in body-1
    coordinates, ``e1, e2`` its unit in-plane axes and ``half`` its half width."""
    center = _common_points(replace(bodies, scene="random"), 1, rng)[0][0]
    viewpoint = bodies.body1.viewpoint()
    normal = _unit(_unit(center - viewpoint) + 0.4 * _random_directions(rng, 1)[0])
    e1 = _unit(np.cross(normal, _random_directions(rng, 1)[0]))
    return center, e1, np.cross(normal, e1), 0.5 * np.linalg.norm(center - viewpoint)


def _candidates(bodies: _TwoBodies, board, source, m, rng):
    """m candidate scene points (m, 3, body-1 frame): uniform on the ``board`` if there is one,
    else in the scene of camera ``source`` (1 or 2)."""
    if board is not None:
        center, e1, e2, half = board
        uv = rng.uniform(-half, half, (m, 2))
        return center + uv[:, :1] * e1 + uv[:, 1:] * e2
    if source == 1:
        return bodies.body1.scene(m, rng)
    return _rotate(bodies.body2.scene(m, rng), bodies.R_b1_b2) + bodies.t_b1_b2


def _sub_cameras_2(bodies: _TwoBodies, k1, X2, rng):
    """The sub-camera (m,) of view 2 for each candidate: for a rig seen in both views with
    ``rig_pairs`` "same" or "cross", the one of view 1 (``k1``) or another one; else any
    sub-camera of camera 2 that sees ``X2`` (body-2 frame)."""
    body1 = bodies.body1
    if bodies.same and body1.n_cameras > 1 and bodies.rig_pairs != "any" and not isinstance(
            body1, _LineRig):
        if bodies.rig_pairs == "same":
            return k1.copy()
        return (k1 + rng.integers(1, body1.n_cameras, len(k1))) % body1.n_cameras
    return bodies.body2.choose(X2, rng)


def _check_options(class1, class2, n, noise, noise_deg, outliers, scene, motion, rig_pairs):
    for c in (class1, class2):
        if c not in MODELS:
            raise InputError(f"unknown camera class {c!r}; expected one of {', '.join(CLASSES)}")
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise InputError(f"n must be an integer >= 1, got {n!r}")
    if not (np.isfinite(noise) and noise >= 0 and np.isfinite(noise_deg) and noise_deg >= 0):
        raise InputError(f"noise must be finite and >= 0, got noise={noise}, noise_deg={noise_deg}")
    if not 0 <= outliers < 1:
        raise InputError(f"outliers must be a share in [0, 1), got {outliers}")
    for value, allowed, what in ((scene, SCENES, "scene"), (motion, MOTIONS, "motion"),
                                 (rig_pairs, RIG_PAIRS, "rig_pairs")):
        if value not in allowed:
            raise InputError(f"unknown {what} {value!r}; expected one of {', '.join(allowed)}")


def simulate_rays(name, n, *, seed=0, noise=0.0, noise_deg=0.0, canonical=False, model=None,
                  **options):
    """One camera's ray set: (RaySet in the view frame, SimCamera).

    ``noise`` and ``noise_deg`` as in :func:`simulate`; ``options`` go to the model.
    """
    _check_options(name, name, n, noise, noise_deg, 0.0, "random", "general", "any")
    rng = np.random.default_rng(seed)
    camera = make_camera(name, rng, model=model, canonical=canonical, **options)
    return _noisy(camera.sample_rays(n, rng), noise, noise_deg, rng), camera
