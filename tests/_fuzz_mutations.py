"""The mutations of tests/_fuzz.py: each breaks (or, marked "valid", only reshapes) a valid
file and says which exit statuses the contract allows for the result.

A CSV or HDF5 mutation is ``f(rng, base, target, command) -> Mutant`` (it writes ``target``);
a JSON mutation is ``f(rng, obj, key) -> Mutant`` (``obj`` the parsed valid JSON, ``key`` what
it is: "truth", "pose" or "classify"); an option entry is ``f(rng, folder, index) -> (value,
expect)``. ``expect`` is a set of exit statuses, or "valid" (what the command gives on valid
input: 0, or 1 for a failed answer).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import stat
from pathlib import Path

import h5py
import numpy as np

ANY = frozenset({0, 1, 2})
BAD = frozenset({2})
VALID = "valid"


@dataclasses.dataclass
class Mutant:
    what: str
    expect: object                      # frozenset of exit codes, or VALID
    body: bytes | None = None           # JSON mutations: the file's bytes


def _pick(rng, seq):
    return seq[int(rng.integers(len(seq)))]


# --------------------------------------------------------------------------------------------
# CSV

RAY_NAMES = {"ox", "oy", "oz", "dx", "dy", "dz", "ax", "ay", "az", "bx", "by", "bz"}
DIRECTION = {"origins": ("dx", "dy", "dz"), "plucker": ("ax", "ay", "az")}

#: Cell values that no reader may accept in a ray column.
BAD_CELLS = ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e300",
             "1e99999", "", "abc", "0x1p3", "1_0", "--1", "1e", ".", "true", "9" * 400,
             "1" * 100_000, "1,5", "\x00", "\u00a0"]
#: Cell values that may be valid or rejected; either way, no crash and no NaN result.
EDGE_CELLS = ["0", "-0", "1e-320", "5e-324", "1e30", "-1e29", "1e-30", "  1.5  ", "+2", "1E3",
              "1e15", "-1e-15", "0.0000001", '"1.5"']


class _Csv:
    """A CSV file as header and rows of cells (the base files have no comments)."""

    def __init__(self, path: Path):
        lines = path.read_text().splitlines()
        self.header = lines[0].split(",")
        self.rows = [line.split(",") for line in lines[1:] if line]

    def ray_columns(self):
        return [k for k, c in enumerate(self.header) if c.rstrip("12") in RAY_NAMES]

    def text(self) -> str:
        return "\n".join(",".join(r) for r in [self.header] + self.rows) + "\n"

    def write(self, target: Path, what: str, expect) -> Mutant:
        target.write_text(self.text())
        return Mutant(what, expect)


def csv_cell(rng, base, target, command):
    csv = _Csv(base)
    bad = rng.random() < 0.7
    value = _pick(rng, BAD_CELLS if bad else EDGE_CELLS)
    row, col = int(rng.integers(len(csv.rows))), _pick(rng, csv.ray_columns())
    csv.rows[row][col] = value
    return csv.write(target, f"cell {csv.header[col]} row {row} = {value[:20]!r}",
                     BAD if bad else ANY)


def csv_view2_not_finite(rng, base, target, command):
    csv = _Csv(base)
    cols = [k for k in csv.ray_columns() if csv.header[k].endswith("2")] or csv.ray_columns()
    row, col = int(rng.integers(len(csv.rows))), _pick(rng, cols)
    csv.rows[row][col] = _pick(rng, ["nan", "inf", "-inf", "1e300"])
    return csv.write(target, f"non-finite {csv.header[col]} row {row}", BAD)


def csv_zero_direction(rng, base, target, command):
    csv = _Csv(base)
    suffix = _pick(rng, ["1", "2"]) if csv.header[0].endswith("1") else ""
    names = [n + suffix for n in DIRECTION["plucker" if "ax" + suffix in csv.header
                                            else "origins"]]
    row = int(rng.integers(len(csv.rows)))
    for name in names:
        csv.rows[row][csv.header.index(name)] = _pick(rng, ["0", "0.0", "-0"])
    return csv.write(target, f"zero direction {names[0]} row {row}", BAD)


def csv_row_length(rng, base, target, command):
    csv = _Csv(base)
    row = int(rng.integers(len(csv.rows)))
    if rng.random() < 0.5:
        del csv.rows[row][int(rng.integers(len(csv.rows[row])))]
        what = "a field dropped"
    else:
        csv.rows[row].insert(int(rng.integers(len(csv.rows[row]) + 1)), "0.5")
        what = "a field added"
    return csv.write(target, f"{what} in row {row}", BAD)


def csv_duplicate_column(rng, base, target, command):
    csv = _Csv(base)
    col = _pick(rng, csv.ray_columns())
    at = int(rng.integers(len(csv.header) + 1))
    for r in [csv.header] + csv.rows:
        r.insert(at, r[col])
    return csv.write(target, f"column {csv.header[at]} duplicated", BAD)


def csv_drop_column(rng, base, target, command):
    csv = _Csv(base)
    col = _pick(rng, csv.ray_columns())
    name = csv.header[col]
    for r in [csv.header] + csv.rows:
        del r[col]
    return csv.write(target, f"column {name} dropped", BAD)


def csv_shuffle_columns(rng, base, target, command):
    csv = _Csv(base)
    order = rng.permutation(len(csv.header))
    csv.header = [csv.header[k] for k in order]
    csv.rows = [[r[k] for k in order] for r in csv.rows]
    return csv.write(target, "columns shuffled", VALID)


def csv_mixed_forms(rng, base, target, command):
    """The other form's columns beside a view's own (computed right, so only the mixing is
    wrong)."""
    csv = _Csv(base)
    suffix = _pick(rng, ["1", "2"]) if csv.header[0].endswith("1") else ""
    values = np.array(csv.rows, dtype=float)
    col = {c: k for k, c in enumerate(csv.header)}
    if "ox" + suffix in col:
        o = values[:, [col[c + suffix] for c in ("ox", "oy", "oz")]]
        d = values[:, [col[c + suffix] for c in ("dx", "dy", "dz")]]
        extra, names = np.hstack([d, np.cross(d, o)]), ("ax", "ay", "az", "bx", "by", "bz")
    else:
        a = values[:, [col[c + suffix] for c in ("ax", "ay", "az")]]
        b = values[:, [col[c + suffix] for c in ("bx", "by", "bz")]]
        extra = np.hstack([np.cross(b, a) / np.sum(a * a, axis=1)[:, None], a])
        names = ("ox", "oy", "oz", "dx", "dy", "dz")
    csv.header += [n + suffix for n in names]
    csv.rows = [r + [repr(float(v)) for v in e] for r, e in zip(csv.rows, extra)]
    return csv.write(target, f"both forms for view {suffix or '(rays)'}", BAD)


def csv_truncate(rng, base, target, command):
    data = base.read_bytes()
    cut = int(rng.integers(len(data)))
    target.write_bytes(data[:cut])
    return Mutant(f"truncated at byte {cut} of {len(data)}", ANY)


def csv_bitflip(rng, base, target, command):
    data = bytearray(base.read_bytes())
    for _ in range(int(rng.integers(1, 4))):
        k = int(rng.integers(len(data)))
        data[k] ^= 1 << int(rng.integers(8))
    target.write_bytes(bytes(data))
    return Mutant("bit flips", ANY)


def csv_empty(rng, base, target, command):
    csv = _Csv(base)
    body = _pick(rng, ["", "\n", "   \n\n", "# only a comment\n", ",".join(csv.header) + "\n",
                       "# " + ",".join(csv.header) + "\n", "\ufeff", "\x00" * 64])
    target.write_text(body)
    return Mutant(f"empty-like {body[:20]!r}", BAD)


def csv_garbage(rng, base, target, command):
    n = int(rng.integers(1, 3000))
    target.write_bytes(rng.integers(0, 256, size=n, dtype=np.uint8).tobytes())
    return Mutant(f"{n} random bytes", BAD)


def csv_few_rows(rng, base, target, command):
    csv = _Csv(base)
    k = int(rng.integers(1, 7))
    csv.rows = csv.rows[:k]
    # estimate: below 4 (Table 3's smallest minimum) is bad input; classify needs 2 rays.
    expect = {"estimate": BAD if k < 4 else ANY, "classify": BAD if k < 2 else ANY}
    return csv.write(target, f"{k} rows", expect.get(command, VALID))


def csv_header_spelling(rng, base, target, command):
    csv = _Csv(base)
    how = _pick(rng, ["upper", "quoted", "spaced"])
    csv.header = [{"upper": c.upper(), "quoted": f'"{c}"', "spaced": f"  {c} "}[how]
                  for c in csv.header]
    return csv.write(target, f"header {how}", VALID)


def csv_line_endings(rng, base, target, command):
    text = base.read_text()
    how = _pick(rng, ["crlf", "bom", "comments", "blank lines"])
    if how == "crlf":
        text = text.replace("\n", "\r\n")
    elif how == "bom":
        text = "\ufeff" + text
    else:
        extra = "# a comment, with commas\n" if how == "comments" else "\n  \n"
        lines = text.splitlines(keepends=True)
        at = int(rng.integers(1, len(lines)))
        text = "".join(lines[:at]) + extra + "".join(lines[at:])
    target.write_text(text)
    return Mutant(f"reformatted: {how}", VALID)


def csv_camera(rng, base, target, command):
    csv = _Csv(base)
    names = ["cam1", "cam2"] if csv.header[0].endswith("1") else ["camera"]
    bad = rng.random() < 0.7
    value = _pick(rng, ["1.5", "nan", "inf", "1e30", "x", "", "1e300"] if bad
                  else ["0", "3", "-1", "2.0", "1e3"])
    csv.header += names
    row = int(rng.integers(len(csv.rows)))
    csv.rows = [r + ["0"] * len(names) for r in csv.rows]
    csv.rows[row][-1] = value
    return csv.write(target, f"{names[-1]} row {row} = {value!r}", BAD if bad else VALID)


def csv_not_utf8(rng, base, target, command):
    data = bytearray(base.read_bytes())
    k = int(rng.integers(len(data)))
    data[k:k] = _pick(rng, [b"\xff", b"\xc3", b"\x81\x82", b"\xed\xa0\x80"])
    target.write_bytes(bytes(data))
    return Mutant(f"invalid UTF-8 at byte {k}", BAD)


def csv_second_header(rng, base, target, command):
    csv = _Csv(base)
    csv.rows.insert(int(rng.integers(1, len(csv.rows))), list(csv.header))
    return csv.write(target, "header repeated among the rows", BAD)


def csv_separator(rng, base, target, command):
    sep = _pick(rng, [";", "\t", " ", "|"])
    target.write_text(base.read_text().replace(",", sep))
    return Mutant(f"separator {sep!r}", BAD)


def csv_unknown_column(rng, base, target, command):
    """An extra column gencam does not know (ids, pixels): ignored, but the row lengths still
    count."""
    csv = _Csv(base)
    at = int(rng.integers(len(csv.header) + 1))
    value = _pick(rng, ["img_001", "nan", "12", ""])
    for r in csv.rows:
        r.insert(at, value)
    csv.header.insert(at, "pixel_id")
    if rng.random() < 0.5:
        return csv.write(target, f"unknown column {value!r}", VALID)
    row = int(rng.integers(len(csv.rows)))
    csv.rows[row].pop() if rng.random() < 0.5 else csv.rows[row].append("7")
    return csv.write(target, f"unknown column, row {row} of the wrong length", BAD)


CSV_MUTATIONS = [csv_cell, csv_cell, csv_cell, csv_view2_not_finite, csv_zero_direction,
                 csv_row_length, csv_duplicate_column, csv_drop_column, csv_shuffle_columns,
                 csv_mixed_forms, csv_truncate, csv_bitflip, csv_empty, csv_garbage,
                 csv_few_rows, csv_header_spelling, csv_line_endings, csv_camera, csv_not_utf8,
                 csv_second_header, csv_separator, csv_unknown_column]


# --------------------------------------------------------------------------------------------
# HDF5


def _ray_groups(f: h5py.File) -> list[str]:
    return ["view1", "view2"] if "view1" in f else ["/"]


def _ray_dataset(rng, f):
    group = f[_pick(rng, _ray_groups(f))]
    key = _pick(rng, [k for k in ("origins", "directions", "plucker") if k in group])
    return group, key


@contextlib.contextmanager
def _edited(base, target):
    """A copy of the HDF5 file ``base`` at ``target``, open for editing."""
    shutil.copyfile(base, target)
    with h5py.File(target, "a") as f:
        yield f


def _replace(group, key, value, **kwargs):
    del group[key]
    group.create_dataset(key, data=value, **kwargs)


def h5_bytes(rng, base, target, command):
    data = bytearray(base.read_bytes())
    how = _pick(rng, ["flip", "flip", "zero", "truncate"])
    if how == "flip":
        for _ in range(int(rng.integers(1, 20))):
            k = int(rng.integers(len(data)))
            data[k] ^= 1 << int(rng.integers(8))
    elif how == "zero":
        k, n = int(rng.integers(len(data))), int(rng.integers(8, 4096))
        data[k:k + n] = bytes(len(data[k:k + n]))
    else:
        del data[int(rng.integers(len(data))):]
    target.write_bytes(bytes(data))
    return Mutant(f"HDF5 bytes: {how}", ANY)


def h5_values(rng, base, target, command):
    value = _pick(rng, [np.nan, np.inf, -np.inf, 1e300, -1e308, 1e31])
    with _edited(base, target) as f:
        group, key = _ray_dataset(rng, f)
        name = group.name
        arr = group[key][()]
        arr[int(rng.integers(len(arr))), int(rng.integers(arr.shape[1]))] = value
        _replace(group, key, arr)
    return Mutant(f"{name}/{key} holds {value}", BAD)


def h5_zero_direction(rng, base, target, command):
    with _edited(base, target) as f:
        name = _pick(rng, _ray_groups(f))
        group = f[name]
        key = "plucker" if "plucker" in group else "directions"
        arr = group[key][()]
        arr[int(rng.integers(len(arr))), :3] = 0
        _replace(group, key, arr)
    return Mutant(f"{name}: zero direction", BAD)


def h5_shape_or_type(rng, base, target, command):
    with _edited(base, target) as f:
        group, key = _ray_dataset(rng, f)
        name = group.name
        arr = group[key][()]
        n = len(arr)
        how = _pick(rng, ["(N,2)", "(N,4)", "(N,)", "scalar", "(N,3,1)", "empty", "strings",
                          "complex", "bool", "compound", "vlen", "group", "float16", "int8"])
        if how == "group":
            del group[key]
            group.create_group(key)
        elif how == "vlen":
            del group[key]
            group.create_dataset(key, data=np.array(["a"] * n, dtype=h5py.string_dtype()))
        else:
            value = {"(N,2)": lambda: arr[:, :2], "(N,4)": lambda: np.hstack([arr, arr[:, :1]]),
                     "(N,)": lambda: arr[:, 0], "scalar": lambda: np.float64(1.0),
                     "(N,3,1)": lambda: arr[..., None], "empty": lambda: arr[:0],
                     "strings": lambda: arr.astype("S8"), "complex": lambda: arr + 0j,
                     "bool": lambda: arr > 0,
                     "compound": lambda: np.zeros(n, dtype=[("x", "f8"), ("y", "i4")]),
                     "float16": lambda: arr.astype(np.float16),
                     "int8": lambda: np.clip(np.round(arr * 10), -100, 100).astype(np.int8),
                     }[how]()
            _replace(group, key, value)
    expect = ANY if how in ("float16", "int8") else BAD
    return Mutant(f"{name}/{key} as {how}", expect)


def h5_structure(rng, base, target, command):
    with _edited(base, target) as f:
        group, key = _ray_dataset(rng, f)
        name = group.name
        n = len(group[key])
        how = _pick(rng, ["delete", "both forms", "soft link", "external link", "unequal", "huge",
                          "camera float", "camera nan", "camera length", "camera 2-D",
                          "camera int", "view as dataset", "attribute"])
        if how == "delete":
            del group[key]
        elif how == "both forms":
            other = "plucker" if key != "plucker" else "origins"
            group.create_dataset(other, data=np.ones((n, 6 if other == "plucker" else 3)))
        elif how == "soft link":
            del group[key]
            group[key] = h5py.SoftLink("/nowhere/at/all")
        elif how == "external link":
            del group[key]
            group[key] = h5py.ExternalLink("missing_file.h5", "/x")
        elif how == "huge":                              # declared, never written
            width = group[key].shape[1]
            del group[key]
            group.create_dataset(key, shape=(int(_pick(rng, [10**7, 10**10, 2**40])), width),
                                 chunks=(1000, width), dtype="f8")
        elif how == "unequal":
            _replace(group, key, group[key][()][:-1])
        elif how.startswith("camera"):
            value = {"camera float": np.full(n, 0.5), "camera nan": np.full(n, np.nan),
                     "camera length": np.zeros(n + 1, dtype=np.int64),
                     "camera 2-D": np.zeros((n, 2), dtype=np.int64),
                     "camera int": np.arange(n) % 3}[how]
            if "camera" in group:
                del group["camera"]
            group.create_dataset("camera", data=value)
        elif how == "view as dataset" and name != "/":
            del f[name]
            f.create_dataset(name, data=np.zeros((n, 6)))
        else:
            how = "attribute"
            group.attrs["junk"] = np.arange(5)
    expect = VALID if how in ("camera int", "attribute") else BAD
    return Mutant(f"{name}/{key}: {how}", expect)


def h5_truth(rng, base, target, command):
    with _edited(base, target) as f:
        if "truth" not in f:
            return Mutant("no truth to break", VALID)
        how = _pick(rng, ["R scaled", "R shape", "R nan", "t huge", "t strings", "as dataset",
                          "t missing", "R reflection"])
        R, t = f["truth/R"][()], f["truth/t"][()]
        values = {"R scaled": (2 * R, t), "R shape": (R[:2], t), "R nan": (R * np.nan, t),
                  "t huge": (R, t * 1e300), "t strings": (R, np.array([b"a", b"b", b"c"])),
                  "R reflection": (-R, t)}
        del f["truth"]
        if how == "as dataset":
            f.create_dataset("truth", data=np.zeros(3))
        elif how == "t missing":
            f.create_dataset("truth/R", data=R)
        else:
            f.create_dataset("truth/R", data=values[how][0])
            f.create_dataset("truth/t", data=values[how][1])
    # Readers check the whole set: classify refuses a broken truth as estimate and check do.
    return Mutant(f"truth: {how}", BAD)


H5_MUTATIONS = [h5_bytes, h5_bytes, h5_bytes, h5_values, h5_values, h5_zero_direction,
                h5_shape_or_type, h5_shape_or_type, h5_structure, h5_structure, h5_truth]


# --------------------------------------------------------------------------------------------
# JSON


def _dumps(obj) -> bytes:
    return json.dumps(obj).encode()


def json_number(rng, obj, key):
    """A pose entry replaced: huge integers, NaN literals, wrong types, huge values."""
    if key == "classify":
        return json_structure(rng, obj, key)
    name = _pick(rng, ["R", "t"])
    token = _pick(rng, ["1" + "0" * 400, "-" + "9" * 5000, "NaN", "Infinity", "-Infinity",
                        '"1.0"', "null", "true", "[]", "{}", "1e400", "1e300"])
    placeholder = 12345.678901
    value = np.array(obj[name], dtype=object)
    flat = value.reshape(-1)
    flat[int(rng.integers(flat.size))] = placeholder
    obj[name] = value.tolist()
    body = json.dumps(obj).replace(repr(placeholder), token, 1)
    return Mutant(f"{name} entry {token[:12]}", BAD, body.encode())


def json_deep(rng, obj, key):
    depth = int(_pick(rng, [1000, 100_000, 1_000_000]))
    where = _pick(rng, ["whole", "R", "t"]) if key != "classify" else "whole"
    deep = "[" * depth + "]" * depth
    if where == "whole":
        return Mutant(f"nested {depth} deep", BAD, deep.encode())
    placeholder = "__deep__"
    obj[where] = placeholder
    body = json.dumps(obj).replace(f'"{placeholder}"', deep)
    return Mutant(f"{where} nested {depth} deep", BAD, body.encode())


def json_shape(rng, obj, key):
    if key == "classify":
        return json_structure(rng, obj, key)
    name = _pick(rng, ["R", "t"])
    value = _pick(rng, [[1, 2], [[1, 0], [0, 1]], [[1, 0, 0]] * 4, 5, "R", None, [],
                        [[1, 0, 0], [0, 1, 0], [0, 0]], list(range(100_000)), {"x": 1}])
    obj[name] = value
    return Mutant(f"{name} = {json.dumps(value)[:30]}", BAD, _dumps(obj))


def json_pose_values(rng, obj, key):
    if key == "classify":
        return json_structure(rng, obj, key)
    how = _pick(rng, ["R scaled", "R reflection", "R perturbed 1e-9", "t 1e300", "t 1e31",
                      "extra keys", "duplicate key", "determined bad", "determined scale"])
    R, t = np.array(obj["R"]), np.array(obj["t"])
    expect = BAD
    if how == "R scaled":
        obj["R"] = (R * 1.01).tolist()
    elif how == "R reflection":
        obj["R"] = (-R).tolist()
    elif how == "R perturbed 1e-9":
        obj["R"] = (R + 1e-9).tolist()
        expect = VALID
    elif how.startswith("t "):
        obj["t"] = (t * float(how[2:])).tolist()
    elif how == "extra keys":
        obj["comment"], obj["nested"] = "hello", {"a": [1, 2, {"b": None}]}
        expect = VALID
    elif how == "duplicate key":
        body = json.dumps(obj)[:-1] + ', "t": ' + json.dumps(t.tolist()) + "}"
        return Mutant(how, VALID, body.encode())
    elif how == "determined bad":
        obj["determined"] = _pick(rng, ["yes", [True], 1])
        expect = BAD if key == "pose" else VALID
    else:
        obj["determined"] = {"rotation": True, "translation": True, "scale": False}
        expect = VALID
    return Mutant(f"pose: {how}", expect, _dumps(obj))


def json_text(rng, obj, key):
    body = json.dumps(obj).encode()
    how = _pick(rng, ["empty", "whitespace", "truncated", "garbage", "utf-16", "list",
                      "number", "string", "null", "bom", "trailing comma", "comments"])
    body = {"empty": b"", "whitespace": b"  \n\t ", "truncated": body[:len(body) // 2],
            "garbage": bytes(rng.integers(0, 256, size=200, dtype=np.uint8)),
            "utf-16": json.dumps(obj).encode("utf-16"), "list": b"[1, 2, 3]",
            "number": b"42", "string": b'"R"', "null": b"null", "bom": b"\xef\xbb\xbf" + body,
            "trailing comma": body[:-1] + b",}", "comments": b"// pose\n" + body}[how]
    return Mutant(f"JSON text: {how}", ANY if how == "bom" else BAD, body)


def json_structure(rng, obj, key):
    """A classify result (or pose) with keys dropped, renamed or retyped."""
    keys = list(obj)
    name = _pick(rng, keys)
    how = _pick(rng, ["drop", "null", "string", "number", "list"])
    if how == "drop":
        del obj[name]
    else:
        obj[name] = {"null": None, "string": "x", "number": 1e300, "list": [1, [2]]}[how]
    essential = {"R", "t"} if key != "classify" else {"class"}
    expect = BAD if name in essential else ANY
    if key == "pose" and name == "determined" and how != "null" and how != "drop":
        expect = BAD
    return Mutant(f"{key} key {name}: {how}", expect, _dumps(obj))


def json_leaf(rng, obj, key):
    """A number anywhere in the object (a classify result's primitive, a pose) replaced by a
    huge, tiny, non-finite or non-numeric value, or a list cut short."""
    leaves = []

    def walk(value, path):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, path + [k])
        elif isinstance(value, list):
            for k, v in enumerate(value):
                walk(v, path + [k])
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            leaves.append(path)

    walk(obj, [])
    path = _pick(rng, leaves)
    parent = obj
    for k in path[:-1]:
        parent = parent[k]
    placeholder = 12345.678901
    token = _pick(rng, ["1" + "0" * 400, "1e300", "-1e308", "NaN", "Infinity", "0", "1e-320",
                        '"x"', "null", "[]", "CUT"])
    if token == "CUT" and isinstance(parent, list):
        parent.pop()
        return Mutant(f"{key}: list at {path[:-1]} cut short", ANY, _dumps(obj))
    parent[path[-1]] = placeholder
    body = json.dumps(obj).replace(repr(placeholder), "0" if token == "CUT" else token, 1)
    return Mutant(f"{key}: {path} = {token[:12]}", ANY, body.encode())


JSON_MUTATIONS = [json_number, json_number, json_deep, json_shape, json_pose_values,
                  json_text, json_structure, json_leaf, json_leaf]


# --------------------------------------------------------------------------------------------
# Options: name -> f(rng, folder, index) -> (value or None for a flag, expect)


def _choices(pairs):
    def pick(rng, folder, index):
        return pairs[int(rng.integers(len(pairs)))]
    return pick


DISTANCE = [("-1", BAD), ("nan", BAD), ("inf", BAD), ("-inf", BAD), ("1e300", BAD),
            ("abc", BAD), ("", BAD), ("0x10", BAD), ("1e-300", ANY), ("0.01", ANY),
            ("1e29", ANY)]
ANGLE_DEG = [("-1", BAD), ("nan", BAD), ("inf", BAD), ("1e300", BAD), ("181", BAD),
             ("abc", BAD), ("0", ANY), ("0.5", ANY), ("90", ANY)]
SEED = [("-1", BAD), ("abc", BAD), ("1e3", BAD), ("1.5", BAD), ("0", VALID), ("7", VALID),
        (str(2**32), ANY), (str(2**64), ANY), ("9" * 100, ANY)]


def _output(rng, folder: Path, index: int):
    how = _pick(rng, ["dir", "missing dir", "dev null", "read-only", "symlink", "dangling",
                      "stdout", "file"])
    if how == "dir":
        return str(folder), BAD
    if how == "missing dir":
        return str(folder / "no" / "such" / "out.json"), BAD
    if how == "dev null":
        # Only while it is the device: a regular file there (a broken machine) is not ours.
        return ("/dev/null" if stat.S_ISCHR(os.stat("/dev/null").st_mode) else "-"), ANY
    if how == "stdout":
        return "-", ANY
    target = folder / f"o{index}.txt"
    target.write_text("keep me\n")
    if how == "read-only":
        target.chmod(0o444)
        return str(target), BAD
    if how == "symlink":
        link = folder / f"link{index}.txt"
        link.symlink_to(target)
        return str(link), ANY
    if how == "dangling":
        link = folder / f"dangling{index}.txt"
        link.symlink_to(folder / f"nowhere{index}.txt")
        return str(link), ANY
    return str(target), ANY


def _pose_option(rng, folder: Path, index: int):
    how = _pick(rng, ["truth", "missing", "dir", "stdin"])
    return {"truth": ("truth", ANY), "missing": (str(folder / "none.json"), BAD),
            "dir": (str(folder), BAD), "stdin": ("-", BAD)}[how]


CLASS_NAMES = ["central", "axial", "x_slit", "non_central", "central_infinite",
               "axial_infinite", "x_slit_infinite"]

OPTION_VALUES = {
    "--tol": _choices(DISTANCE + [("0", ANY)]),
    "--tol-angle": _choices([("-1", BAD), ("nan", BAD), ("inf", BAD), ("1e300", BAD),
                             ("4", BAD), ("0", ANY), ("1e-6", ANY), ("0.01", ANY)]),
    "--view": _choices([("0", BAD), ("3", BAD), ("-1", BAD), ("x", BAD), ("1", ANY),
                        ("2", ANY)]),
    "--group": _choices([("/nope", BAD), ("", ANY), ("/", ANY), ("view1", ANY),
                         ("//x", BAD), ("view1/origins", BAD)]),
    "-o": _output,
    "--per-ray": _output,
    "--inliers-out": _output,
    "--seed": _choices(SEED),
    "--confidence": _choices([("0", BAD), ("1", BAD), ("1.5", BAD), ("-0.1", BAD),
                              ("nan", BAD), ("0.5", VALID), ("0.99999999", VALID)]),
    "--max-iterations": _choices([("0", BAD), ("-5", BAD), ("1", ANY), ("abc", BAD),
                                  ("1" + "0" * 30, BAD), ("100", ANY)]),
    # A threshold below every residual is exit 1 (no inliers) after all --max-iterations
    # RANSAC samples, 20-40 s on a loaded machine: tested once in test_cli_inputs, not here.
    "--threshold": _choices([d for d in DISTANCE if d[0] != "1e-300"] + [("1e-6", ANY)]),
    "--threshold-deg": _choices(ANGLE_DEG),
    # Valid forced models cost seconds (each is checked against its sub-classes): one each.
    "--model": _choices([("bogus", BAD), ("", BAD), ("central", ANY)]),
    # (A forced --model1 on these pairs takes 20-40 s on a loaded machine: the forced model is
    # checked against each of its sub-classes. Speed, not validation: left to the benchmarks.)
    "--model1": _choices([("bogus", BAD), ("Central", BAD)]),
    "--max-rms": _choices(DISTANCE + [("0", ANY)]),
    "--max-distance": _choices(DISTANCE + [("0", ANY)]),
    "--max-angle": _choices(ANGLE_DEG),
    "--max-rms-angle": _choices(ANGLE_DEG),
    "--min-inliers": _choices([("0", BAD), ("-0.5", BAD), ("1.5", BAD), ("nan", BAD),
                               ("abc", BAD), ("1", ANY), ("0.5", ANY)]),
    "--pose": _pose_option,
    "--n": _choices([("-1", BAD), ("0", BAD), ("abc", BAD), ("1e3", BAD),
                     (str(10**20), BAD), ("1", ANY), ("2", ANY), ("3", ANY), ("17", ANY)]),
    "--noise": _choices(DISTANCE + [("1e3", ANY)]),
    "--noise-deg": _choices(ANGLE_DEG),
    "--outliers": _choices([("-0.1", BAD), ("1", BAD), ("1.5", BAD), ("nan", BAD),
                            ("0.5", ANY), ("0.95", ANY)]),
    "--class1": _choices([("bogus", BAD), ("", BAD)]
                         + [(c, ANY) for c in CLASS_NAMES + ["central_1d", "single_ray",
                                                             "non_central_1d"]]),
    "--class2": _choices([("bogus", BAD)] + [(c, ANY) for c in CLASS_NAMES]),
    "--scene": _choices([("bogus", BAD), ("planar", ANY), ("random", ANY)]),
    "--motion": _choices([("bogus", BAD), ("translation", ANY)]),
    "--rig-pairs": _choices([("bogus", BAD), ("same", ANY), ("cross", ANY)]),
}
