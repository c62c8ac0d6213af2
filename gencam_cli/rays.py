"""The data objects every module shares: ray sets, correspondence sets, poses.

Frames: a ``RaySet`` is expressed in the local frame of its camera (view). A ``Pose`` holds
``R_2_1, t_2_1`` with ``X_2 = R_2_1 @ X_1 + t_2_1`` (CONVENTIONS.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import plucker


@dataclass(frozen=True, eq=False)
class RaySet:
    """N rays of one view, in that view's frame, in both forms.

    Attributes
    ----------
    origins : ndarray, shape (N, 3)
        A point on each ray (file units).
    directions : ndarray, shape (N, 3)
        Each ray's direction (any length > 0).
    plucker : ndarray, shape (N, 6)
        The paper's Plücker coordinates ``(a, b) = (d, d x o)`` (section 2, eq. 1).
    camera : ndarray of int, shape (N,), or None
        Which physical camera of a rig saw each ray.
    viewpoint : ndarray, shape (N, 3), or None
        None when the origins are observation points (the file gave them). Rays given as
        Plücker lines carry no such point: their ``origins`` are then *derived*, the feet of
        the perpendiculars from each ray's ``viewpoint``, the point nearest all the rays of
        its camera (``camera``; all the view's rays without it) in the least-squares sense (a
        central camera's centre: a pinhole rig's centres when its cameras are numbered; near
        the cameras otherwise), which is intrinsic to the rays and moves with them under a
        change of frame. Angles are then
        measured from the viewpoint, and cheirality judges only points clearly behind, by
        more than :func:`front_slack` (:attr:`points_derived`).

    Build one with :meth:`from_origins` or :meth:`from_plucker`; each keeps the arrays it was
    given bit for bit (so a file written in the form it was read in round-trips exactly) and
    derives the other form once.
    """

    origins: np.ndarray
    directions: np.ndarray
    plucker: np.ndarray
    camera: np.ndarray | None = None
    viewpoint: np.ndarray | None = None

    @classmethod
    def from_origins(cls, origins, directions, camera=None) -> "RaySet":
        origins = np.ascontiguousarray(origins, dtype=float)
        directions = np.ascontiguousarray(directions, dtype=float)
        return cls(origins, directions, plucker.from_origins(origins, directions),
                   _camera(camera, len(origins)))

    @classmethod
    def from_plucker(cls, lines, camera=None, derived: bool = True) -> "RaySet":
        """Rays from paper Plücker lines (N, 6). With ``derived`` (lines from a file) the
        origins are the feet of the perpendiculars from the rays' least-squares viewpoint
        (class docstring); ``derived=False`` is for callers that know the lines pass through
        their observation point nearest the frame's origin (a central view in its canonical
        frame: the centre)."""
        lines = np.ascontiguousarray(lines, dtype=float)
        origins, directions = plucker.to_origins(lines)
        camera = _camera(camera, len(lines))
        viewpoint = None
        if derived:
            viewpoint = _viewpoints(origins, directions, camera)
            origins = _feet(origins, directions, viewpoint)
        return cls(origins, directions, lines, camera, viewpoint)

    @property
    def points_derived(self) -> bool:
        """The origins are not observation points (Plücker input): see ``viewpoint``."""
        return self.viewpoint is not None

    def viewpoint_distance2(self) -> np.ndarray | None:
        """(N,): squared distance from each ray's ``viewpoint`` to it (to its derived
        origin), or None when the origins are observation points."""
        if self.viewpoint is None:
            return None
        w = self.origins - self.viewpoint
        return np.einsum("ij,ij->i", w, w)

    def front_slack(self) -> float | None:
        """How far behind a derived point a meeting point must lie to count as behind the
        camera (cheirality) whichever point of the ray observed it, None for observation
        points: :func:`front_slack` of :meth:`viewpoint_distance2`."""
        return front_slack(self.viewpoint_distance2())

    def __len__(self) -> int:
        return len(self.plucker)

    def subset(self, index) -> "RaySet":
        """The rays selected by ``index`` (boolean mask or integer array)."""
        cam = None if self.camera is None else self.camera[index]
        viewpoint = None if self.viewpoint is None else self.viewpoint[index]
        return RaySet(self.origins[index], self.directions[index], self.plucker[index], cam,
                      viewpoint)

    def with_camera(self, camera) -> "RaySet":
        """The same rays with camera numbers ``camera`` (N,); derived points are derived
        again, from each camera's own viewpoint."""
        if self.viewpoint is not None:
            return RaySet.from_plucker(self.plucker, camera)
        return RaySet(self.origins, self.directions, self.plucker,
                      _camera(camera, len(self)), self.viewpoint)

    def transformed(self, R_b_a, t_b_a) -> "RaySet":
        """The same rays expressed in frame b, given ``X_b = R_b_a @ X_a + t_b_a``: these rays
        themselves for the identity (a non-central class's canonical frame; moving a million
        rays by it took 0.3 s of a default estimate)."""
        R_b_a = np.asarray(R_b_a, dtype=float)
        t_b_a = np.asarray(t_b_a, dtype=float)
        if np.array_equal(R_b_a, np.eye(3)) and not t_b_a.any():
            return self
        viewpoint = None if self.viewpoint is None else self.viewpoint @ R_b_a.T + t_b_a
        return RaySet(self.origins @ R_b_a.T + t_b_a, self.directions @ R_b_a.T,
                      plucker.transform(self.plucker, R_b_a, t_b_a), self.camera, viewpoint)


