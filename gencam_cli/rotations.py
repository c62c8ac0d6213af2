"""Rotation matrices from rotation vectors and back, uniform random rotations, the smallest
rotation aligning two directions, and the nearest rotation to a matrix: what the estimate path
needs of ``scipy.spatial.transform.Rotation``, in a few lines of numpy.

Why not scipy's ``Rotation``: importing ``scipy.spatial.transform`` imports all of
scipy.spatial (k-d trees, Qhull) and scipy.sparse, 0.15-0.4 s of every ``gencam classify`` and
``gencam estimate`` process, for a few closed forms. Each function here is tested against
scipy's to rounding (tests/test_rotations.py); the simulator, the tests and the benchmarks
use scipy's ``Rotation`` itself.
"""

from __future__ import annotations

import numpy as np

from .plucker import skew


def exp(w: np.ndarray) -> np.ndarray:
    """``exp([w]x)``: the rotations (..., 3, 3) by the rotation vectors w (..., 3) (radians;
    Rodrigues' formula, ``Rotation.from_rotvec(w).as_matrix()``)."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0, np.sin(safe) / safe)
    b = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe ** 2)
    return np.eye(3) + a * K + b * (K @ K)


def log(R: np.ndarray) -> np.ndarray:
    """The rotation vector w (3,) of one rotation, ``exp([w]x) = R``, ``|w| <= pi`` (radians;
    ``Rotation.from_matrix(R).as_rotvec()``): the axis from the skew part ``sin(theta) u``,
    and near a half turn, where that part is too small to give it precisely, from the
    symmetric part ``(1 - cos theta) u u^T`` (its largest column), signed by the skew part."""
    R = np.asarray(R, dtype=float)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    theta = angle(R, np.eye(3))
    if theta < 1e-8:
        return v
    if theta < np.pi - 1e-4:
        return theta / np.sin(theta) * v
    B = 0.5 * (R + R.T) - np.cos(theta) * np.eye(3)      # (1 - cos theta) u u^T
    u = B[:, np.argmax(np.diag(B))]
    u = u / np.linalg.norm(u)
    return theta * (u if u @ v >= 0 else -u)


def random(n: int, rng: np.random.Generator) -> np.ndarray:
    """n rotations (n, 3, 3) uniform over SO(3): the unit quaternions of n x 4 normal draws of
    ``rng``. The same draws, the same arithmetic and so the same matrices as scipy's
    ``Rotation.random(n, random_state=rng).as_matrix()``."""
    q = rng.normal(size=(n, 4))
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.stack([np.stack([x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)], axis=-1),
                     np.stack([2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)], axis=-1),
                     np.stack([2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2], axis=-1)],
                    axis=1)


def aligning(u: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The smallest rotation R (3, 3) with ``R u = target`` (unit vectors): about
    ``k = u x target`` by their angle. scipy's ``Rotation.align_vectors([target], [u])``,
    whose choices it keeps (canonical frames must not move): within 1e-3 rad of antiparallel
    the half turn about k (about an axis from target's components when k = 0) followed by
    the small rotation back."""
    k = np.cross(u, target)
    sine, cosine = float(np.linalg.norm(k)), float(u @ target)
    theta = float(np.arctan2(sine, cosine))
    if np.pi - theta >= 1e-3:
        return exp(theta * (k / sine if sine > 0 else k))
    if sine == 0.0:   # exactly antiparallel: scipy's axis orthogonal to target
        i = int(np.argmin(np.abs(target)))
        k = np.zeros(3)
        k[i - 1], k[i - 2] = target[i - 2], -target[i - 1]
        return exp(np.pi * k / np.linalg.norm(k))
    axis = k / sine
    return exp((theta - np.pi) * axis) @ exp(np.pi * axis)


def about_z(angle: float) -> np.ndarray:
    """The rotation (3, 3) by ``angle`` (radians) about +Z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def nearest(A: np.ndarray) -> np.ndarray:
    """The rotation nearest ``lambda A`` for the best scale lambda of either sign (the paper's
    section 6.5, step 1: ``R = U V^T`` from the SVD, times -1 if its determinant is -1); for a
    matrix that is a rotation up to rounding, its re-orthonormalisation."""
    U, _, Vt = np.linalg.svd(A)
    R = U @ Vt
    return -R if np.linalg.det(R) < 0 else R


def angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The angle (radians) of ``Ra Rb^T`` (:func:`angles` of one pair)."""
    return float(angles(Ra, Rb))


def angles(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """The angles (radians) of ``Ra Rb^T`` for rotations Ra, Rb (..., 3, 3) broadcast
    together, in closed form: ``|D - D^T|_F = 2 sqrt(2) sin``, ``trace D = 1 + 2 cos`` (full
    precision near 0 and pi; scipy's Rotation costs ~1 ms a call, and extraction compares
    every pair of candidate solutions)."""
    D = Ra @ np.swapaxes(Rb, -1, -2)
    sine = np.linalg.norm(D - np.swapaxes(D, -1, -2), axis=(-2, -1)) / (2.0 * np.sqrt(2.0))
    return np.arctan2(sine, (np.trace(D, axis1=-2, axis2=-1) - 1.0) / 2.0)
