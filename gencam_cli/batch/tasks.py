"""The per-pair tasks of the commands (``estimate``, ``check``), the classes a one-rig batch
shares, and the poses of an ``estimate`` output that a batch ``check`` reads."""

from __future__ import annotations

from collections import Counter
from typing import Callable, Iterable, Sequence

from ..errors import GencamError, InputError


def estimate_pair(corr, shared_from=None, **options) -> dict:
    """The per-pair task of ``gencam estimate``: :func:`gencam_cli.estimate.estimate` as JSON.

    ``options`` go to ``estimate`` (``model``, ``fits``, ``strict``, ``tol``, ...).
    ``shared_from`` lists the pairs whose rays classified the cameras for the whole batch
    (:func:`shared_fits`); the record says so as ``"model_shared_from"``.
    """
    from ..estimate import estimate

    result = estimate(corr, **options).to_json()
    if shared_from is not None:
        result["model_shared_from"] = list(shared_from)
    return result


def shared_fits(names: Sequence[str], tol: float | None = None, n_pairs: int = 3,
                read: Callable | None = None, refine: bool = True):
    """Classify each camera of a one-rig batch once, from its first pairs.

    Each of the first ``n_pairs`` readable pairs chooses its views' classes as a single
    ``estimate`` does (classifying its rays, with the model selection of noisy rays, which
    depends on whether the pose is then refined: ``refine``, as the batch's estimates); the
    classes most of them chose are then fitted to the rays of those pairs together. Every
    pair of a batch recorded by one rig has view 1's rays in that rig's frame, and view 2's
    too (the rig, moved), so the pooled rays fix each primitive better than any one pair, and
    the batch need not classify again.

    Returns
    -------
    fits : (ClassFit, ClassFit)
        The classes of views 1 and 2, for ``estimate(..., fits=fits)``.
    used : list of str
        The pairs whose rays were fitted.

    Raises
    ------
    GencamError
        No pair among the first could be read and estimated (the first error is given).
    """
    import numpy as np

    from .. import classes
    from ..estimate import estimate
    from ..rays import RaySet

    if read is None:
        from ..io import read_correspondences as read
    chosen, first_error = [], None  # (name, corr, (class1, class2))
    for name in names:
        try:
            corr = read(name)
            lin = estimate(corr, tol=tol, refine=refine).linear
        except GencamError as e:
            first_error = first_error or e
            continue
        chosen.append((name, corr, (lin.fit1.name, lin.fit2.name)))
        if len(chosen) == n_pairs:
            break
    if not chosen:
        raise GencamError(f"cannot classify the rig from its first pairs: {first_error}")
    votes = Counter(c[2] for c in chosen)
    best = max(votes, key=lambda k: (votes[k], -[c[2] for c in chosen].index(k)))
    used = [c for c in chosen if c[2] == best]
    fits = []
    for view, class_name in enumerate(best):
        if class_name == "non_central":
            fits.append(classes.non_central())
            continue
        lines = np.concatenate([(c[1].view1 if view == 0 else c[1].view2).plucker
                                for c in used])
        fits.append(classes.fit_class(RaySet.from_plucker(lines), class_name))
    return tuple(fits), [c[0] for c in used]


def check_pair(corr, pose="truth", pose_source=None, **limits) -> dict:
    """The per-pair task of ``gencam check``: :func:`gencam_cli.residuals.check` of one pair.

    Parameters
    ----------
    corr : CorrespondenceSet
    pose : "truth" or dict
        The pair's own truth, or a POSE.json object (``"R"``, ``"t"``, optional
        ``"determined"``), validated by :func:`gencam_cli.io.pose_from_json`.
    pose_source : str, optional
        Where the pose came from, echoed as ``"pose_source"``.
    **limits
        ``max_rms``, ``max_distance``, ``max_angle_deg``, ``max_rms_angle_deg``.
    """
    from .. import io, residuals

    determined = None
    if not isinstance(pose, str):
        determined = pose.get("determined")
        pose = io.pose_from_json(pose, f"{pose_source}: pose of {corr.name}")
    result = residuals.check(corr, pose, determined=determined, **limits)
    return {"pose_source": pose_source, **result}


class PoseTable:
    """The poses of a batch ``estimate`` output (JSON Lines), by input name, kept compactly
    (12 floats and the ``"determined"`` flags per pair) so that a million fit in memory.

    ``table(name)`` is the per-pair options function for :func:`check_pair`.
    """

    def __init__(self, path: str, records: Iterable[dict], **limits):
        import numpy as np

        self.path, self.limits = path, limits
        self.index, self.failed, rows, self.determined = {}, {}, [], []
        for record in records:
            name = record["input"]
            if "error" in record:
                self.failed[name] = record["error"]
                continue
            try:
                row = np.concatenate([np.asarray(record["R"], dtype=float).ravel(),
                                      np.asarray(record["t"], dtype=float).ravel()])
            except (KeyError, TypeError, ValueError):
                row = None
            if row is None or row.shape != (12,):
                raise InputError(f"{path}: the record of {name} has no pose (\"R\" 3 x 3 and "
                                 f"\"t\" 3)")
            self.index[name] = len(rows)
            rows.append(row)
            self.determined.append(record.get("determined"))
        self.poses = np.array(rows, dtype=float).reshape(-1, 12)

    def __call__(self, name: str) -> dict:
        if name not in self.index:
            if name in self.failed:
                raise InputError(f"{self.path}: no pose for {name}: its estimate failed "
                                 f"({self.failed[name]})")
            raise InputError(f"{self.path}: no pose for {name}")
        row = self.poses[self.index[name]]
        pose = {"R": row[:9].reshape(3, 3).tolist(), "t": row[9:].tolist()}
        if self.determined[self.index[name]] is not None:
            pose["determined"] = self.determined[self.index[name]]
        return {"pose": pose, "pose_source": self.path, **self.limits}
