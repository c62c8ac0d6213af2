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

    Build one with :meth:`from_origins` or :meth:`from_plucker`; each keeps the arrays it was
    given bit for bit (so a file written in the form it was read in round-trips exactly) and
    derives the other form once.
    """

    origins: np.ndarray
    directions: np.ndarray
    plucker: np.ndarray
    camera: np.ndarray | None = None

    @classmethod
    def from_origins(cls, origins, directions, camera=None) -> "RaySet":
        origins = np.ascontiguousarray(origins, dtype=float)
        directions = np.ascontiguousarray(directions, dtype=float)
        return cls(origins, directions, plucker.from_origins(origins, directions),
                   _camera(camera, len(origins)))

    @classmethod
    def from_plucker(cls, lines, camera=None) -> "RaySet":
        lines = np.ascontiguousarray(lines, dtype=float)
        origins, directions = plucker.to_origins(lines)
        return cls(origins, directions, lines, _camera(camera, len(lines)))

    def __len__(self) -> int:
        return len(self.plucker)

    def subset(self, index) -> "RaySet":
        """The rays selected by ``index`` (boolean mask or integer array)."""
        cam = None if self.camera is None else self.camera[index]
        return RaySet(self.origins[index], self.directions[index], self.plucker[index], cam)

    def transformed(self, R_b_a, t_b_a) -> "RaySet":
        """The same rays expressed in frame b, given ``X_b = R_b_a @ X_a + t_b_a``."""
        R_b_a = np.asarray(R_b_a, dtype=float)
        t_b_a = np.asarray(t_b_a, dtype=float)
        return RaySet(self.origins @ R_b_a.T + t_b_a, self.directions @ R_b_a.T,
                      plucker.transform(self.plucker, R_b_a, t_b_a), self.camera)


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

    ``t_2_1`` is in file units, or a unit vector when its scale is undetermined.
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
