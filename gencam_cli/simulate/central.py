"""Models built from pinholes: the pinhole, the orthographic camera, rigs (stereo: axial;
a ring of pinholes: non-central)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import InputError
from .body import Pinhole, _Model
from .geometry import _line, _points_of, _unit


class _PinholeModel(_Model):
    name, model = "central", "pinhole"

    def __init__(self, **options):
        self.cam = Pinhole(np.zeros(3), **options)

    def through(self, points_b, cam):
        return self.cam.through(points_b)

    def scene(self, n, rng):
        return self.cam.scene(n, rng)

    def primitives(self):
        return _points_of({"center": np.zeros(3)}, points=[[0, 0, 0, 1]])


class _Orthographic(_Model):
    """Orthographic camera: rays parallel to +Z, origins on the image plane Z = 0."""

    name, model = "central_infinite", "orthographic"

    def __init__(self, half_width=3.0, depth=(2.0, 10.0)):
        self.half_width, self.depth_range = half_width, depth

    def through(self, points_b, cam):
        o = points_b * np.array([1.0, 1.0, 0.0])
        d = np.broadcast_to([0.0, 0.0, 1.0], points_b.shape).copy()
        ok = ((points_b[:, 2] > 0.5) & (np.abs(points_b[:, 0]) <= self.half_width)
              & (np.abs(points_b[:, 1]) <= self.half_width))
        return o, d, ok

    def scene(self, n, rng):
        xy = rng.uniform(-self.half_width, self.half_width, (n, 2))
        return np.column_stack([xy, rng.uniform(*self.depth_range, n)])

    def viewpoint(self):
        return np.array([0.0, 0.0, -2.0])

    def primitives(self):
        return _points_of({"direction": np.array([0.0, 0.0, 1.0])}, points=[[0, 0, 1, 0]])


class _Rig(_Model):
    """Pinholes rigidly mounted together; ``axial`` if their centres are collinear."""

    def __init__(self, centers, rotations, name, model, R_c_b=np.eye(3), t_c_b=np.zeros(3)):
        self.cams = [Pinhole(np.asarray(c, float), np.asarray(R, float))
                     for c, R in zip(centers, rotations)]
        self.centers = np.array(centers, float)
        self.n_cameras = len(self.cams)
        self.name, self.model = name, model
        self.R_c_b, self.t_c_b = np.asarray(R_c_b, float), np.asarray(t_c_b, float)

    def through(self, points_b, cam):
        c = self.centers[cam]
        d = points_b - c
        ok = np.zeros(len(points_b), bool)
        for k, sub in enumerate(self.cams):  # a loop over sub-cameras, not rays
            sel = cam == k
            if sel.any():
                ok[sel] = sub.project(points_b[sel])[1]
        return c, d, ok

    def scene(self, n, rng):
        k = rng.integers(0, self.n_cameras, n)
        pts = np.empty((n, 3))
        for j, sub in enumerate(self.cams):
            sel = k == j
            pts[sel] = sub.scene(int(sel.sum()), rng)
        return pts

    def viewpoint(self):
        return self.centers.mean(axis=0)

    def primitives(self):
        prims = {"centers": self.centers.copy()}
        if self.name == "axial":
            p, u = self.centers[0], _unit(self.centers[-1] - self.centers[0])
            return _points_of({**prims, "axis": {"point": p, "direction": u}},
                              lines=[_line(p, u)])
        return _points_of(prims)


def _stereo(n_cameras=2, baseline=0.3):
    """Pinholes with collinear centres on the body X axis, all looking along +Z."""
    if n_cameras < 2:
        raise InputError(f"a stereo rig needs at least 2 cameras, got n_cameras={n_cameras}")
    xs = np.linspace(-baseline / 2, baseline / 2, n_cameras)
    centers = np.column_stack([xs, np.zeros(n_cameras), np.zeros(n_cameras)])
    # Canonical frame of the axial class: the axis (body X) on Z.
    R_c_b = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    return _Rig(centers, [np.eye(3)] * n_cameras, "axial", "stereo", R_c_b)


def _non_central_rig(n_cameras=3, radius=0.3):
    """Pinholes with non-collinear centres on a tilted circle, each turned a little outwards."""
    if n_cameras < 3:
        raise InputError(f"a non-central rig needs at least 3 cameras (non-collinear centres), "
                         f"got n_cameras={n_cameras}")
    phi = 2 * np.pi * np.arange(n_cameras) / n_cameras
    centers = np.column_stack([radius * np.cos(phi), radius * np.sin(phi),
                               0.3 * radius * np.sin(2 * phi + 0.5)])
    rotations = [Rotation.from_rotvec([-0.15 * np.sin(p), 0.15 * np.cos(p), 0]).as_matrix()
                 for p in phi]
    return _Rig(centers, rotations, "non_central", "rig")
