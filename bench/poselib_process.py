"""What a PoseLib user runs on a rig's correspondence file, as one process: read both views
with h5py, make each camera's normalised image points, call
``estimate_generalized_relative_pose``, print R and t as JSON.

``python -m bench.poselib_process FILE.h5 SEED``. It imports numpy, h5py and poselib only
(not gencam), so that its start-up is what a PoseLib script pays: :mod:`bench.peers` times it
beside the whole ``gencam estimate`` process on the same file. The problem is built as in
:mod:`bench.peers` (which imports :func:`problem` from here): each camera of the rig is the
common origin of the rays that carry its id, oriented with +Z along their mean direction,
and each ray becomes a point of a PINHOLE camera of focal 1.
"""

from __future__ import annotations

import json
import sys

import numpy as np

FOCAL_PX = 500.0
THRESHOLD_PX = 3.05            # = gencam's robust.DEFAULT_THRESHOLD_DEG at 500 px


def rig_cameras(origins, directions, camera) -> dict:
    """Per camera id: (R_k, t_k) with ``x_cam = R_k X_view + t_k``, from the rays' common
    origin (the centre) and mean direction (the optical axis); arrays (N, 3), (N, 3), (N,)."""
    cams = {}
    for k in np.unique(camera):
        sel = camera == k
        center = origins[sel].mean(axis=0)
        d = directions[sel] / np.linalg.norm(directions[sel], axis=1, keepdims=True)
        z = d.mean(axis=0)
        z /= np.linalg.norm(z)
        x = np.cross([0.0, 1.0, 0.0], z)
        x /= np.linalg.norm(x)
        R_k = np.stack([x, np.cross(z, x), z])
        cams[int(k)] = (R_k, -R_k @ center)
    return cams


def problem(poselib, view1: dict, view2: dict):
    """PoseLib's (matches, extrinsics 1, cameras 1, extrinsics 2, cameras 2) from two views,
    each a dict of ``origins``, ``directions`` (N, 3) and ``camera`` (N,)."""
    cams = [rig_cameras(v["origins"], v["directions"], v["camera"]) for v in (view1, view2)]
    ids = [sorted(c) for c in cams]

    def points(v, k, sel):
        d = (view1, view2)[v]["directions"][sel] @ cams[v][k][0].T
        return d[:, :2] / d[:, 2:3]

    matches = []
    for i, k1 in enumerate(ids[0]):
        for j, k2 in enumerate(ids[1]):
            sel = (view1["camera"] == k1) & (view2["camera"] == k2)
            if not sel.any():
                continue
            m = poselib.PairwiseMatches()
            m.cam_id1, m.cam_id2 = i, j
            m.x1, m.x2 = points(0, k1, sel), points(1, k2, sel)
            matches.append(m)
    camera = {"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}

    def extrinsics(c, keys):
        out = []
        for k in keys:
            p = poselib.CameraPose()
            p.R, p.t = c[k][0], c[k][1]
            out.append(p)
        return out

    return (matches, extrinsics(cams[0], ids[0]), [camera] * len(ids[0]),
            extrinsics(cams[1], ids[1]), [camera] * len(ids[1]))


def main(argv=None):
    import h5py
    import poselib

    path, seed = (argv or sys.argv[1:])[:2]
    with h5py.File(path, "r") as f:
        views = [{k: f[f"{v}/{k}"][()] for k in ("origins", "directions", "camera")}
                 for v in ("view1", "view2")]
    R, t = estimate(poselib, *views, int(seed))
    print(json.dumps({"R": R.tolist(), "t": t.tolist()}))


def estimate(poselib, view1: dict, view2: dict, seed: int):
    """PoseLib's generalized relative pose of two views (:func:`problem`) at the threshold of
    :mod:`bench.peers`: (R, t) with ``X_2 = R X_1 + t`` (rig 1 to rig 2, as PoseLib's)."""
    opt = {"max_epipolar_error": THRESHOLD_PX / FOCAL_PX, "seed": seed}
    pose, _ = poselib.estimate_generalized_relative_pose(*problem(poselib, view1, view2),
                                                         opt, {})
    return np.asarray(pose.R), np.asarray(pose.t)


if __name__ == "__main__":
    main()
