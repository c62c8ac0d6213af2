"""Calibrated samples for ``gencam rays``: ``python -m gencam_cli.sample_calibrated DIR``.

Writes, deterministically (fixed seeds, 17 significant digits):

- ``DIR/fisheye_rig/``: ``camchain.yaml`` (Kalibr, two pinhole-equi cameras 0.25 m apart,
  the second turned 35 deg), ``matches.csv`` (``u1,v1,u2,v2,cam1,cam2``: 200 scene points seen
  by the rig at two times, noise-free pixels) and ``matches.truth.json`` (the rig's motion,
  ``X2 = R X1 + t``, metres);
- ``DIR/ray_table/``: ``table.h5`` (the paper's general camera: a pinhole seeing an
  ellipsoidal mirror, one reflected ray per grid pixel, every 4 px of a 121 x 89 image),
  ``calibration.json`` (gencam's calibration naming the table), ``matches.csv`` and
  ``matches.truth.json`` as above (pixels whose interpolated rays meet);
- ``DIR/README.md``.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
from scipy.spatial.transform import Rotation

from . import cameras, io

N_POINTS = 200

FISHEYE = {
    "cam0": {"intrinsics": [285.72, 286.14, 399.31, 401.22],
             "distortion_coeffs": [0.0123, -0.0061, 0.00213, -0.00041]},
    "cam1": {"intrinsics": [284.95, 285.30, 402.07, 398.64],
             "distortion_coeffs": [0.0118, -0.0057, 0.00195, -0.00038]},
}
FISHEYE_SIZE = (800, 800)
#: cam1 in the frame of cam0: centre and yaw (about y).
CAM1_CENTRE = np.array([0.25, 0.0, 0.0])
CAM1_YAW_DEG = 35.0
MAX_VIEW_ANGLE_DEG = 85.0

MOTION = {"rotvec_deg": [4.0, 18.0, -3.0], "t": [0.45, -0.05, 0.20]}


def _motion():
    return Rotation.from_rotvec(MOTION["rotvec_deg"], degrees=True).as_matrix(), \
        np.array(MOTION["t"])


def _fisheye_cameras():
    """[(model, R_rig_cam, t_rig_cam)] of the fisheye rig (rig frame = cam0)."""
    out = []
    for k, name in enumerate(("cam0", "cam1")):
        fu, fv, pu, pv = FISHEYE[name]["intrinsics"]
        K = np.array([[fu, 0, pu], [0, fv, pv], [0, 0, 1.0]])
        model = cameras.KannalaBrandt(K, FISHEYE[name]["distortion_coeffs"])
        if k == 0:
            out.append((model, np.eye(3), np.zeros(3)))
        else:
            R = Rotation.from_euler("y", CAM1_YAW_DEG, degrees=True).as_matrix()
            out.append((model, R, CAM1_CENTRE))
    return out


def _visible(model, R_rig_cam, t_rig_cam, X_rig):
    """Pixels (N, 2) of rig-frame points in one camera and whether each is seen."""
    X = (X_rig - t_rig_cam) @ R_rig_cam            # X_cam = R^T (X_rig - t)
    angle = np.degrees(np.arctan2(np.hypot(X[:, 0], X[:, 1]), X[:, 2]))
    uv = model.project(X)
    W, H = FISHEYE_SIZE
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
    return uv, inside & (angle < MAX_VIEW_ANGLE_DEG)


def fisheye_matches(seed: int = 12):
    """(pixel table (N, 6): u1, v1, u2, v2, cam1, cam2; R, t) of the fisheye rig sample."""
    rng = np.random.default_rng(seed)
    R, t = _motion()
    cams = _fisheye_cameras()
    directions = rng.normal(size=(20 * N_POINTS, 3))
    directions[:, 2] = np.abs(directions[:, 2]) + 0.3       # mostly in front of the rig
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    X1 = directions * rng.uniform(2.0, 8.0, (len(directions), 1))
    X2 = X1 @ R.T + t
    seen1 = [_visible(*c, X1) for c in cams]
    seen2 = [_visible(*c, X2) for c in cams]
    rows = []
    choice = rng.integers(0, 4, len(X1))                    # which (cam1, cam2) to try first
    for i in range(len(X1)):
        for k in range(4):
            c1, c2 = divmod((choice[i] + k) % 4, 2)
            if seen1[c1][1][i] and seen2[c2][1][i]:
                rows.append([*seen1[c1][0][i], *seen2[c2][0][i], c1, c2])
                break
        if len(rows) == N_POINTS:
            break
    return np.array(rows), R, t


def _camchain() -> str:
    R01 = Rotation.from_euler("y", CAM1_YAW_DEG, degrees=True).as_matrix()   # R_c0_c1
    T_c0_c1 = np.eye(4)
    T_c0_c1[:3, :3], T_c0_c1[:3, 3] = R01, CAM1_CENTRE
    T_c1_c0 = np.linalg.inv(T_c0_c1)
    lines = []
    for name in ("cam0", "cam1"):
        c = FISHEYE[name]
        lines.append(f"{name}:")
        if name == "cam1":
            lines.append("  T_cn_cnm1:")
            lines += [f"  - [{', '.join(repr(float(x)) for x in row)}]" for row in T_c1_c0]
        lines += [f"  cam_overlaps: [{1 if name == 'cam0' else 0}]",
                  "  camera_model: pinhole",
                  f"  distortion_coeffs: {c['distortion_coeffs']}",
                  "  distortion_model: equidistant",
                  f"  intrinsics: {c['intrinsics']}",
                  f"  resolution: {list(FISHEYE_SIZE)}",
                  f"  rostopic: /{name}/image_raw"]
    return "\n".join(lines) + "\n"


def _ellipsoid_table():
    """A pinhole at the origin seeing an ellipsoidal mirror: (origins, directions) (H, W, 3)
    on the grid u = 0, 4, ..., 120, v = 0, 4, ..., 88 (rays reflected at the mirror)."""
    K = np.array([[400.0, 0, 60.0], [0, 400.0, 44.0], [0, 0, 1]])
    pinhole = cameras.OpenCVPinhole(K)
    u, v = np.arange(0, 121, 4.0), np.arange(0, 89, 4.0)
    U, V = np.meshgrid(u, v)
    _, d = pinhole.unproject(np.column_stack([U.ravel(), V.ravel()]))
    centre, axes = np.array([0.15, -0.1, 3.0]), np.array([1.0, 0.8, 0.6])
    R_m = Rotation.from_rotvec([0.2, -0.3, 0.1]).as_matrix()       # mirror axes in camera
    # Ray s d from the origin against the ellipsoid |A^-1 R_m^T (X - c)| = 1: a quadratic in s.
    p = (-centre @ R_m) / axes
    q = (d @ R_m) / axes
    a, b, c = np.sum(q * q, 1), 2 * q @ p, p @ p - 1
    s = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)                # the nearer intersection
    X = s[:, None] * d
    normal = ((X - centre) @ R_m / axes ** 2) @ R_m.T
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    reflected = d - 2 * np.sum(d * normal, 1)[:, None] * normal
    shape = (len(v), len(u), 3)
    return X.reshape(shape), reflected.reshape(shape), u, v


def table_matches(table: cameras.RayTable, seed: int = 13):
    """(pixel table (N, 4): u1, v1, u2, v2; R, t) of the ray-table sample."""
    rng = np.random.default_rng(seed)
    R, t = np.array(Rotation.from_rotvec([0.05, 0.25, -0.04]).as_matrix()), \
        np.array([0.3, 0.1, -0.15])
    rows = []
    while len(rows) < N_POINTS:
        uv1 = rng.uniform([table.u[0], table.v[0]], [table.u[-1], table.v[-1]], (N_POINTS, 2))
        o, d = table.unproject(uv1)
        X2 = (o + d * rng.uniform(2.0, 10.0, (N_POINTS, 1))) @ R.T + t
        uv2, reached = table.project_where(X2)
        rows += [[*a, *b] for a, b in zip(uv1[reached], uv2[reached])]
    return np.array(rows[:N_POINTS]), R, t


def _write_csv(path: str, header: list[str], rows: np.ndarray, integer: int = 0) -> None:
    fmt = ",".join(["%.17g"] * (len(header) - integer) + ["%d"] * integer)
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(header) + "\n")
        for row in rows:
            f.write(fmt % tuple(row) + "\n")


def _write_truth(path: str, R, t) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump({"R": R.tolist(), "t": t.tolist(),
                   "convention": "X2 = R @ X1 + t, rig frames, metres"}, f, indent=2)
        f.write("\n")


README = """# Calibrated samples for `gencam rays`

