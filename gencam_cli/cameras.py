"""Camera models: pixel -> ray in the camera frame, and point -> pixel for round trips.

Every model has the same two methods, vectorised over N pixels or points:

``unproject(uv)``
    pixels ``uv`` (N, 2) -> ``(origins, directions)``, each (N, 3), in the camera frame;
    directions have unit length; central models give origins at the centre (0, 0, 0).
``project(points)``
    points (N, 3) in the camera frame -> pixels (N, 2): the pixel whose ray passes through
    each point (for central models any point of the bearing's ray will do).

A pixel the model cannot turn into a ray (outside the field where the distortion can be
inverted, outside a ray table, beyond a fold of the distortion) raises
:class:`OutsideFieldError` carrying the rows at fault; the caller adds the file and camera.

Pixel coordinates are those of the calibration (OpenCV and Kalibr: the centre of the first
pixel at (0, 0); COLMAP: its corner at (0, 0)); camera frames are x right, y down, z forward
(the optical axis), in the units of the calibration's translations.

Models (``MODELS`` maps the names used in calibration files of the gencam format to them):

- :class:`OpenCVPinhole`: pinhole with OpenCV's distortion (k1, k2, p1, p2, k3, k4, k5, k6,
  s1..s4, tau_x, tau_y: radial, rational, tangential, thin prism, tilted sensor);
- :class:`KannalaBrandt`: OpenCV fisheye / Kalibr pinhole-equi (k1..k4);
- :class:`UnifiedOmni`: Mei's unified model (xi) with radial-tangential distortion (Kalibr
  omni-radtan, OpenCV's omnidir);
- :class:`DoubleSphere`: Usenko et al.'s double sphere (xi, alpha) (Kalibr ds-none);
- :class:`Orthographic`: telecentric, every ray parallel to z (central_infinite);
- :class:`PushBroom`: a linear push-broom line camera (x_slit_infinite);
- :class:`RayTable`: the paper's general camera, an origin and a direction for each pixel of a
  grid, interpolated bilinearly between grid pixels.
"""

from __future__ import annotations

import numpy as np

#: Undistortion stops when the distortion model maps the estimate to the measured normalised
#: point within this max-norm (normalised image units, ~1e-10 px at a 500 px focal length);
#: float64 evaluation of the model is exact to ~1e-16, so the tolerance is reached in a few
#: Newton steps wherever the model is invertible.
UNDISTORT_TOL = 1e-13

#: A point is reached by a ray table's ray when its distance from the interpolated ray is at
#: most this fraction of its distance from the ray's origin (1e-9 rad, far below any pixel).
PROJECT_TOL = 1e-9

#: Newton steps before a pixel is declared outside the model's field.
UNDISTORT_MAX_ITER = 50

# Forward-difference step for the 2 x 2 Jacobian of a distortion model (normalised units):
# truncation and rounding errors are both ~1e-8 relative at h = 1e-8. Newton's fixed point is
# set by the residual, which is evaluated exactly; a Jacobian good to 1e-8 only slows
# convergence to a contraction factor of ~1e-8 per step, and costs two model evaluations
# (the residual's is reused) instead of four.
_JACOBIAN_STEP = 1e-8


class OutsideFieldError(ValueError):
    """Pixels a model cannot turn into rays; ``rows`` are their indices in the input."""

    def __init__(self, message: str, rows: np.ndarray):
        super().__init__(message)
        self.rows = np.asarray(rows)


def _as_points(a, width: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"Expected `{name}` to have shape (N, {width}), got {a.shape}")
    return a


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _raise_outside(valid: np.ndarray, why: str) -> None:
    if not np.all(valid):
        rows = np.flatnonzero(~valid)
        raise OutsideFieldError(f"outside the model's valid field ({why})", rows)


def _check_positive(**values) -> None:
    for name, value in values.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value}")


# --------------------------------------------------------------------------------------------
# Intrinsic matrix


