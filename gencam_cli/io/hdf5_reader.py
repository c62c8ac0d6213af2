"""HDF5 reading: groups holding a ray set (``origins`` and ``directions``, or ``plucker``;
optional ``camera``) or a correspondence set (``view1``, ``view2``, optional ``truth``), with
messages naming the dataset and row; corrupt or truncated files are refused before reading."""

from __future__ import annotations

import contextlib
import re

import h5py
import numpy as np

from ..errors import InputError
from ..rays import CorrespondenceSet, RaySet
from .paths import _one_line
from .values import _checked_pose, _rays_from_values

#: What h5py raises for a corrupt or unreadable file: HDF5 library errors are mapped to
#: OSError, KeyError (a bad object header), RuntimeError (a failed group visit), ValueError
#: and TypeError (a datatype it cannot convert).
_H5_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError)

#: A dataset declaring more than this many bytes must store at least 1/_H5_MAX_RATIO of them:
#: measured rays compress 1-3 times, so a dataset whose data are almost all missing (never
#: written, or a dimension bit-flipped to 1e10 rows) is corrupt, not worth a 200 GB read.
_H5_SMALL = 1 << 20
_H5_MAX_RATIO = 1000


@contextlib.contextmanager
def _open_h5(file: str):
    try:
        f = h5py.File(file, "r")
    except _H5_ERRORS as e:
        raise InputError(f"{file}: cannot open as HDF5: {_one_line(e)}") from None
    try:
        yield f
    except InputError:
        raise
    except _H5_ERRORS as e:                              # a corrupt dataset, a broken link
        raise InputError(f"{file}: cannot read HDF5 data: {_one_line(e)}") from None
    finally:
        try:
            f.close()
        except _H5_ERRORS:
            pass


def _h5_group(f: h5py.File, file: str, group: str | None) -> h5py.Group:
    if group is None:
        return f
    obj = f.get(group)
    if obj is None:
        raise InputError(f"{file}: no group {group}")
    if not isinstance(obj, h5py.Group):
        raise InputError(f"{file}:{group}: is a dataset, not a group")
    return obj


def _h5_numbers(g: h5py.Group, key: str, file: str) -> h5py.Dataset:
    """Dataset ``key`` of ``g`` (not yet read), checked to hold numbers."""
    obj = g.get(key)
    if obj is None:
        raise InputError(f"{_h5_location(g, file)}: no dataset {key}")
    if not isinstance(obj, h5py.Dataset):
        raise InputError(f"{_h5_child(g, file, key)}: is a group, not a dataset")
    if obj.dtype.kind not in "fiu":
        raise InputError(f"{_h5_child(g, file, key)}: holds {obj.dtype}, not numbers")
    return obj


def _h5_dataset(g: h5py.Group, key: str, ncols: int | None, file: str) -> np.ndarray:
    """Dataset ``key`` of ``g``, checked to be numeric with shape (N, ncols) or (N,)."""
    obj = _h5_numbers(g, key, file)
    where = _h5_child(g, file, key)
    want = "(N,)" if ncols is None else f"(N, {ncols})"
    if obj.ndim != (1 if ncols is None else 2) or (ncols is not None and obj.shape[1] != ncols):
        raise InputError(f"{where}: expected shape {want}, got {obj.shape}")
    declared = obj.size * obj.dtype.itemsize
    stored = obj.id.get_storage_size()
    if declared > _H5_SMALL and declared > _H5_MAX_RATIO * stored:
        raise InputError(f"{where}: declares {obj.shape[0]} rows ({declared:.3g} bytes) "
                         f"but stores {stored} bytes: never written, truncated or corrupt")
    try:
        return obj[()]
    except MemoryError:
        raise InputError(f"{where}: {obj.shape[0]} rows ({declared:.3g} bytes) do not "
                         f"fit in memory") from None


def _h5_location(group: h5py.Group, file: str) -> str:
    """``file`` for the root, else ``file:/group``: where a set is, in messages."""
    return file if group.name == "/" else f"{file}:{group.name}"


def _h5_child(group: h5py.Group, file: str, key: str) -> str:
    """``file:/group/key``, ``file:/key`` in the root: a dataset or subgroup in messages,
    spelt as every HDF5 path is (the file, a colon, the absolute path)."""
    return f"{file}:{group.name.rstrip('/')}/{key}"


