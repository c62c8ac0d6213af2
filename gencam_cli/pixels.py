"""Pixels -> rays: matched pixels and a calibrated rig give ray sets and correspondence sets.

Pixel files are CSV (read by :class:`gencam_cli.io.CsvFile`, the reader of ray CSVs: a header
names the columns, in any order, ``#`` comments), in one of two layouts:

- **pairs**: ``u1,v1,u2,v2``, optional ``cam1,cam2`` (camera ids of the calibration; default
  the first camera): one correspondence per row. For ``--rays``: ``u,v``, optional ``camera``.
- **per-view table**: ``u,v``, ``camera``, ``frame`` (which rig exposure) and a point id
  (``point``, ``corner``, ``track`` or ``point_id``): the observations of each point in each
  frame by each camera, as a tracker or a chessboard detector writes them. Two frames give
  correspondences: every (camera of frame 1, camera of frame 2) combination of each point seen
  in both (``all``), only different cameras (``cross``) or only the same camera (``same``).

Rays come out in the rig frame of the calibration (:class:`~gencam_cli.calibration.Rig`), with
unit directions and the camera id of each ray.
"""

from __future__ import annotations

import numpy as np

from . import io
from .calibration import Rig
from .cameras import OutsideFieldError
from .errors import InputError
from .rays import CorrespondenceSet, RaySet

POINT_COLUMNS = ("point", "corner", "track", "point_id")
COMBINE = ("all", "cross", "same")


class PixelFile:
    """The columns of a pixel CSV, with the file lines of its rows for messages."""

    def __init__(self, path: str):
        self.csv = io.CsvFile(path)
        self.name = self.csv.name

    def has(self, *columns) -> bool:
        return all(self.csv.has(c) for c in columns)

    def column(self, name: str, integer: bool = False) -> np.ndarray:
        values = self.csv.load([name])[:, 0]
        if integer:
            bad = np.flatnonzero(values != np.round(values))
            if len(bad):
                raise InputError(f"{self.name}: line {self.csv.line_of(bad[0])}, column {name}: "
                                 f"expected an integer, got {values[bad[0]]:g}")
            return values.astype(np.int64)
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            raise InputError(f"{self.name}: line {self.csv.line_of(bad[0])}, column {name}: "
                             f"not a finite number")
        return values

    def need(self, *columns) -> None:
        missing = [c for c in columns if not self.csv.has(c)]
        if missing:
            raise InputError(f"{self.name}: missing columns {','.join(missing)} (pixel pairs: "
                             f"u1,v1,u2,v2[,cam1,cam2]; a per-view table: frame,camera,point,u,v)")

    def point_column(self) -> str:
        for c in POINT_COLUMNS:
            if self.csv.has(c):
                return c
        raise InputError(f"{self.name}: a per-view table needs a point id column "
                         f"({', '.join(POINT_COLUMNS)})")

    def line(self, row: int) -> int:
        return self.csv.line_of(int(row))

    def is_table(self) -> bool:
        """Whether this is a per-view table (a frame column and no u1)."""
        return self.has("frame") and not self.has("u1")


def _open(pixels) -> PixelFile:
    """A PixelFile from a path (``-``: standard input, read once) or an open PixelFile."""
    return pixels if isinstance(pixels, PixelFile) else PixelFile(pixels)


def rays_in_rig(rig: Rig, uv: np.ndarray, camera: np.ndarray, pixels: PixelFile,
                rows: np.ndarray | None = None) -> RaySet:
    """The rays of pixels ``uv`` (N, 2) seen by cameras ``camera`` (N,), in the rig frame.

    ``rows`` (N,) are the rows of ``pixels`` they come from (for messages; default 0..N-1).
    Raises InputError naming the pixel file's line, the camera and the calibration file for
    a pixel outside its camera's image or model field, or a camera the rig does not place.
    """
    rows = np.arange(len(uv)) if rows is None else rows
    origins, directions = np.empty((len(uv), 3)), np.empty((len(uv), 3))
    for cid in np.unique(camera):
        if cid not in {c.id for c in rig.cameras}:
            k = np.flatnonzero(camera == cid)[0]
            ids = ", ".join(str(c.id) for c in rig.cameras)
            raise InputError(f"{pixels.name}: line {pixels.line(rows[k])}: camera {cid} is not "
                             f"in {rig.file} (its cameras: {ids})")
        cam = rig.camera(int(cid))
        if cam.R_rig_cam is None:
            raise InputError(f"{rig.file}: camera {cam.name}: no pose in the rig (give the rig "
                             f"extrinsics, e.g. --rig rig_config.json)")
        sel = np.flatnonzero(camera == cid)
        where = f"{pixels.name}: line {{}}: camera {cam.name} of {rig.file}"
        out = np.flatnonzero(cam.outside_image(uv[sel]))
        if len(out):
            k = sel[out[0]]
            W, H = cam.image_size
            raise InputError(f"{where.format(pixels.line(rows[k]))}: pixel "
                             f"({uv[k, 0]:g}, {uv[k, 1]:g}) outside the {W} x {H} image")
        try:
            o, d = cam.model.unproject(uv[sel])
        except OutsideFieldError as e:
            k = sel[e.rows[0]]
            raise InputError(f"{where.format(pixels.line(rows[k]))}: pixel "
                             f"({uv[k, 0]:g}, {uv[k, 1]:g}) {e}") from None
        origins[sel] = o @ cam.R_rig_cam.T + cam.t_rig_cam
        directions[sel] = d @ cam.R_rig_cam.T
    return RaySet.from_origins(origins, directions, camera)