class _Intrinsics:
    """The affine map from normalised image coordinates to pixels: ``uv = K @ (x, y, 1)``."""

    def __init__(self, K):
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise ValueError(f"Expected K to be a finite 3 x 3 matrix, got shape {K.shape}")
        if K[1, 0] != 0 or np.any(K[2] != (0, 0, 1)):
            raise ValueError("K must be upper triangular with last row (0, 0, 1)")
        _check_positive(fx=K[0, 0], fy=K[1, 1])
        self.K = K

    def to_normalised(self, uv: np.ndarray) -> np.ndarray:
        (fx, s, cx), (_, fy, cy) = self.K[0], self.K[1]
        y = (uv[:, 1] - cy) / fy
        return np.stack([(uv[:, 0] - cx - s * y) / fx, y], axis=1)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        (fx, s, cx), (_, fy, cy) = self.K[0], self.K[1]
        return np.stack([fx * xy[:, 0] + s * xy[:, 1] + cx, fy * xy[:, 1] + cy], axis=1)


# --------------------------------------------------------------------------------------------
# Vectorised inversion of a 2-D distortion map


def _jacobian_2d(distort, xy: np.ndarray, at: np.ndarray | None = None) -> np.ndarray:
    """(N, 2, 2) Jacobian of ``distort`` at ``xy`` by forward differences (``at``: the values
    ``distort(xy)`` if already known)."""
    at = distort(xy) if at is None else at
    J = np.empty((len(xy), 2, 2))
    for k in range(2):
        step = np.zeros(2)
        step[k] = _JACOBIAN_STEP
        J[:, :, k] = (distort(xy + step) - at) / _JACOBIAN_STEP
    return J


def _det(J: np.ndarray) -> np.ndarray:
    return J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]


def invert_distortion(distort, target: np.ndarray, start: np.ndarray | None = None):
    """Solve ``distort(xy) = target`` for every row by damped Newton steps.

    Parameters
    ----------
    distort : callable
        (N, 2) -> (N, 2) normalised undistorted -> distorted coordinates, vectorised.
    target : ndarray, shape (N, 2)
        Measured (distorted) normalised coordinates.
    start : ndarray, shape (N, 2), optional
        First estimate (default: ``target``, the undistorted guess).

    Returns
    -------
    xy : ndarray, shape (N, 2)
        The undistorted coordinates.
    converged : ndarray of bool, shape (N,)
        Rows whose residual fell below :data:`UNDISTORT_TOL` with a Jacobian of positive
        determinant there (the model is locally invertible and keeps orientation, so the
        solution is on the branch the calibration describes, not beyond a fold).
    """
    xy = np.array(target if start is None else start, dtype=float)
    residual = distort(xy) - target
    size = np.abs(residual).max(axis=1)
    active = size > UNDISTORT_TOL
    det_last = np.full(len(xy), np.nan)      # det J at each row's last Newton step
    for _ in range(UNDISTORT_MAX_ITER):
        if not active.any():
            break
        idx = np.flatnonzero(active)
        J = _jacobian_2d(distort, xy[idx], residual[idx] + target[idx])
        step, ok, det_last[idx] = _newton_steps(J, residual[idx])
        trial, new, new_size, worse = _backtrack(distort, xy[idx], step, target[idx], size[idx])
        better = ~worse                                  # rows still worse keep their estimate
        xy[idx[better]], residual[idx[better]] = trial[better], new[better]
        size[idx[better]] = new_size[better]
        active[idx] = better & ok & (new_size > UNDISTORT_TOL)
    # Rows that never stepped (no distortion there) get their Jacobian now; the others keep
    # the one of their last step, one converging Newton step from the solution: its sign.
    fresh = np.flatnonzero(np.isnan(det_last))
    if len(fresh):
        det_last[fresh] = _det(_jacobian_2d(distort, xy[fresh]))
    return xy, (size <= UNDISTORT_TOL) & (det_last > 0)


def _newton_steps(J: np.ndarray, r: np.ndarray):
    """Newton steps ``-J^-1 r`` (M, 2) by Cramer's rule for Jacobians J (M, 2, 2) and residuals
    r (M, 2) of normalised coordinates; also ``ok`` (M,), false where ``|det J| <= 1e-300``
    (those rows get a zero step), and det J (M,)."""
    det = _det(J)
    ok = np.abs(det) > 1e-300
    safe = np.where(ok, det, 1.0)
    step = -np.stack([J[:, 1, 1] * r[:, 0] - J[:, 0, 1] * r[:, 1],
                      J[:, 0, 0] * r[:, 1] - J[:, 1, 0] * r[:, 0]], axis=1) / safe[:, None]
    step[~ok] = 0.0
    return step, ok, det