def _h5_rays(g: h5py.Group, file: str) -> RaySet:
    """The ray set held by group ``g``, checked."""
    where = _h5_location(g, file)
    has = {key: key in g for key in ("origins", "directions", "plucker", "camera")}
    if has["plucker"] and (has["origins"] or has["directions"]):
        raise InputError(f"{where}: holds both plucker and origins/directions; keep one form")
    if has["plucker"]:
        form = "plucker"
        blocks = [_h5_dataset(g, "plucker", 6, file)]
        datasets = ["plucker"] * 6
        columns = list(range(6))
    elif has["origins"] and has["directions"]:
        form = "origins"
        blocks = [_h5_dataset(g, "origins", 3, file), _h5_dataset(g, "directions", 3, file)]
        if len(blocks[0]) != len(blocks[1]):
            raise InputError(f"{where}: origins has {len(blocks[0])} rows, directions has "
                             f"{len(blocks[1])}")
        datasets = ["origins"] * 3 + ["directions"] * 3
        columns = [0, 1, 2, 0, 1, 2]
    else:
        lone = [k for k in ("origins", "directions") if has[k]]
        if lone:
            other = "directions" if lone[0] == "origins" else "origins"
            raise InputError(f"{where}: has {lone[0]} but no {other}")
        raise InputError(f"{where}: no ray datasets (need origins and directions, or plucker)")
    blocks = [b.astype(np.float64, copy=False) for b in blocks]
    n = len(blocks[0])
    if n == 0:
        raise InputError(f"{_h5_child(g, file, datasets[0])}: no rays (0 rows)")
    camera = None
    if has["camera"]:
        camera = _h5_dataset(g, "camera", None, file)
        if len(camera) != n:
            raise InputError(f"{_h5_child(g, file, 'camera')}: {len(camera)} rows, the rays "
                             f"have {n}")

    def at(row, column):
        if column is None:
            return f"{where}: row {row}"
        if column == 6:
            return f"{_h5_child(g, file, 'camera')}: row {row}"
        return f"{_h5_child(g, file, datasets[column])}: row {row}, column {columns[column]}"

    return _rays_from_values(blocks, form, camera, at)


def _is_correspondence_group(obj) -> bool:
    return (isinstance(obj, h5py.Group) and isinstance(obj.get("view1"), h5py.Group)
            and isinstance(obj.get("view2"), h5py.Group))


def _h5_views(g: h5py.Group, file: str) -> tuple[RaySet, RaySet]:
    """Both views of a correspondence group, each checked, of equal length."""
    where = _h5_location(g, file)
    missing = [v for v in ("view1", "view2") if not isinstance(g.get(v), h5py.Group)]
    if missing:
        raise InputError(f"{where}: not a correspondence set: no group "
                         f"{' or '.join(missing)}{_h5_hint(g.file)}")
    view1 = _h5_rays(g["view1"], file)
    view2 = _h5_rays(g["view2"], file)
    if len(view1) != len(view2):
        raise InputError(f"{where}: views of unequal length: view1 has {len(view1)} rays, "
                         f"view2 has {len(view2)}")
    return view1, view2


def _h5_truth(g: h5py.Group, file: str):
    """The Pose of the ``truth`` group of a correspondence group, checked, or None."""
    if "truth" not in g:
        return None
    t = g["truth"]
    if not isinstance(t, h5py.Group):
        raise InputError(f"{_h5_child(g, file, 'truth')}: is a dataset, not a group holding R "
                         f"and t")
    R = _h5_numbers(t, "R", file)[()]
    tt = _h5_numbers(t, "t", file)[()]
    return _checked_pose(R, tt, _h5_location(t, file))


def _h5_correspondences(g: h5py.Group, file: str) -> CorrespondenceSet:
    view1, view2 = _h5_views(g, file)
    return CorrespondenceSet(view1, view2, _h5_truth(g, file), _h5_location(g, file))


def _h5_hint(f: h5py.File) -> str:
    groups = _correspondence_groups(f)
    if not groups:
        return ""
    shown = ", ".join(groups[:3]) + (", ..." if len(groups) > 3 else "")
    return f" (this file's correspondence groups: {shown}; name one as FILE:/group)"


def _natural_key(name: str):
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def _correspondence_groups(f: h5py.File) -> list[str]:
    found = ["/"] if _is_correspondence_group(f) else []

    def visit(name, obj):
        if _is_correspondence_group(obj):
            found.append("/" + name)

    f.visititems(visit)
    return sorted(found, key=_natural_key)


# --------------------------------------------------------------------------------------------
# What the public readers (readers.py) read from an HDF5 file


def _read_h5_rays(file: str, group: str | None, view: int | None) -> RaySet:
    """The ray set of ``file`` at ``group``: a ray set's group, or view ``view`` (default 1)
    of a correspondence set's group, whose two views and truth are all read and checked."""
    with _open_h5(file) as f:
        g = _h5_group(f, file, group)
        if any(k in g for k in ("origins", "directions", "plucker")):
            if view == 2:
                raise InputError(f"{_h5_location(g, file)}: holds one ray set, not "
                                 f"correspondences; there is no view 2")
            return _h5_rays(g, file)
        if "view1" in g or "view2" in g:
            # Both views and the truth are read and checked: a set whose other view or truth
            # is broken is broken (and estimate would refuse it).
            corr = _h5_correspondences(g, file)
            return corr.view1 if view in (None, 1) else corr.view2
        raise InputError(f"{_h5_location(g, file)}: holds neither a ray set (origins and "
                         f"directions, or plucker) nor a correspondence set (view1, view2)"
                         f"{_h5_hint(f)}")


def _read_h5_correspondences(file: str, group: str | None) -> CorrespondenceSet:
    """The correspondence set of ``file`` at ``group``, with its truth when it has one."""
    with _open_h5(file) as f:
        return _h5_correspondences(_h5_group(f, file, group), file)


def _read_h5_groups(file: str) -> list[str]:
    """Every correspondence group of ``file``, in natural order."""
    with _open_h5(file) as f:
        return _correspondence_groups(f)
