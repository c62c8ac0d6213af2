"""Degenerate cameras (Table 1's 1-D classes): one ray, line cameras and rigs of them, a
pinhole plus line cameras."""

from __future__ import annotations

import numpy as np

from .body import Pinhole, _Model, _line_camera, _through
from .geometry import _SUPPORT_TOL, _line, _points_of


class _SingleRay(_Model):
    """One ray: the body +Z axis."""

    name, model, support_dim = "single_ray", "single_ray", 1

    def through(self, points_b, cam):
        o = np.zeros_like(points_b)
        d = np.broadcast_to([0.0, 0.0, 1.0], points_b.shape).copy()
        z = points_b[:, 2]
        ok = (z > 0) & (np.hypot(points_b[:, 0], points_b[:, 1]) <= _SUPPORT_TOL * np.abs(z))
        return o, d, ok

    def scene(self, n, rng):
        return np.column_stack([np.zeros(n), np.zeros(n), rng.uniform(2.0, 10.0, n)])

    def primitives(self):
        return _points_of({"ray": {"point": np.zeros(3), "direction": np.array([0, 0, 1.0])}},
                          lines=[_line(np.zeros(3), [0, 0, 1])])


class _LineRig(_Model):
    """Line cameras (1-D pinholes) in the body plane Y = 0, and optionally an ordinary pinhole
    at the origin (camera 0): central_1d (one line camera), non_central_1d (several, centres
    in the plane), central_plus_1d (the pinhole and line cameras: rays through the origin or in
    the plane)."""

    support_dim = 2

    def __init__(self, line_centers, name, model, with_pinhole=False):
        self.lines = [_line_camera(c) for c in line_centers]
        self.pinhole = Pinhole(np.zeros(3)) if with_pinhole else None
        self.subs = ([self.pinhole] if with_pinhole else []) + self.lines
        self.centers = np.array([s.center for s in self.subs])
        self.n_cameras = len(self.subs)
        self.name, self.model = name, model
        if with_pinhole:
            self.support_dim = 3

    def through(self, points_b, cam):
        c = self.centers[cam]
        ok = np.zeros(len(points_b), bool)
        for k, sub in enumerate(self.subs):
            sel = cam == k
            if sel.any():
                ok[sel] = sub.project(points_b[sel])[1]
        return c, points_b - c, ok

    def choose(self, points_b, rng):
        if self.pinhole is None:
            return super().choose(points_b, rng)
        # Points of the plane go to a line camera that sees them, the others to the pinhole.
        seen = np.column_stack([_through(self, points_b, np.full(len(points_b), k))[2]
                                for k in range(1, self.n_cameras)])
        score = rng.random(seen.shape) * seen
        return np.where(seen.any(axis=1), 1 + np.argmax(score, axis=1), 0)

    def scene(self, n, rng):
        if self.pinhole is None:
            k = rng.integers(0, len(self.lines), n)
            pts = np.empty((n, 3))
            for j, sub in enumerate(self.lines):
                pts[k == j] = sub.scene(int((k == j).sum()), rng)
            return pts
        in_plane = rng.random(n) < 0.5
        pts = self.pinhole.scene(n, rng)
        pts[in_plane, 1] = 0.0    # the plane Y = 0, inside the line cameras' view
        return pts

    def primitives(self):
        plane = {"point": np.zeros(3), "normal": np.array([0.0, 1.0, 0.0])}
        # Three lines of the plane, not concurrent, meet every ray of the plane (Table 1).
        in_plane = [_line([0, 0, 0], [1, 0, 0]), _line([0, 0, 0], [0, 0, 1]),
                    _line([1, 0, 0], [-1, 0, 1])]
        if self.name == "central_1d":
            return _points_of({"center": self.centers[0], "plane": plane},
                              lines=[_line([0, 0, 1], [1, 0, 0])], points=[[0, 0, 0, 1]])
        if self.name == "central_plus_1d":
            return _points_of({"center": np.zeros(3), "plane": plane, "centers": self.centers},
                              lines=in_plane[:2])
        return _points_of({"plane": plane, "centers": self.centers}, lines=in_plane)