def _backtrack(distort, xy: np.ndarray, step: np.ndarray, target: np.ndarray,
               size: np.ndarray):
    """Take ``xy + step`` (M, 2), halving the step (up to 30 times) of rows whose residual's
    largest component would exceed ``size`` (M,): strong distortion far from the centre makes
    the full step overshoot. Returns the trial points, their residuals ``distort(trial) -
    target`` and sizes, and the rows still worse (which the caller leaves where they were)."""
    trial = xy + step
    new = distort(trial) - target
    new_size = np.abs(new).max(axis=1)
    worse = new_size > size
    scale = 1.0
    for _ in range(30):                                  # only the rows that got worse
        if not worse.any():
            break
        scale *= 0.5
        w = np.flatnonzero(worse)
        trial[w] = xy[w] + scale * step[w]
        new[w] = distort(trial[w]) - target[w]
        new_size[w] = np.abs(new[w]).max(axis=1)
        worse[w] = new_size[w] > size[w]
    return trial, new, new_size, worse


def _first_fold(radius_map, r_end: float) -> float:
    """The smallest radius in (0, r_end] at which ``radius_map`` (vectorised, monotone near 0)
    stops increasing: the edge of the field where a radial distortion is invertible; r_end if
    it never does. Found on a grid of 20,001 radii: a fold between two grid radii is placed at
    the first of them, so the field is never over-stated by more than one grid step."""
    r = np.linspace(0.0, r_end, 20_001)
    increasing = np.diff(radius_map(r)) > 0
    if increasing.all():
        return r_end
    return float(r[np.argmin(increasing)])


# --------------------------------------------------------------------------------------------
# OpenCV pinhole


def tilt_matrix(tau_x: float, tau_y: float) -> np.ndarray:
    """OpenCV's tilted-sensor projection matrix (``computeTiltProjectionMatrix``)."""
    cx, sx, cy, sy = np.cos(tau_x), np.sin(tau_x), np.cos(tau_y), np.sin(tau_y)
    rot_x = np.array([[1, 0, 0], [0, cx, sx], [0, -sx, cx]])
    rot_y = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]])
    rot = rot_y @ rot_x
    proj_z = np.array([[rot[2, 2], 0, -rot[0, 2]], [0, rot[2, 2], -rot[1, 2]], [0, 0, 1]])
    return proj_z @ rot


#: Names of OpenCV's distortion coefficients, in the order of its distCoeffs vector.
OPENCV_COEFFS = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6",
                 "s1", "s2", "s3", "s4", "tau_x", "tau_y")