def _cameras(pixels: PixelFile, column: str, rig: Rig, n: int) -> np.ndarray:
    """The camera ids of ``column``, or the rig's first camera for every row without one."""
    if pixels.has(column):
        return pixels.column(column, integer=True)
    return np.full(n, rig.cameras[0].id)


def pair_rays(rig: Rig, path) -> CorrespondenceSet:
    """Correspondences from a pixel-pairs CSV (``u1,v1,u2,v2[,cam1,cam2]``; a path or a
    :class:`PixelFile`)."""
    pixels = _open(path)
    pixels.need("u1", "v1", "u2", "v2")
    views = []
    for k in (1, 2):
        uv = np.column_stack([pixels.column(f"u{k}"), pixels.column(f"v{k}")])
        cam = _cameras(pixels, f"cam{k}", rig, len(uv))
        views.append(rays_in_rig(rig, uv, cam, pixels))
    return CorrespondenceSet(views[0], views[1], name=pixels.name)


def view_rays(rig: Rig, path, frame: int | None = None) -> RaySet:
    """One ray set from a CSV of pixels (``u,v[,camera]``, optionally a ``frame`` column:
    ``frame`` keeps those rows only)."""
    pixels = _open(path)
    pixels.need("u", "v")
    uv = np.column_stack([pixels.column("u"), pixels.column("v")])
    cam = _cameras(pixels, "camera", rig, len(uv))
    rows = np.arange(len(uv))
    if frame is not None:
        if not pixels.has("frame"):
            raise InputError(f"{pixels.name}: --frames needs a frame column")
        rows = np.flatnonzero(pixels.column("frame", integer=True) == frame)
        if len(rows) == 0:
            raise InputError(f"{pixels.name}: no row of frame {frame}")
    return rays_in_rig(rig, uv[rows], cam[rows], pixels, rows)


def _frames(pixels: PixelFile, frame_of: np.ndarray, frames) -> tuple[int, int]:
    present = np.unique(frame_of)
    if frames is None:
        if len(present) != 2:
            raise InputError(f"{pixels.name}: {len(present)} frames in the table; say which "
                             f"two to match with --frames F1 F2")
        return int(present[0]), int(present[1])
    listed = ", ".join(map(str, present[:10])) + ("..." if len(present) > 10 else "")
    for f in frames:
        if f not in present:
            raise InputError(f"{pixels.name}: no row of frame {f} (frames: {listed})")
    return frames


def table_frames(pixels, frames=None) -> tuple[int, int]:
    """The two frames of a per-view table to match: ``frames`` checked, or the table's own
    two frames when it has exactly two."""
    pixels = _open(pixels)
    pixels.need("frame")
    return _frames(pixels, pixels.column("frame", integer=True), frames)


def table_pair_rows(pixels: PixelFile, frames=None, combine: str = "all"):
    """Rows of a per-view table that make correspondences between two frames.

    Returns ``(rows1, rows2)``, index arrays of equal length: for every camera pair
    (c1, c2) in order (c1 then c2 ascending, kept by ``combine``), every point seen by c1 in
    frame 1 and by c2 in frame 2, in ascending point id.
    """
    if combine not in COMBINE:
        raise InputError(f"combine must be one of {', '.join(COMBINE)}, got {combine!r}")
    pixels.need("u", "v", "frame", "camera")
    point = pixels.column(pixels.point_column(), integer=True)
    frame = pixels.column("frame", integer=True)
    camera = pixels.column("camera", integer=True)
    f1, f2 = _frames(pixels, frame, frames)
    keys = np.stack([frame, camera, point], axis=1)
    unique, first = np.unique(keys, axis=0, return_index=True)
    if len(unique) != len(keys):
        dup = np.setdiff1d(np.arange(len(keys)), first)[0]
        raise InputError(f"{pixels.name}: line {pixels.line(dup)}: point {point[dup]} seen "
                         f"twice by camera {camera[dup]} in frame {frame[dup]}")
    rows1, rows2 = [], []
    cams = np.unique(camera)
    for c1 in cams:
        for c2 in cams:
            if (combine == "cross" and c1 == c2) or (combine == "same" and c1 != c2):
                continue
            in1 = np.flatnonzero((frame == f1) & (camera == c1))
            in2 = np.flatnonzero((frame == f2) & (camera == c2))
            common, i1, i2 = np.intersect1d(point[in1], point[in2], return_indices=True)
            rows1.append(in1[i1])
            rows2.append(in2[i2])
    rows1, rows2 = np.concatenate(rows1), np.concatenate(rows2)
    if len(rows1) == 0:
        raise InputError(f"{pixels.name}: no point seen in both frames {f1} and {f2} "
                         f"({combine})")
    return rows1, rows2


def table_rays(rig: Rig, path, frames=None, combine: str = "all") -> CorrespondenceSet:
    """Correspondences between two frames of a per-view table (see :func:`table_pair_rows`)."""
    pixels = _open(path)
    rows1, rows2 = table_pair_rows(pixels, frames, combine)
    uv = np.column_stack([pixels.column("u"), pixels.column("v")])
    camera = pixels.column("camera", integer=True)
    view1 = rays_in_rig(rig, uv[rows1], camera[rows1], pixels, rows1)
    view2 = rays_in_rig(rig, uv[rows2], camera[rows2], pixels, rows2)
    return CorrespondenceSet(view1, view2, name=pixels.name)
