"""A camera in its body frame: the :class:`Pinhole` sub-camera (radial distortion, or one row
of pixels), the :class:`_Model` base of every physical model, and the block-wise inverse
problem and rejection sampling that every model shares."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry import _SUPPORT_TOL, _rotate, _unit


# ---------------------------------------------------------------------------------------------
# Sub-cameras: a 2-D pinhole with radial distortion, a 1-D pinhole (one row of pixels)
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Pinhole:
    """A pinhole camera with radial distortion, placed in a body frame.

    Parameters
    ----------
    center : ndarray, shape (3,)
        Optical centre, body frame.
    R_cam_b : ndarray, shape (3, 3)
        Rotation from body to camera coordinates (camera looks along its +Z).
    f : float
        Focal length in pixels; the image is ``width`` x ``height`` pixels, principal point at
        its centre.
    k1, k2 : float
        Radial distortion ``x_d = x (1 + k1 r^2 + k2 r^4)`` on normalised coordinates.
    rows : int
        2 for an ordinary camera; 1 for a line camera, whose rays lie in its plane
        ``y_cam = 0`` (the body's plane through the centre with normal ``R_cam_b[1]``).
    """

    center: np.ndarray
    R_cam_b: np.ndarray = field(default_factory=lambda: np.eye(3))
    f: float = 500.0
    k1: float = -0.15
    k2: float = 0.02
    width: int = 640
    height: int = 480
    rows: int = 2
    depth: tuple = (2.0, 10.0)

    def _distort(self, r):
        r2 = r * r
        return r * (1.0 + self.k1 * r2 + self.k2 * r2 * r2)

    def _undistort(self, rd):
        # Newton on r (1 + k1 r^2 + k2 r^4) = rd from r = rd: quadratic convergence where the
        # distortion is monotone (r < _r_max), which the image is kept within.
        r = rd.copy()
        for _ in range(12):
            r2 = r * r
            g = r * (1.0 + self.k1 * r2 + self.k2 * r2 * r2) - rd
            dg = 1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2 * r2
            r = r - g / dg
        return r

    def _r_max(self):
        """Normalised radius up to which the distortion is clearly monotone: the first root of
        d(r_d)/dr = 1 + 3 k1 r^2 + 5 k2 r^4 = 0.1 (a quadratic in r^2); inf if none."""
        u = [x.real for x in np.roots([5.0 * self.k2, 3.0 * self.k1, 0.9])
             if abs(x.imag) < 1e-12 and x.real > 0]
        return float(np.sqrt(min(u))) if u else np.inf

    def project(self, points_b):
        """Pixels ``(N, 2)`` of body points and whether each is in the image (and in front)."""
        X = _rotate(points_b - self.center, self.R_cam_b)
        z = X[:, 2]
        safe = np.where(z > 0, z, 1.0)
        x, y = X[:, 0] / safe, X[:, 1] / safe
        r = np.hypot(x, y)
        scale = np.where(r > 0, self._distort(r) / np.where(r > 0, r, 1.0), 1.0)
        u = self.f * x * scale + self.width / 2
        v = self.f * y * scale + self.height / 2
        ok = (z > 0) & (r < self._r_max()) & (u >= 0) & (u <= self.width)
        if self.rows == 2:
            ok &= (v >= 0) & (v <= self.height)
        else:
            ok &= np.abs(X[:, 1]) <= _SUPPORT_TOL * np.maximum(np.linalg.norm(X, axis=1), 1.0)
        return np.column_stack([u, v]), ok

    def rays_from_pixels(self, pixels):
        """Unit ray directions (body frame) of pixels ``(N, 2)``."""
        xd = (pixels[:, 0] - self.width / 2) / self.f
        yd = (pixels[:, 1] - self.height / 2) / self.f if self.rows == 2 else 0.0 * xd
        rd = np.hypot(xd, yd)
        r = self._undistort(rd)
        s = np.where(rd > 0, r / np.where(rd > 0, rd, 1.0), 1.0)
        d_cam = np.column_stack([xd * s, yd * s, np.ones_like(xd)])
        return _unit(d_cam @ self.R_cam_b)

    def through(self, points_b):
        """Origins, directions and visibility of the rays through body points."""
        _, ok = self.project(points_b)
        d = points_b - self.center
        return np.broadcast_to(self.center, d.shape).copy(), d, ok

    def scene(self, n, rng):
        """n body points in front of the camera: a uniform pixel at a uniform depth."""
        u = rng.uniform(0, self.width, n)
        v = rng.uniform(0, self.height, n) if self.rows == 2 else np.full(n, self.height / 2)
        d = self.rays_from_pixels(np.column_stack([u, v]))
        z = rng.uniform(*self.depth, n)
        d_cam = _rotate(d, self.R_cam_b)
        return self.center + d * (z / d_cam[:, 2])[:, None]


def _line_camera(center, R_cam_b=np.eye(3)):
    """A 1-D pinhole (one row of 640 pixels, 90 deg field of view, no distortion)."""
    return Pinhole(np.asarray(center, float), np.asarray(R_cam_b, float), f=320.0, k1=0.0,
                   k2=0.0, width=640, height=1, rows=1)


# ---------------------------------------------------------------------------------------------
# Models: each maps body points to rays (the inverse problem) and samples its scene
# ---------------------------------------------------------------------------------------------

class _Model:
    """A camera in its body frame. Subclasses define ``through``, ``scene``, ``primitives``."""

    name = ""          # the class it simulates
    model = ""         # the physical model
    n_cameras = 1      # sub-cameras of a rig
    support_dim = 3    # 3: sees a 3-D region; 2: a plane; 1: a line
    depth = 5.0        # a typical scene distance (sets baselines)
    R_c_b = np.eye(3)  # canonical frame of the class, X_c = R_c_b X_b + t_c_b
    t_c_b = np.zeros(3)
    look = np.array([0.0, 0.0, 1.0])  # the main viewing direction, seen from viewpoint()

    def through(self, points_b, cam):
        """Rays of sub-cameras ``cam`` (N,) through body points (N, 3): origins (N, 3),
        directions (N, 3), visible (N,) bool (invalid rows hold arbitrary finite values)."""
        raise NotImplementedError

    def choose(self, points_b, rng):
        """A sub-camera per point, drawn among those that see it (0 for one camera)."""
        n = len(points_b)
        if self.n_cameras == 1:
            return np.zeros(n, dtype=np.int64)
        seen = np.column_stack([_through(self, points_b, np.full(n, k))[2]
                                for k in range(self.n_cameras)])
        score = rng.random((n, self.n_cameras)) * seen
        return np.argmax(score, axis=1)

    def scene(self, n, rng):
        """n candidate scene points (body frame) in the region the camera is meant to see."""
        raise NotImplementedError

    def viewpoint(self):
        return np.zeros(3)

    def primitives(self) -> dict:
        raise NotImplementedError


# Points per block of the inverse problems: the iterative solvers touch each array dozens of
# times, and blocks that stay in cache run several times faster than one pass over 1e5 rows.
_BLOCK = 4096


def _through(body, points_b, cam):
    """``body.through`` block by block (a loop over blocks of rays, not over rays)."""
    if len(points_b) <= _BLOCK:
        return body.through(points_b, cam)
    parts = [body.through(points_b[i:i + _BLOCK], cam[i:i + _BLOCK])
             for i in range(0, len(points_b), _BLOCK)]
    return tuple(np.concatenate(p) for p in zip(*parts))


def _batch_size(missing, drawn, kept):
    """Candidates to draw for ``missing`` more points, from the share kept so far (rejection
    sampling: draw a little more than the expected need, at least 64)."""
    share = max(kept / drawn, 0.02) if drawn else 0.5
    return max(int(1.2 * missing / share) + 16, 64)


def _rejection_sample(n, draw, max_rounds):
    """Draw candidates in rounds until ``n`` are kept (rejection sampling).

    Parameters
    ----------
    n : int
        Candidates to keep.
    draw : callable
        ``draw(round_, m) -> (arrays, ok)``: ``m`` candidates as a tuple of arrays of length
        ``m`` (points, origins, directions, sub-cameras, ...; any frame) and the bool mask
        ``ok`` (m,) of those kept. Called with the round's index and a batch size from
        :func:`_batch_size`; every random draw happens inside it, in its order.
    max_rounds : int
        Rounds before giving up.

    Returns
    -------
    count : int
        Candidates kept (``< n`` when the rounds ran out: the caller's error).
    arrays : tuple of ndarray
        The kept rows of each array, in the order drawn, cut to ``n``.
    """
    got, count, drawn = [], 0, 0
    for round_ in range(max_rounds):
        if count >= n:
            break
        m = _batch_size(n - count, drawn, count)
        drawn += m
        arrays, ok = draw(round_, m)
        got.append(tuple(a[ok] for a in arrays))
        count += int(ok.sum())
    return count, tuple(np.concatenate(parts)[:n] for parts in zip(*got))