#: A camera whose rays are given as lines is assumed to observe them within this many times
#: the largest distance of its rays from its viewpoint (a rig's cameras, a push-broom's sensor).
FRONT_SLACK_FACTOR = 2.0


def front_slack(q) -> float | None:
    """For squared distances q (N,) from a view's viewpoint to its rays (or None): the depth
    behind a derived point (the foot from the viewpoint) beyond which a point is behind the
    camera wherever it observed the ray, ``FRONT_SLACK_FACTOR * sqrt(max q)`` (0 for a
    central view: its viewpoint is its centre); None for observation points. The true
    observation point o is at ``|o - c|^2 = q + s^2`` from the viewpoint c, so the shift s along
    the ray is within ``|o - c|``."""
    if q is None:
        return None
    return FRONT_SLACK_FACTOR * float(np.sqrt(np.max(q))) if len(q) else 0.0


def nearest_point(origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The point nearest N lines (points ``origins``, directions ``directions``, (N, 3)) in
    the least-squares sense, ``argmin_c sum_i |(I - u_i u_i^T)(c - o_i)|^2`` with unit u_i;
    along directions the lines do not fix (all parallel, or parallel to one plane) the
    minimum-norm solution about the origins' mean. Shape (3,)."""
    u = directions / np.linalg.norm(directions, axis=1)[:, None]
    centre = origins.mean(axis=0) if len(origins) else np.zeros(3)
    w = origins - centre
    P = len(u) * np.eye(3) - u.T @ u                     # sum of I - u u^T
    rhs = w.sum(axis=0) - u.T @ np.einsum("ij,ij->i", u, w)
    c, *_ = np.linalg.lstsq(P, rhs, rcond=1e-9)
    return centre + c


def _viewpoints(origins, directions, camera) -> np.ndarray:
    """Each ray's viewpoint, (N, 3): :func:`nearest_point` of the rays of its camera (of all
    rays without camera numbers)."""
    if camera is None or len(camera) == 0:
        return np.broadcast_to(nearest_point(origins, directions), origins.shape).copy()
    out = np.empty_like(origins)
    for cam in np.unique(camera):      # a loop over a rig's few cameras, not over rays
        rows = camera == cam
        out[rows] = nearest_point(origins[rows], directions[rows])
    return out


def _feet(origins, directions, points):
    """The foot of the perpendicular from ``points`` (N, 3) on each line, (N, 3)."""
    u = directions / np.linalg.norm(directions, axis=1)[:, None]
    along = np.einsum("ij,ij->i", points - origins, u)
    return origins + along[:, None] * u


def _camera(camera, n: int):
    if camera is None:
        return None
    camera = np.asarray(camera)
    if camera.shape != (n,):
        raise ValueError(f"Expected `camera` to have shape ({n},), got {camera.shape}")
    return camera.astype(np.int64, copy=False)


@dataclass(frozen=True, eq=False)
class Pose:
    """Relative pose of view 2 with respect to view 1: ``X_2 = R_2_1 @ X_1 + t_2_1``.

    ``t_2_1`` is in file units; when its scale is undetermined, the member of its family whose
    baseline between the centres has unit length.
    """

    R_2_1: np.ndarray
    t_2_1: np.ndarray

    def __post_init__(self):
        R = np.asarray(self.R_2_1, dtype=float)
        t = np.asarray(self.t_2_1, dtype=float)
        if R.shape != (3, 3) or t.shape != (3,):
            raise ValueError(f"Expected R (3, 3) and t (3,), got {R.shape} and {t.shape}")
        object.__setattr__(self, "R_2_1", R)
        object.__setattr__(self, "t_2_1", t)

    def inverse(self) -> "Pose":
        """The pose of view 1 with respect to view 2."""
        return Pose(self.R_2_1.T, -self.R_2_1.T @ self.t_2_1)

    def to_json(self) -> dict:
        return {"R": self.R_2_1.tolist(), "t": self.t_2_1.tolist()}


@dataclass(frozen=True, eq=False)
class CorrespondenceSet:
    """N ray correspondences: ``view1[i]`` and ``view2[i]`` see the same scene point.

    ``truth`` is the ground-truth pose when the file carries one; ``name`` says where the set
    came from (``file`` or ``file:/group``), for messages and batch records.
    """

    view1: RaySet
    view2: RaySet
    truth: Pose | None = None
    name: str = field(default="")

    def __post_init__(self):
        if len(self.view1) != len(self.view2):
            raise ValueError(
                f"views of unequal length: view1 has {len(self.view1)} rays, "
                f"view2 has {len(self.view2)}")

    def __len__(self) -> int:
        return len(self.view1)

    def subset(self, index) -> "CorrespondenceSet":
        return CorrespondenceSet(self.view1.subset(index), self.view2.subset(index),
                                 self.truth, self.name)