Generated by `python -m gencam_cli.sample_calibrated sample_data/calibrated` (also run by
`make sample-data`); seeded, noise-free pixels written with 17 significant digits. Metres.

| folder | calibration | pixels | class of the rays |
|---|---|---|---|
| `fisheye_rig/` | `camchain.yaml`: Kalibr, two pinhole-equi (Kannala-Brandt) cameras 800 x 800, cam1 0.25 m right of cam0 and turned 35 deg about y (`T_cn_cnm1`) | `matches.csv`: `u1,v1,u2,v2,cam1,cam2`, 200 points seen at two times, within and across cameras | axial (two centres) |
| `ray_table/` | `table.h5`: the paper's general camera, a pinhole seeing an ellipsoidal mirror, one ray (origin on the mirror, reflected direction) per grid pixel every 4 px of a 121 x 89 image (`origins`, `directions` (713 x 3), `u` (31), `v` (23)); `calibration.json` names it | `matches.csv`: `u1,v1,u2,v2`, 200 pixel pairs whose interpolated rays meet | non_central |

`matches.truth.json` beside each: the motion of the rig between the two times
(`X2 = R @ X1 + t`, rig frames), carried into the output of `gencam rays`.

```sh
gencam rays sample_data/calibrated/fisheye_rig/camchain.yaml \\
    sample_data/calibrated/fisheye_rig/matches.csv -o pairs.h5
gencam estimate pairs.h5 -o pose.json
gencam check pairs.h5 --pose truth --max-rms-angle 1e-6
gencam classify sample_data/calibrated/ray_table/table.h5     # the table's class
```
"""


def write_all(directory: str) -> list[str]:
    """Write both samples and the README under ``directory``; return the paths."""
    written = []
    rig_dir = os.path.join(directory, "fisheye_rig")
    os.makedirs(rig_dir, exist_ok=True)
    with open(os.path.join(rig_dir, "camchain.yaml"), "w", encoding="utf-8") as f:
        f.write(_camchain())
    rows, R, t = fisheye_matches()
    _write_csv(os.path.join(rig_dir, "matches.csv"), ["u1", "v1", "u2", "v2", "cam1", "cam2"],
               rows, integer=2)
    _write_truth(os.path.join(rig_dir, "matches.truth.json"), R, t)
    written += [os.path.join(rig_dir, n) for n in ("camchain.yaml", "matches.csv",
                                                   "matches.truth.json")]

    table_dir = os.path.join(directory, "ray_table")
    os.makedirs(table_dir, exist_ok=True)
    o, d, u, v = _ellipsoid_table()
    import h5py

    table_path = os.path.join(table_dir, "table.h5")
    with io.atomic_path(table_path) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            f.create_dataset("origins", data=o.reshape(-1, 3))
            f.create_dataset("directions", data=d.reshape(-1, 3))
            f.create_dataset("u", data=u)
            f.create_dataset("v", data=v)
    with open(os.path.join(table_dir, "calibration.json"), "w", encoding="utf-8") as f:
        json.dump({"rig_frame": "the frame of the pinhole behind the mirror", "units": "m",
                   "cameras": [{"id": 0, "model": "ray_table", "table": "table.h5"}]},
                  f, indent=2)
        f.write("\n")
    rows, R, t = table_matches(cameras.RayTable(o, d, u, v))
    _write_csv(os.path.join(table_dir, "matches.csv"), ["u1", "v1", "u2", "v2"], rows)
    _write_truth(os.path.join(table_dir, "matches.truth.json"), R, t)
    written += [table_path] + [os.path.join(table_dir, n) for n in
                               ("calibration.json", "matches.csv", "matches.truth.json")]
    with open(os.path.join(directory, "README.md"), "w", encoding="utf-8") as f:
        f.write(README)
    return written + [os.path.join(directory, "README.md")]


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python -m gencam_cli.sample_calibrated DIR", file=sys.stderr)
        sys.exit(2)
    paths = write_all(sys.argv[1])
    print(f"wrote {len(paths)} files under {sys.argv[1]}", file=sys.stderr)