class OpenCVPinhole:
    """Pinhole with OpenCV's distortion (``cv::projectPoints`` / ``cv::undistortPoints``).

    Parameters
    ----------
    K : array_like, shape (3, 3)
        Intrinsic matrix (pixels).
    dist : array_like, length 0, 4, 5, 8, 12 or 14
        ``k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3, s4[, tau_x, tau_y]]]]``.

    The field is the disc inside the first fold of the radial profile (a strong barrel
    distortion maps large radii back inwards) and, within it, where the full map (tangential,
    thin prism, tilt included) keeps a Jacobian of positive determinant.
    """

    name = "opencv_pinhole"
    central = True

    def __init__(self, K, dist=()):
        self.intrinsics = _Intrinsics(K)
        dist = np.asarray(dist, dtype=float).ravel()
        if len(dist) not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise ValueError(f"distortion must have 0, 4, 5, 8, 12 or 14 finite coefficients "
                             f"(k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, tau_x, tau_y]]]]), "
                             f"got {len(dist)}")
        self.dist = dist
        self.coeffs = dict(zip(OPENCV_COEFFS, np.concatenate([dist, np.zeros(14 - len(dist))])))
        c = self.coeffs
        self.tilt = tilt_matrix(c["tau_x"], c["tau_y"])
        self.r_max = _first_fold(lambda r: r * self._radial(r * r), 10.0)

    def _radial(self, r2):
        c = self.coeffs
        num = 1 + r2 * (c["k1"] + r2 * (c["k2"] + r2 * c["k3"]))
        den = 1 + r2 * (c["k4"] + r2 * (c["k5"] + r2 * c["k6"]))
        return num / den

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Normalised undistorted (N, 2) -> normalised distorted (N, 2), as OpenCV."""
        c = self.coeffs
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = self._radial(r2)
        xd = (x * radial + 2 * c["p1"] * x * y + c["p2"] * (r2 + 2 * x * x)
              + r2 * (c["s1"] + c["s2"] * r2))
        yd = (y * radial + c["p1"] * (r2 + 2 * y * y) + 2 * c["p2"] * x * y
              + r2 * (c["s3"] + c["s4"] * r2))
        t = self.tilt
        w = t[2, 0] * xd + t[2, 1] * yd + t[2, 2]
        return np.stack([(t[0, 0] * xd + t[0, 1] * yd + t[0, 2]) / w,
                         (t[1, 0] * xd + t[1, 1] * yd + t[1, 2]) / w], axis=1)

    def undistort(self, uv) -> np.ndarray:
        """Pixels (N, 2) -> normalised undistorted coordinates (N, 2) (``x = X / Z``)."""
        target = self.intrinsics.to_normalised(_as_points(uv, 2, "uv"))
        xy, ok = invert_distortion(self.distort, target)
        ok &= np.einsum("ij,ij->i", xy, xy) < self.r_max ** 2
        _raise_outside(ok, f"the distortion cannot be inverted beyond radius "
                           f"{self.r_max:.4g} of the normalised image")
        return xy

    def unproject(self, uv):
        xy = self.undistort(uv)
        d = _unit(np.column_stack([xy, np.ones(len(xy))]))
        return np.zeros_like(d), d

    def project(self, points) -> np.ndarray:
        X = _as_points(points, 3, "points")
        return self.intrinsics.to_pixels(self.distort(X[:, :2] / X[:, 2:3]))

    def to_json(self) -> dict:
        return {"model": self.name, "K": self.intrinsics.K,
                "distortion": dict(zip(OPENCV_COEFFS, self.dist))}


# --------------------------------------------------------------------------------------------
# Kannala-Brandt (OpenCV fisheye)


class KannalaBrandt:
    """OpenCV's fisheye model (Kannala-Brandt, Kalibr pinhole-equi): the angle theta from the
    optical axis maps to the normalised radius ``theta (1 + k1 theta^2 + ... + k4 theta^8)``.

    Parameters
    ----------
    K : array_like, shape (3, 3)
        Intrinsic matrix; ``K[0, 1] / K[0, 0]`` is OpenCV's skew ``alpha``.
    dist : array_like, length 4
        ``k1, k2, k3, k4``.

    The field is ``theta < theta_max``, the first angle (at most pi) where the radius stops
    increasing with theta.
    """

    name = "kannala_brandt"
    central = True

    def __init__(self, K, dist):
        self.intrinsics = _Intrinsics(K)
        dist = np.asarray(dist, dtype=float).ravel()
        if len(dist) != 4 or not np.all(np.isfinite(dist)):
            raise ValueError(f"fisheye distortion needs 4 finite coefficients k1..k4, "
                             f"got {len(dist)}")
        self.k = dist
        self.theta_max = _first_fold(self._theta_d, np.pi)

    def _theta_d(self, theta):
        t2 = theta * theta
        k1, k2, k3, k4 = self.k
        return theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def _dtheta_d(self, theta):
        t2 = theta * theta
        k1, k2, k3, k4 = self.k
        return 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))

    def unproject(self, uv):
        xy = self.intrinsics.to_normalised(_as_points(uv, 2, "uv"))
        theta_d = np.hypot(xy[:, 0], xy[:, 1])
        theta = np.minimum(theta_d, self.theta_max)
        for _ in range(UNDISTORT_MAX_ITER):     # 1-D Newton on a monotone polynomial
            residual = self._theta_d(theta) - theta_d
            if np.all(np.abs(residual) <= UNDISTORT_TOL):
                break
            theta = np.clip(theta - residual / self._dtheta_d(theta), 0.0, self.theta_max)
        ok = (np.abs(self._theta_d(theta) - theta_d) <= UNDISTORT_TOL) & \
            (theta < self.theta_max)
        _raise_outside(ok, f"beyond {np.degrees(self.theta_max):.4g} deg from the axis, "
                           f"where the fisheye polynomial stops increasing")
        scale = np.divide(np.sin(theta), theta_d, out=np.ones_like(theta), where=theta_d > 0)
        d = np.column_stack([xy * scale[:, None], np.cos(theta)])
        return np.zeros_like(d), d

    def project(self, points) -> np.ndarray:
        X = _as_points(points, 3, "points")
        rho = np.hypot(X[:, 0], X[:, 1])
        theta = np.arctan2(rho, X[:, 2])
        scale = np.divide(self._theta_d(theta), rho, out=np.zeros_like(rho), where=rho > 0)
        return self.intrinsics.to_pixels(X[:, :2] * scale[:, None])

    def to_json(self) -> dict:
        return {"model": self.name, "K": self.intrinsics.K,
                "distortion": dict(zip(("k1", "k2", "k3", "k4"), self.k))}


# --------------------------------------------------------------------------------------------
# Unified omnidirectional (Mei) and double sphere


class UnifiedOmni:
    """Mei's unified omnidirectional model: the unit bearing, shifted by ``xi`` along z, is
    projected as a pinhole and distorted with radial-tangential ``k1, k2, p1, p2`` (Kalibr
    omni-radtan, OpenCV ``cv::omnidir``).

    The field: the lifted point must exist (``1 + (1 - xi^2) r^2 >= 0``) and the distortion
    must be invertible there.
    """

    name = "unified_omni"
    central = True

    def __init__(self, K, xi, dist=(0.0, 0.0, 0.0, 0.0)):
        self.xi = float(xi)
        if not (np.isfinite(self.xi) and self.xi >= 0):
            raise ValueError(f"xi must be a number >= 0, got {xi}")
        dist = np.asarray(dist, dtype=float).ravel()
        if len(dist) != 4:
            raise ValueError(f"omni distortion needs 4 coefficients k1, k2, p1, p2, "
                             f"got {len(dist)}")
        self.radtan = OpenCVPinhole(K, dist)

    def unproject(self, uv):
        m = self.radtan.undistort(uv)
        r2 = np.einsum("ij,ij->i", m, m)
        disc = 1 + (1 - self.xi ** 2) * r2
        _raise_outside(disc >= 0, f"radius^2 above 1 / (xi^2 - 1) for xi = {self.xi:.4g}")
        factor = (self.xi + np.sqrt(disc)) / (1 + r2)
        d = np.column_stack([factor[:, None] * m, factor - self.xi])
        return np.zeros_like(d), _unit(d)

    def project(self, points) -> np.ndarray:
        Xs = _unit(_as_points(points, 3, "points"))
        m = Xs[:, :2] / (Xs[:, 2:3] + self.xi)
        return self.radtan.intrinsics.to_pixels(self.radtan.distort(m))

    def to_json(self) -> dict:
        return {"model": self.name, "K": self.radtan.intrinsics.K, "xi": self.xi,
                "distortion": dict(zip(("k1", "k2", "p1", "p2"), self.radtan.dist))}


class DoubleSphere:
    """Usenko, Demmel and Cremers' double sphere model (Kalibr ds-none).

    ``K`` holds fx, fy, cx, cy; ``xi`` shifts the second sphere, ``alpha`` in [0, 1] blends
    the pinhole. The field: ``r^2 <= 1 / (2 alpha - 1)`` when ``alpha > 0.5``.
    """

    name = "double_sphere"
    central = True

    def __init__(self, K, xi, alpha):
        self.intrinsics = _Intrinsics(K)
        self.xi, self.alpha = float(xi), float(alpha)
        if not (np.isfinite(self.xi) and 0 <= self.alpha <= 1):
            raise ValueError(f"double sphere needs a finite xi and 0 <= alpha <= 1, got "
                             f"xi = {xi}, alpha = {alpha}")

    def unproject(self, uv):
        m = self.intrinsics.to_normalised(_as_points(uv, 2, "uv"))
        xi, alpha = self.xi, self.alpha
        r2 = np.einsum("ij,ij->i", m, m)
        inside = 1 - (2 * alpha - 1) * r2
        _raise_outside(inside >= 0, f"radius^2 above 1 / (2 alpha - 1) for alpha = {alpha:.4g}")
        mz = (1 - alpha ** 2 * r2) / (alpha * np.sqrt(inside) + 1 - alpha)
        disc = mz ** 2 + (1 - xi ** 2) * r2
        _raise_outside(disc >= 0, f"no bearing for xi = {xi:.4g}")
        factor = (mz * xi + np.sqrt(disc)) / (mz ** 2 + r2)
        d = np.column_stack([factor[:, None] * m, factor * mz - xi])
        return np.zeros_like(d), _unit(d)

    def project(self, points) -> np.ndarray:
        X = _as_points(points, 3, "points")
        xi, alpha = self.xi, self.alpha
        d1 = np.linalg.norm(X, axis=1)
        zs = xi * d1 + X[:, 2]
        d2 = np.sqrt(X[:, 0] ** 2 + X[:, 1] ** 2 + zs ** 2)
        denom = alpha * d2 + (1 - alpha) * zs
        return self.intrinsics.to_pixels(X[:, :2] / denom[:, None])

    def to_json(self) -> dict:
        return {"model": self.name, "K": self.intrinsics.K, "xi": self.xi,
                "alpha": self.alpha}


# --------------------------------------------------------------------------------------------
# Cameras at infinity: orthographic and push-broom


class Orthographic:
    """Telecentric / orthographic camera: pixel ``(u, v)`` sees the ray parallel to z through
    ``(x, y, 0)`` with ``(u, v, 1) = K @ (x, y, 1)`` (``K`` in pixels per unit length)."""

    name = "orthographic"
    central = False

    def __init__(self, K):
        self.intrinsics = _Intrinsics(K)

    def unproject(self, uv):
        xy = self.intrinsics.to_normalised(_as_points(uv, 2, "uv"))
        o = np.column_stack([xy, np.zeros(len(xy))])
        return o, np.tile([0.0, 0.0, 1.0], (len(xy), 1))

    def project(self, points) -> np.ndarray:
        X = _as_points(points, 3, "points")
        return self.intrinsics.to_pixels(X[:, :2])

    def to_json(self) -> dict:
        return {"model": self.name, "K": self.intrinsics.K}


class PushBroom:
    """Linear push-broom line camera (Gupta and Hartley): image row v is taken with the sensor
    line's centre at ``(v - v0) * velocity``, and column u sees, from there, the direction
    ``((u - cu) / f, 0, 1)`` in the sensor plane y = 0 (the camera does not rotate).

    Parameters
    ----------
    f, cu : float
        Focal length and principal point of the sensor line (pixels).
    velocity : array_like, shape (3,)
        Motion of the centre per image row (file units); its y component must not be 0.
    v0 : float
        Row at which the centre is at the frame's origin.
    """

    name = "push_broom"
    central = False

    def __init__(self, f, cu, velocity, v0=0.0):
        _check_positive(f=f)
        self.f, self.cu, self.v0 = float(f), float(cu), float(v0)
        self.velocity = np.asarray(velocity, dtype=float)
        if self.velocity.shape != (3,) or not np.all(np.isfinite(self.velocity)):
            raise ValueError(f"velocity must be 3 finite numbers, got {velocity}")
        if self.velocity[1] == 0:
            raise ValueError("velocity must leave the sensor plane (a non-zero y component)")

    def unproject(self, uv):
        uv = _as_points(uv, 2, "uv")
        o = (uv[:, 1:2] - self.v0) * self.velocity
        d = np.column_stack([(uv[:, 0] - self.cu) / self.f, np.zeros(len(uv)), np.ones(len(uv))])
        return o, _unit(d)

    def project(self, points) -> np.ndarray:
        X = _as_points(points, 3, "points")
        s = X[:, 1] / self.velocity[1]                  # rows since v0
        local = X - s[:, None] * self.velocity
        return np.column_stack([self.cu + self.f * local[:, 0] / local[:, 2], self.v0 + s])

    def to_json(self) -> dict:
        return {"model": self.name, "f": self.f, "cu": self.cu, "v0": self.v0,
                "velocity": self.velocity}


# --------------------------------------------------------------------------------------------
# The general camera: a ray table


class RayTable:
    """The paper's general camera: an origin and a direction for each pixel of a grid.

    Parameters
    ----------
    origins, directions : array_like, shape (H, W, 3)
        The ray of grid pixel (row i, column j), in the camera (rig) frame. Directions of any
        length > 0; NaN marks a grid pixel without a calibrated ray.
    u, v : array_like, shapes (W,) and (H,), optional
        The pixel coordinates of the grid's columns and rows, strictly increasing (default
        0, 1, 2, ...: every pixel).

    A pixel between grid pixels gets the bilinear interpolation of the four surrounding
    origins and unit directions. Interpolating origins is exact for a common centre (a
    central table stays central) and, in general, as good as the table's origins are
    consistent (points on a common surface, such as a calibration plane, interpolate well).
    A pixel outside the grid, or touching a grid pixel without a ray, is outside the field.
    """

    name = "ray_table"
    central = False

    def __init__(self, origins, directions, u=None, v=None):
        o = np.asarray(origins, dtype=float)
        d = np.asarray(directions, dtype=float)
        if o.ndim != 3 or o.shape[2] != 3 or d.shape != o.shape:
            raise ValueError(f"Expected origins and directions of shape (H, W, 3), got "
                             f"{o.shape} and {d.shape}")
        H, W = o.shape[:2]
        if H < 2 or W < 2:
            raise ValueError(f"a ray table needs at least 2 x 2 grid pixels, got {H} x {W}")
        self.u = np.arange(W, dtype=float) if u is None else np.asarray(u, dtype=float)
        self.v = np.arange(H, dtype=float) if v is None else np.asarray(v, dtype=float)
        for name, grid, n in (("u", self.u, W), ("v", self.v, H)):
            if grid.shape != (n,) or not np.all(np.diff(grid) > 0):
                raise ValueError(f"{name} must hold {n} strictly increasing coordinates")
        length = np.linalg.norm(d, axis=2, keepdims=True)
        if np.any(length[np.isfinite(length)] == 0):
            raise ValueError("a direction of the table has zero length")
        self.origins, self.directions = o, d / length

    def unproject(self, uv):
        uv = _as_points(uv, 2, "uv")
        inside = ((uv[:, 0] >= self.u[0]) & (uv[:, 0] <= self.u[-1])
                  & (uv[:, 1] >= self.v[0]) & (uv[:, 1] <= self.v[-1]))
        _raise_outside(inside, f"outside the table's grid u in [{self.u[0]:g}, "
                               f"{self.u[-1]:g}], v in [{self.v[0]:g}, {self.v[-1]:g}]")
        o, d = self._interpolate(uv)
        ok = np.all(np.isfinite(o), axis=1) & np.all(np.isfinite(d), axis=1)
        _raise_outside(ok, "next to a grid pixel of the table without a ray")
        return o, d

    def _interpolate(self, uv: np.ndarray):
        """Bilinear origins and unit directions (N, 3) at pixels inside the grid (NaN where a
        grid pixel used has no ray)."""
        j = np.clip(np.searchsorted(self.u, uv[:, 0], side="right") - 1, 0, len(self.u) - 2)
        i = np.clip(np.searchsorted(self.v, uv[:, 1], side="right") - 1, 0, len(self.v) - 2)
        a = (uv[:, 0] - self.u[j]) / (self.u[j + 1] - self.u[j])
        b = (uv[:, 1] - self.v[i]) / (self.v[i + 1] - self.v[i])
        weights = [((1 - a) * (1 - b), i, j), (a * (1 - b), i, j + 1),
                   ((1 - a) * b, i + 1, j), (a * b, i + 1, j + 1)]
        o = np.zeros((len(uv), 3))
        d = np.zeros((len(uv), 3))
        for w, ii, jj in weights:
            # A corner of zero weight does not count (a pixel on a grid line or node uses only
            # the grid pixels it lies between), so a missing neighbour does not spoil it.
            used = w[:, None] > 0
            o += np.where(used, w[:, None] * self.origins[ii, jj], 0.0)
            d += np.where(used, w[:, None] * self.directions[ii, jj], 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return o, _unit(d)

    def project(self, points) -> np.ndarray:
        """The pixel whose interpolated ray passes through each point (N, 3) -> (N, 2).

        No closed form: start at the grid pixel whose ray passes nearest, then Gauss-Newton
        steps on the point's offset from the interpolated ray (central-difference Jacobian
        over the pixel). Raises OutsideFieldError for points no ray of the table reaches
        within :data:`PROJECT_TOL` (relative to the point's distance from the ray's origin).
        """
        uv, reached = self.project_where(points)
        _raise_outside(reached, "no ray of the table passes through the point")
        return uv

    def project_where(self, points):
        """:meth:`project` without raising: pixels (N, 2) and whether each point is reached
        (N,) (pixels of unreached points are the nearest the search came)."""
        X = _as_points(points, 3, "points")
        uv = self._nearest_node(X)
        h = 1e-6 * min(np.diff(self.u).min(), np.diff(self.v).min())
        for _ in range(UNDISTORT_MAX_ITER):
            r = self._offset(X, uv)
            J = np.stack([(self._offset(X, uv + [h, 0]) - self._offset(X, uv - [h, 0])) / (2 * h),
                          (self._offset(X, uv + [0, h]) - self._offset(X, uv - [0, h])) / (2 * h)],
                         axis=2)
            JtJ = np.einsum("nki,nkj->nij", J, J)
            Jtr = np.einsum("nki,nk->ni", J, r)
            det = JtJ[:, 0, 0] * JtJ[:, 1, 1] - JtJ[:, 0, 1] * JtJ[:, 1, 0]
            det = np.where(det > 0, det, np.inf)         # no step where the rays do not move
            step = -np.stack([JtJ[:, 1, 1] * Jtr[:, 0] - JtJ[:, 0, 1] * Jtr[:, 1],
                              JtJ[:, 0, 0] * Jtr[:, 1] - JtJ[:, 1, 0] * Jtr[:, 0]],
                             axis=1) / det[:, None]
            uv = np.clip(uv + step, [self.u[0], self.v[0]], [self.u[-1], self.v[-1]])
            if np.all(np.abs(step) < 1e-12 * (1 + np.abs(uv))):
                break
        o, d = self._interpolate(uv)
        with np.errstate(invalid="ignore"):
            miss = np.linalg.norm(np.cross(X - o, d), axis=1)
            return uv, miss <= PROJECT_TOL * (1 + np.linalg.norm(X - o, axis=1))

    def _nearest_node(self, X: np.ndarray) -> np.ndarray:
        """The grid pixel (N, 2) whose ray passes nearest each point, in chunks of points."""
        o = self.origins.reshape(-1, 3)
        d = self.directions.reshape(-1, 3)
        usable = np.flatnonzero(np.all(np.isfinite(o), axis=1) & np.all(np.isfinite(d), axis=1))
        best = np.empty(len(X), dtype=np.int64)
        for start in range(0, len(X), 256):
            diff = X[start:start + 256, None, :] - o[None, usable]
            dist = np.linalg.norm(np.cross(diff, d[None, usable]), axis=2)
            best[start:start + 256] = usable[np.argmin(dist, axis=1)]
        i, j = np.divmod(best, len(self.u))
        return np.column_stack([self.u[j], self.v[i]])

    def _offset(self, X: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """Each point's offset (N, 3) orthogonal to the interpolated ray of its pixel."""
        o, d = self._interpolate(uv)
        w = X - o
        return w - np.einsum("ij,ij->i", w, d)[:, None] * d

    def to_json(self) -> dict:
        return {"model": self.name, "grid": [len(self.v), len(self.u)],
                "u": [self.u[0], self.u[-1]], "v": [self.v[0], self.v[-1]]}


#: Model classes by the names calibration files use for them.
MODELS = {cls.name: cls for cls in (OpenCVPinhole, KannalaBrandt, UnifiedOmni, DoubleSphere,
                                    Orthographic, PushBroom, RayTable)}
