"""The public camera: a model, built by name (:func:`make_camera`), placed in a view frame
(:class:`SimCamera`, its primitives moved there)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from .. import plucker
from ..catalog import CLASSES, MODELS
from ..errors import InputError
from ..rays import RaySet
from .body import _Model, _rejection_sample, _through
from .central import _Orthographic, _PinholeModel, _non_central_rig, _stereo
from .complexes import _elliptic, _helical
from .degenerate import _LineRig, _SingleRay
from .geometry import _rotate, _unit
from .mirrors import _EllipsoidMirror, _SphereMirror
from .scanners import _CrossedSlits, _CurvedPushbroom, _Pushbroom, _TelecentricScanner


def _build(name, model=None, **options) -> _Model:
    """The physical ``model`` (default: the class's first, :data:`MODELS`) of class ``name``,
    in its body frame; InputError for an unknown class, model or option."""
    if name not in MODELS:
        raise InputError(f"unknown camera class {name!r}; expected one of {', '.join(CLASSES)}")
    model = model or MODELS[name][0]
    if model not in MODELS[name]:
        raise InputError(f"unknown model {model!r} for class {name}; expected one of "
                         f"{', '.join(MODELS[name])}")
    builders = {
        "pinhole": _PinholeModel, "orthographic": _Orthographic,
        "sphere_mirror": _SphereMirror, "stereo": _stereo,
        "curved_pushbroom": _CurvedPushbroom, "telecentric_scanner": _TelecentricScanner,
        "crossed_slits": _CrossedSlits,
        "pushbroom": _Pushbroom, "rig": _non_central_rig, "ellipsoid_mirror": _EllipsoidMirror,
        "single_ray": _SingleRay,
        "line_camera": lambda: _LineRig([[0, 0, 0]], "central_1d", "line_camera"),
        "line_rig": lambda: _LineRig([[-0.3, 0, 0], [0.3, 0, 0], [0, 0, -0.2]],
                                     "non_central_1d", "line_rig"),
        "pinhole_plus_line_rig": lambda: _LineRig([[-0.3, 0, 0.05], [0.3, 0, 0.05]],
                                                  "central_plus_1d", "pinhole_plus_line_rig",
                                                  with_pinhole=True),
        "helical": _helical, "elliptic": _elliptic,
    }
    try:
        return builders[model](**options)
    except TypeError as e:
        raise InputError(f"bad options for model {model}: {e}") from None


# ---------------------------------------------------------------------------------------------
# The public camera: a model placed in a view frame
# ---------------------------------------------------------------------------------------------

def _transform_primitives(prims, R, t):
    """Primitives of the body frame in the view frame (X_v = R X_b + t)."""
    out = {}
    for key, value in prims.items():
        if key == "center":
            out[key] = R @ value + t
        elif key == "centers":
            out[key] = value @ R.T + t
        elif key in ("direction", "plane_normal"):
            out[key] = R @ value
        elif key in ("axis", "ray"):
            out[key] = {"point": R @ value["point"] + t, "direction": R @ value["direction"]}
        elif key == "plane":
            out[key] = {"point": R @ value["point"] + t, "normal": R @ value["normal"]}
        elif key == "slits":
            out[key] = [{"plane_normal": R @ s["plane_normal"]} if "plane_normal" in s else
                        {"point": R @ s["point"] + t, "direction": R @ s["direction"]}
                        for s in value]
        elif key in ("complex", "complexes", "lines"):
            # A linear complex transforms like a line (rigid motions keep eq. 2's form).
            out[key] = plucker.transform(value, R, t)
        elif key == "points":
            out[key] = np.column_stack([value[:, :3] @ R.T + np.outer(value[:, 3], t),
                                        value[:, 3]])
        elif key == "mirror":
            m = dict(value)
            m["center"] = R @ value["center"] + t
            if "R_b_e" in m:
                m["R_v_e"] = R @ m.pop("R_b_e")
            out[key] = m
        else:
            out[key] = value
    return out


@dataclass(frozen=True, eq=False)
class SimCamera:
    """A simulated camera in its view frame.

    Attributes
    ----------
    name : str
        The class it simulates (a name of :data:`CLASSES`).
    model : str
        The physical model (:data:`MODELS`).
    primitives : dict
        In the view frame: ``center`` (3,); ``direction`` (3,, unit) for a centre at infinity;
        ``axis`` ``{"point", "direction"}``; ``plane_normal`` (3,) for an axis at infinity
        (ray directions are orthogonal to it); ``slits`` a list of ``{"point", "direction"}``
        or ``{"plane_normal"}`` (the slit at infinity); ``complex`` (6,) or ``complexes``
        (2, 6); ``plane`` ``{"point", "normal"}`` and ``ray`` for the 1-D classes; ``centers``
        (m, 3) of a rig's pinholes; ``mirror``. Always: ``lines`` (k, 6), Plücker lines (lines
        at infinity have a = 0) that every ray meets, and ``points`` (m, 4), homogeneous points
        that every ray passes through (w = 0: a direction) - Table 1's description.
    R_v_b, t_v_b : ndarray, shapes (3, 3), (3,)
        Body to view frame, ``X_v = R_v_b @ X_b + t_v_b``.
    n_cameras : int
        Sub-cameras of a rig (1 otherwise); rays carry the index in ``RaySet.camera``.
    """

    name: str
    model: str
    primitives: dict
    R_v_b: np.ndarray
    t_v_b: np.ndarray
    n_cameras: int
    _body: _Model = field(repr=False)

    def _to_body(self, points_v):
        return (np.asarray(points_v, float) - self.t_v_b) @ self.R_v_b

    def _rays(self, o_b, d_b, cam):
        o = _rotate(o_b, self.R_v_b) + self.t_v_b
        d = _unit(_rotate(d_b, self.R_v_b))
        return RaySet.from_origins(o, d, cam if self.n_cameras > 1 else None)

    def visible(self, points, camera=None, rng=None):
        """Which points (N, 3, view frame) the camera sees, and through which sub-camera."""
        X_b = self._to_body(points)
        cam = self._pick(X_b, camera, rng)
        return _through(self._body, X_b, cam)[2], cam

    def _pick(self, X_b, camera, rng):
        if camera is not None:
            cam = np.broadcast_to(np.asarray(camera, np.int64), (len(X_b),)).copy()
            if cam.size and (cam.min() < 0 or cam.max() >= self.n_cameras):
                raise InputError(f"camera index out of range 0..{self.n_cameras - 1}")
            return cam
        return self._body.choose(X_b, rng if rng is not None else np.random.default_rng(0))

    def rays_through(self, points, camera=None, rng=None) -> RaySet:
        """The rays that see ``points`` (N, 3, view frame), in the view frame, unit directions.

        ``camera`` (int or (N,)) picks the sub-camera of a rig; by default each point goes to
        a sub-camera that sees it (drawn with ``rng``). Raises InputError if some point is not
        seen (use :meth:`visible` first).
        """
        X_b = self._to_body(points)
        cam = self._pick(X_b, camera, rng)
        o, d, ok = _through(self._body, X_b, cam)
        if not ok.all():
            raise InputError(f"{int((~ok).sum())} of {len(ok)} points are not seen by the "
                             f"{self.model} camera")
        return self._rays(o, d, cam)

    def sample_rays(self, n, rng) -> RaySet:
        """n rays of the camera (view frame), through scene points of its intended region."""
        return self._rays(*_visible_rays(self._body, n, rng)[1:4])

    def sample_points(self, n, rng) -> np.ndarray:
        """n scene points (view frame) that the camera sees."""
        X_b = _visible_rays(self._body, n, rng)[0]
        return _rotate(X_b, self.R_v_b) + self.t_v_b


def _visible_rays(body, n, rng, max_rounds=200):
    """Scene points the body sees and their rays: (X_b, o_b, d_b, cam), each of length n."""

    def draw(_round, m):
        X = body.scene(m, rng)
        cam = body.choose(X, rng)
        o, d, ok = _through(body, X, cam)
        return (X, o, d, cam), ok

    count, rays = _rejection_sample(n, draw, max_rounds)
    if count < n:
        raise InputError(f"the {body.model} camera sees too little of its scene")
    return rays


def _random_frame(rng, scale):
    return Rotation.random(random_state=rng).as_matrix(), rng.standard_normal(3) * scale


def make_camera(name, rng=None, model=None, canonical=False, **options) -> SimCamera:
    """A simulated camera of class ``name``, placed in a random view frame.

    Parameters
    ----------
    name : str
        A class of :data:`CLASSES`.
    rng : numpy.random.Generator, optional
        Draws the view frame (default ``default_rng(0)``).
    model : str, optional
        A physical model of :data:`MODELS` ``[name]`` (default: the first).
    canonical : bool
        Put the view frame on the class's canonical frame (paper, section 4) instead of a
        random one.
    **options
        Passed to the model (e.g. ``n_cameras``, ``baseline`` for rigs, ``radius``,
        ``distance`` for the spherical mirror).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    body = _build(name, model, **options)
    if canonical:
        R_v_b, t_v_b = body.R_c_b, body.t_c_b
    else:
        R_v_b, t_v_b = _random_frame(rng, body.depth)
    return _place(body, R_v_b, t_v_b)


def _place(body, R_v_b, t_v_b) -> SimCamera:
    R_v_b, t_v_b = np.asarray(R_v_b, float), np.asarray(t_v_b, float)
    return SimCamera(body.name, body.model, _transform_primitives(body.primitives(), R_v_b, t_v_b),
                     R_v_b, t_v_b, body.n_cameras, body)
