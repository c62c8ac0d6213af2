"""The canonical frames of two fitted classes, where the robust stage and the precision of a
pose work: the correspondences moved there (:func:`to_canonical`) and a pose brought back
(:func:`view_pose`; :func:`essential.canonical_pose` takes it there)."""

from __future__ import annotations

from ..essential import canonical_pose
from ..rays import CorrespondenceSet, Pose, RaySet


def to_canonical(corr: CorrespondenceSet, fit1, fit2) -> CorrespondenceSet:
    """The correspondences in the canonical frames of two fitted classes.

    Rays of a central view are projected onto its class (through the centre: ``b = 0``), so
    that both views central means every moment is exactly 0 and the scale is fixed on the
    sphere; other views keep their rays and origins, moved rigidly.

    Parameters
    ----------
    corr : CorrespondenceSet
        View frames.
    fit1, fit2 : classes.ClassFit
        The classes of view 1 and view 2 (``R_c_v, t_c_v``: ``X_c = R_c_v X_v + t_c_v``).
    """
    views = []
    for rays, fit in ((corr.view1, fit1), (corr.view2, fit2)):
        moved = rays.transformed(fit.R_c_v, fit.t_c_v)
        if fit.name == "central":
            L = moved.plucker.copy()
            L[:, 3:] = 0.0
            moved = RaySet.from_plucker(L, rays.camera, derived=False)  # the centre
        views.append(moved)
    truth = None
    if corr.truth is not None:
        truth = Pose(*canonical_pose(corr.truth.R_2_1, corr.truth.t_2_1, fit1, fit2))
    return CorrespondenceSet(views[0], views[1], truth, corr.name)


def view_pose(R_c, t_c, fit1, fit2) -> Pose:
    """The view-frame pose ``X_2 = R X_1 + t`` from the canonical one (inverse of
    :func:`canonical_pose`): ``R = R2^T R_c R1``, ``t = R2^T (t_c + R_c t1 - t2)``."""
    R = fit2.R_c_v.T @ R_c @ fit1.R_c_v
    return Pose(R, fit2.R_c_v.T @ (t_c + R_c @ fit1.t_c_v - fit2.t_c_v))
