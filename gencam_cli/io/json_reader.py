"""JSON reading: whole text files, JSON objects, poses (``"R"``, ``"t"``), and the range check
of numbers in a JSON value."""

from __future__ import annotations

import json

import numpy as np

from ..errors import InputError
from ..rays import Pose
from .paths import _display, _one_line, _read_stdin
from .values import MAX_ABS, _checked_pose


def _json_numbers(value, shape: tuple, key: str, where: str) -> np.ndarray:
    """A JSON value (nested lists) as a float array of ``shape``; InputError otherwise."""
    def bad(entry):
        return entry is None or isinstance(entry, bool) or not isinstance(entry, (int, float))

    if value is None:
        raise InputError(f"{where}: {key} is null")
    try:
        arr = np.array(value, dtype=object)
    except ValueError:
        arr = None
    if arr is None or arr.shape != shape:
        got = "ragged" if arr is None else (arr.shape if arr.ndim else type(value).__name__)
        raise InputError(f"{where}: {key} must have shape {shape}, got {got}")
    flat = arr.reshape(-1)
    for k, entry in enumerate(flat):
        index = list(map(int, np.unravel_index(k, shape)))
        if bad(entry):
            shown = json.dumps(entry)
            shown = shown if len(shown) <= 40 else shown[:37] + "..."
            raise InputError(f"{where}: {key}{index} is {shown}, not a number")
        # Python ints are exact and unbounded: compare before converting (10**400 would
        # raise OverflowError in float()).
        if isinstance(entry, int) and abs(entry) > MAX_ABS:
            raise InputError(f"{where}: {key}{index} is an integer of {len(str(abs(entry)))} "
                             f"digits, out of range (|value| > {MAX_ABS:g})")
    return np.array(flat.tolist(), dtype=float).reshape(shape)


def read_text(path: str, kind: str = "JSON file", not_text: str = "not a text (UTF-8) JSON file",
              stdin: bool = True) -> str:
    """The whole text of a UTF-8 file (or of ``-`` where ``stdin``); InputError naming the
    file, as ``FILE: is a directory, not a KIND`` or ``FILE: NOT_TEXT``, if it cannot be read."""
    name = _display(path) if stdin else path
    try:
        if path == "-" and stdin:
            return _read_stdin()
        with open(path, encoding="utf-8") as f:
            return f.read()
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{name}: is a directory, not a {kind}") from None
    except UnicodeDecodeError:
        raise InputError(f"{name}: {not_text}") from None
    except OSError as e:
        raise InputError(f"{name}: cannot read: {e.strerror or e}") from None


def read_json(path: str) -> dict:
    """A JSON object from a file or ``-``; InputError naming the file if it is not one."""
    name = _display(path)
    text = read_text(path)
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{name}: not valid JSON: line {e.lineno}, column {e.colno}: "
                         f"{e.msg}") from None
    except RecursionError:
        raise InputError(f"{name}: not usable JSON: nested too deeply") from None
    except ValueError as e:                              # an integer of over 4300 digits
        raise InputError(f"{name}: not usable JSON: {_one_line(e).split(';')[0]}") from None
    if not isinstance(obj, dict):
        raise InputError(f"{name}: expected a JSON object, got a {type(obj).__name__}")
    return obj


def check_json_range(obj, where: str, path: str = "") -> None:
    """InputError naming the key path of the first number in a JSON value (nested dicts and
    lists) beyond :data:`MAX_ABS` in magnitude: the values a classify result or pose gives
    are coordinates, and would overflow the computations as a file's would."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            check_json_range(value, where, f"{path}.{key}" if path else str(key))
    elif isinstance(obj, list):
        for k, value in enumerate(obj):
            check_json_range(value, where, f"{path}[{k}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool) and abs(obj) > MAX_ABS:
        shown = f"{obj:.3g}" if isinstance(obj, float) else f"an integer of {len(str(obj))} digits"
        raise InputError(f"{where}: {path} is {shown}, out of range (|value| > {MAX_ABS:g})")


def read_pose(path: str) -> Pose:
    """Read a POSE.json: any JSON object with ``"R"`` (3 x 3, row-major) and ``"t"`` (3).

    An ``estimate`` result is one: when its scale is undetermined its ``t`` is the member of
    the family whose baseline (between the two centres) has unit length, which is still a
    definite value, so ``t`` must be present and numeric (null, which is how JSON output
    spells NaN, is rejected rather than guessed).

    Raises
    ------
    InputError
        Missing R or t, wrong shapes, non-numeric or non-finite entries, or R not a rotation
        (``max|R^T R - I|`` above :data:`ROTATION_TOL`, or a reflection).
    """
    return pose_from_json(read_json(path), _display(path))


def pose_from_json(obj: dict, where: str) -> Pose:
    """The Pose of a JSON object already read (e.g. by :func:`read_json`), checked as
    :func:`read_pose` checks it; ``where`` names its source in messages."""
    if ("R" not in obj or "t" not in obj) and "error" in obj:
        # An estimate that failed (exit 1 or 2) still prints its record, with the reason.
        raise InputError(f"{where}: no pose: its estimate failed ({_one_line(obj['error'])})")
    for key in ("R", "t"):
        if key not in obj:
            raise InputError(f"{where}: no key {key!r} (a pose needs \"R\" and \"t\")")
    if obj["t"] is None:
        raise InputError(f"{where}: t is null: a pose needs a translation (an estimate whose "
                         f"scale is undetermined still gives one, that of a unit baseline)")
    R = _json_numbers(obj["R"], (3, 3), "R", where)
    t = _json_numbers(obj["t"], (3,), "t", where)
    return _checked_pose(R, t, where)
