"""JSON output shared by the command line (cli/) and batches (batch/): numpy to JSON types,
the indented form of one result, the one-line form of a JSON Lines record, and the compact
form of a large inlier mask.

Nothing here imports numpy at module level: the command line loads this module for
``--help`` too.
"""

from __future__ import annotations

import json
import math

#: Up to this many correspondences a result carries ``"inlier_mask"`` (one 0/1 per
#: correspondence); above, ``"outlier_indices"`` instead (:func:`mask_json`).
MASK_LIST_MAX = 10_000


def mask_json(inliers) -> dict:
    """The inlier mask (N,) as JSON keys: ``{"inlier_mask": [1, 0, ...]}`` for N up to
    :data:`MASK_LIST_MAX`; above, ``{"outlier_indices": [...]}``, the ascending 0-based rows
    that are not inliers (the mask is then ``i not in outlier_indices``; ``gencam estimate
    --inliers-out FILE`` writes it whole as CSV)."""
    import numpy as np

    inliers = np.asarray(inliers, dtype=bool)
    if len(inliers) <= MASK_LIST_MAX:
        return {"inlier_mask": inliers.astype(int).tolist()}
    return {"outlier_indices": np.flatnonzero(~inliers).tolist()}


def mask_from_json(obj: dict, n: int):
    """The (n,) boolean inlier mask of a result holding ``"inlier_mask"`` or
    ``"outlier_indices"`` (:func:`mask_json`); None when it holds neither."""
    import numpy as np

    if "inlier_mask" in obj:
        return np.asarray(obj["inlier_mask"], dtype=bool)
    if "outlier_indices" in obj:
        mask = np.ones(n, dtype=bool)
        mask[np.asarray(obj["outlier_indices"], dtype=np.int64)] = False
        return mask
    return None


def to_jsonable(obj):
    """Numpy arrays and scalars to lists and floats; NaN and inf to None (JSON has neither)."""
    import numpy as np

    return _convert(obj, np)


def _convert(obj, np):
    if isinstance(obj, dict):
        return {str(k): _convert(v, np) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        # Integer and boolean arrays, and finite float arrays, are JSON as they are: one
        # tolist() instead of a Python call per entry.
        if obj.dtype.kind in "biu" or (obj.dtype.kind == "f" and np.all(np.isfinite(obj))):
            return obj.tolist()
        return _convert(obj.tolist(), np)
    if isinstance(obj, (list, tuple)):
        if all(type(v) is int for v in obj):   # an index list: JSON as it is
            return list(obj)
        return [_convert(v, np) for v in obj]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def dumps(obj) -> str:
    """Indented JSON whose innermost lists (a row of R, t, a mask) stay on one line, so a 3x3
    matrix reads as three rows."""
    return _format(to_jsonable(obj), "")


def _format(obj, pad: str) -> str:
    inner = pad + "  "
    if isinstance(obj, dict) and obj:
        items = [f"{inner}{json.dumps(k)}: {_format(v, inner)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list) and any(isinstance(v, (dict, list)) for v in obj):
        return "[\n" + ",\n".join(inner + _format(v, inner) for v in obj) + "\n" + pad + "]"
    return json.dumps(obj, allow_nan=False)


def dumps_record(record: dict) -> str:
    """One record as one line of JSON (NaN and inf as null, numpy as lists)."""
    return json.dumps(to_jsonable(record), allow_nan=False, separators=(",", ":"))
