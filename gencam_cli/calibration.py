"""Calibration files -> a :class:`Rig`: camera models and where each camera sits in the rig.

Formats read (chosen from the suffix, then the content):

- **OpenCV** FileStorage YAML (``%YAML:1.0``, ``!!opencv-matrix``), FileStorage XML, or JSON
  with the same keys: one camera (``camera_matrix`` / ``K`` / ``M``, ``distortion_coefficients``
  / ``dist`` / ``D``) or a stereo pair (``K1, D1, K2, D2`` or ``M1, D1, M2, D2`` or
  ``cameraMatrix1, distCoeffs1, ...``, or ``K_left, dist_left, K_right, dist_right``, with
  ``R, T`` or ``R_left_to_right, T_left_to_right``: ``X_2 = R X_1 + T``, as
  ``cv::stereoCalibrate`` gives them). ``"distortion_model": "fisheye"`` (or
  ``"equidistant"``) selects :class:`~gencam_cli.cameras.KannalaBrandt`; an ``xi`` (``xi1``,
  ``xi2``) key, as ``cv::omnidir`` writes, :class:`~gencam_cli.cameras.UnifiedOmni`.
- **Kalibr** ``camchain.yaml``: ``cam0, cam1, ...`` with ``camera_model`` (pinhole, omni, ds),
  ``intrinsics``, ``distortion_model`` (radtan, equidistant, none), ``distortion_coeffs``,
  ``resolution`` and, from cam1 on, ``T_cn_cnm1`` (4 x 4, cam n-1 -> cam n).
- **COLMAP** ``cameras.txt`` (``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...``) with, for rigs, a
  rig file (``rig_bundle_adjuster``'s ``rig_config.json``: ``ref_camera_id``, and per camera
  ``rel_qvec`` (w, x, y, z) and ``rel_tvec``: ``X_cam = R(q) X_ref + t``).
- **gencam** JSON: ``{"cameras": [{"id", "model", parameters, "R_rig_cam", "t_rig_cam",
  "image_size"}], "units", "rig_frame"}`` for every model of :mod:`gencam_cli.cameras`
  (a ``ray_table`` camera names its HDF5 table with ``"table"``, relative to the JSON file).
- **Ray table** HDF5: ``origins`` and ``directions`` (H x W x 3), optional ``u`` (W) and
  ``v`` (H): the paper's general camera, already in its rig frame.

The rig frame is the frame of the first camera (camera 0 / cam0 / the reference camera)
unless the file says otherwise (gencam JSON). Every error is an
:class:`~gencam_cli.errors.InputError` with one line naming the file, the camera and the key.
"""

from __future__ import annotations

import json
import os
import re
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field

import numpy as np

from . import cameras
from .errors import InputError

#: Largest ``max |R^T R - I|`` accepted for a rotation of a calibration file (the ~7 digits
#: of hand-typed or float32-exported matrices pass; a scaled or sheared matrix does not).
ROTATION_TOL = 1e-6

_PIXEL_CONVENTIONS = {
    "center": "the centre of the first pixel at (0, 0) (OpenCV, Kalibr)",
    "corner": "the corner of the first pixel at (0, 0) (COLMAP)",
}


@dataclass
class RigCamera:
    """One camera of a rig.

    Attributes
    ----------
    id : int
        The number matches files use for it (``cam1``, ``cam2``, ``camera`` columns).
    name : str
        Its name in the calibration file (``cam1``, ``left``, COLMAP's camera id).
    model : object
        A model of :mod:`gencam_cli.cameras` (``unproject`` / ``project``).
    R_rig_cam, t_rig_cam : ndarray, shapes (3, 3) and (3,), or None
        ``X_rig = R_rig_cam @ X_cam + t_rig_cam``; None when the file does not place it.
    image_size : tuple of int (width, height), or None
    pixel_origin : {"center", "corner"}
        Where pixel coordinates (0, 0) sit on the first pixel: the image spans
        ``[-0.5, W - 0.5]`` (center) or ``[0, W]`` (corner).
    """

    id: int
    name: str
    model: object
    R_rig_cam: np.ndarray | None = None
    t_rig_cam: np.ndarray | None = None
    image_size: tuple | None = None
    pixel_origin: str = "center"

    def outside_image(self, uv: np.ndarray) -> np.ndarray:
        """Rows of ``uv`` (N, 2) outside the image (none when the size is unknown)."""
        if self.image_size is None:
            return np.zeros(len(uv), dtype=bool)
        lo = -0.5 if self.pixel_origin == "center" else 0.0
        W, H = self.image_size
        return ~((uv[:, 0] >= lo) & (uv[:, 0] <= lo + W) & (uv[:, 1] >= lo) & (uv[:, 1] <= lo + H))

    def to_json(self) -> dict:
        out = {"id": self.id, "name": self.name, **self.model.to_json(),
               "image_size": self.image_size,
               "pixels": _PIXEL_CONVENTIONS[self.pixel_origin]}
        if self.R_rig_cam is not None:
            out["R_rig_cam"], out["t_rig_cam"] = self.R_rig_cam, self.t_rig_cam
        return out


@dataclass
class Rig:
    """The cameras of a calibration, in one rig frame (``rig_frame`` says which)."""

    cameras: list
    file: str
    format: str
    rig_frame: str
    units: str = "those of the calibration's translations"
    notes: dict = field(default_factory=dict)

    def camera(self, camera_id: int) -> RigCamera:
        for cam in self.cameras:
            if cam.id == camera_id:
                return cam
        ids = ", ".join(str(c.id) for c in self.cameras)
        raise InputError(f"{self.file}: no camera {camera_id} (the calibration has {ids})")

    def frames_json(self) -> dict:
        return {"rig": self.rig_frame,
                "pose": "X_rig = R_rig_cam @ X_cam + t_rig_cam for each camera",
                "camera_axes": "x right, y down, z forward (the optical axis)",
                "rays": "origins in the rig frame, unit directions; Plücker (a, b) = (d, d x o)",
                "units": self.units}


# --------------------------------------------------------------------------------------------
# Small checked readers of values


def _where(file: str, camera: str | None, key: str) -> str:
    return f"{file}: camera {camera}: key {key}" if camera is not None else f"{file}: key {key}"


def _matrix(value, shape: tuple, file: str, camera, key: str, sizes=None) -> np.ndarray:
    """A finite float array of ``shape`` (a row/column vector is accepted for a vector);
    ``sizes`` lists accepted lengths for a vector of variable length."""
    where = _where(file, camera, key)
    if value is None:
        raise InputError(f"{where}: missing")
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected numbers, got {str(value)[:40]!r}") from None
    if sizes is not None:
        a = a.ravel()
        if len(a) not in sizes:
            raise InputError(f"{where}: expected {' or '.join(map(str, sizes))} numbers, got "
                             f"{len(a)}")
    elif a.shape != shape:
        if len(shape) == 1 and a.size == shape[0] and max(a.shape, default=0) == a.size:
            a = a.ravel()
        elif shape == () and a.size == 1:              # a scalar stored as a 1 x 1 matrix
            a = a.reshape(())
        else:
            raise InputError(f"{where}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{where}: not finite")
    return a


def _rotation(value, file, camera, key) -> np.ndarray:
    R = _matrix(value, (3, 3), file, camera, key)
    if np.abs(R.T @ R - np.eye(3)).max() > ROTATION_TOL or np.linalg.det(R) < 0:
        raise InputError(f"{_where(file, camera, key)}: not a rotation matrix")
    return R


def _get(d: dict, keys, file, camera, what: str | None = None):
    """The value of the first of ``keys`` present in ``d``; InputError naming them if none."""
    for key in keys:
        if key in d:
            return key, d[key]
    raise InputError(f"{_where(file, camera, what or keys[0])}: missing"
                     + (f" (or {', '.join(keys[1:])})" if len(keys) > 1 else ""))


def _model(build, file, camera, key):
    """``build()`` with a model's ValueError turned into an InputError naming the key."""
    try:
        return build()
    except ValueError as e:
        raise InputError(f"{_where(file, camera, key)}: {e}") from None


def _image_size(d: dict, file, camera):
    for key in ("image_size", "imageSize", "resolution", "size"):
        if key in d:
            size = _matrix(d[key], (2,), file, camera, key)
            return _size(size, file, camera, key)
    if "image_width" in d or "image_height" in d:
        w = _matrix(d.get("image_width"), (), file, camera, "image_width")
        h = _matrix(d.get("image_height"), (), file, camera, "image_height")
        return _size(np.array([w, h]), file, camera, "image_width")
    return None


def _size(size, file, camera, key):
    if np.any(size <= 0) or np.any(size != np.round(size)):
        raise InputError(f"{_where(file, camera, key)}: expected two positive integers "
                         f"(width, height), got {size.tolist()}")
    return int(size[0]), int(size[1])


# --------------------------------------------------------------------------------------------
# OpenCV FileStorage (YAML, XML) and JSON


def _opencv_yaml(text: str, file: str) -> dict:
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def matrix(loader, node):
        m = loader.construct_mapping(node, deep=True)
        try:
            return np.asarray(m["data"], dtype=float).reshape(int(m["rows"]), int(m["cols"]))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{file}: line {node.start_mark.line + 1}: an opencv-matrix needs "
                             f"rows, cols and rows x cols numbers in data") from None

    for tag in ("tag:yaml.org,2002:opencv-matrix", "!opencv-matrix"):
        Loader.add_constructor(tag, matrix)
    # FileStorage's "%YAML:1.0" directive is not YAML 1.1 syntax: drop it (the first line).
    text = re.sub(r"\A\s*%YAML[: ]1\.\d+[^\n]*\n", "", text)
    text = re.sub(r"^---\s*$", "", text, count=1, flags=re.M)
    try:
        obj = yaml.load(text, Loader=Loader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f"line {mark.line + 1}: " if mark is not None else ""
        raise InputError(f"{file}: {line}not valid YAML: "
                         f"{getattr(e, 'problem', None) or e}".replace("\n", " ")) from None
    if not isinstance(obj, dict):
        raise InputError(f"{file}: expected a YAML mapping of keys, got {type(obj).__name__}")
    return obj


def _opencv_xml(text: str, file: str) -> dict:
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as e:
        raise InputError(f"{file}: not valid XML: {e}") from None
    out = {}
    for node in root:
        if node.get("type_id") == "opencv-matrix":
            parts = {child.tag: (child.text or "") for child in node}
            try:
                out[node.tag] = np.array(parts["data"].split(), dtype=float).reshape(
                    int(parts["rows"]), int(parts["cols"]))
            except (KeyError, ValueError):
                raise InputError(f"{file}: key {node.tag}: an opencv-matrix needs rows, cols "
                                 f"and rows x cols numbers in data") from None
        elif len(node) == 0:
            words = (node.text or "").split()
            try:
                values = [float(w) for w in words]
                out[node.tag] = values[0] if len(values) == 1 else values
            except ValueError:
                out[node.tag] = (node.text or "").strip().strip('"')
    return out


#: Key names of the two cameras of a stereo calibration, as different tools write them:
#: (intrinsic matrix, distortion) of camera 0 and of camera 1, then rotation and translation.
_STEREO_KEYS = [
    (("K_left", "dist_left"), ("K_right", "dist_right"), ("R_left_to_right", "T_left_to_right")),
    (("cameraMatrix1", "distCoeffs1"), ("cameraMatrix2", "distCoeffs2"), ("R", "T")),
    (("M1", "D1"), ("M2", "D2"), ("R", "T")),
    (("K1", "D1"), ("K2", "D2"), ("R", "T")),
]
_MONO_K = ("camera_matrix", "cameraMatrix", "K", "M", "intrinsic_matrix")
_MONO_D = ("distortion_coefficients", "distCoeffs", "dist_coeffs", "dist", "D")


def _opencv_camera(d: dict, K_key: str, D_key: str, file: str, name: str, *, camera_id: int,
                   fisheye: bool) -> RigCamera:
    """The camera whose matrix is ``d[K_key]`` and distortion ``d[D_key]``: Mei's model when
    an ``xi`` sits beside them (cv::omnidir), Kannala-Brandt when ``fisheye``, else OpenCV's
    pinhole; its pose in the rig is set by the caller."""
    K = _matrix(d.get(K_key), (3, 3), file, name, K_key)
    xi_key = "xi" + K_key[-1] if K_key[-1] in "12" else "xi"
    if xi_key in d:                          # cv::omnidir: Mei's model, D = k1, k2, p1, p2
        xi = _matrix(d[xi_key], (), file, name, xi_key)
        D = _matrix(d.get(D_key, []), None, file, name, D_key, sizes=(4,))
        model = _model(lambda: cameras.UnifiedOmni(K, xi, D), file, name, xi_key)
    elif fisheye:
        D = _matrix(d.get(D_key, []), None, file, name, D_key, sizes=(4,))
        model = _model(lambda: cameras.KannalaBrandt(K, D), file, name, D_key)
    else:
        D = _matrix(d.get(D_key, []), None, file, name, D_key, sizes=(0, 4, 5, 8, 12, 14))
        model = _model(lambda: cameras.OpenCVPinhole(K, D), file, name, D_key)
    return RigCamera(camera_id, name, model, image_size=_image_size(d, file, name))


def _is_fisheye(d: dict) -> bool:
    model = str(d.get("distortion_model", d.get("model", ""))).lower()
    return bool(d.get("fisheye", False)) or model in ("fisheye", "equidistant", "kannala_brandt")


def opencv_rig(d: dict, file: str, fmt: str) -> Rig:
    """A Rig from the keys of an OpenCV calibration (one camera or a stereo pair)."""
    fisheye = _is_fisheye(d)
    for (K0, D0), (K1, D1), (R_key, T_key) in _STEREO_KEYS:
        if K0 in d and K1 in d:
            names = ("left", "right") if K0 == "K_left" else ("0", "1")
            cam0 = _opencv_camera(d, K0, D0, file, names[0], camera_id=0, fisheye=fisheye)
            cam1 = _opencv_camera(d, K1, D1, file, names[1], camera_id=1, fisheye=fisheye)
            R_1_0 = _rotation(d.get(R_key), file, None, R_key)
            T_1_0 = _matrix(d.get(T_key), (3,), file, None, T_key)
            cam0.R_rig_cam, cam0.t_rig_cam = np.eye(3), np.zeros(3)
            cam1.R_rig_cam, cam1.t_rig_cam = R_1_0.T, -R_1_0.T @ T_1_0
            return Rig([cam0, cam1], file, fmt, f"camera 0 ({names[0]}) of {file}")
    K_key, _ = _get(d, _MONO_K, file, None, "camera_matrix")
    D_key = next((k for k in _MONO_D if k in d), _MONO_D[0])
    cam = _opencv_camera(d, K_key, D_key, file, "0", camera_id=0, fisheye=fisheye)
    cam.R_rig_cam, cam.t_rig_cam = np.eye(3), np.zeros(3)
    return Rig([cam], file, fmt, f"the camera of {file}")


# --------------------------------------------------------------------------------------------
# Kalibr camchain.yaml


def _kalibr_model(c: dict, file: str, name: str):
    model = str(c.get("camera_model", "")).lower()
    dist = str(c.get("distortion_model", "none")).lower()
    if "camera_model" not in c:
        raise InputError(f"{_where(file, name, 'camera_model')}: missing")
    n_intr = {"pinhole": 4, "omni": 5, "ds": 6}
    if model not in n_intr:
        raise InputError(f"{_where(file, name, 'camera_model')}: unknown model {model!r} "
                         f"(gencam reads pinhole, omni, ds)")
    intr = _matrix(c.get("intrinsics"), None, file, name, "intrinsics", sizes=(n_intr[model],))
    fu, fv, pu, pv = intr[-4:]
    K = np.array([[fu, 0, pu], [0, fv, pv], [0, 0, 1.0]])
    n_dist = {"radtan": 4, "equidistant": 4, "equi": 4, "none": 0}
    allowed = {"pinhole": ("radtan", "equidistant", "equi", "none"),
               "omni": ("radtan", "none"), "ds": ("none",)}[model]
    if dist not in allowed:
        raise InputError(f"{_where(file, name, 'distortion_model')}: {dist!r} is not read with "
                         f"camera_model {model} (gencam reads {', '.join(allowed)})")
    D = _matrix(c.get("distortion_coeffs", []), None, file, name, "distortion_coeffs",
                sizes=(n_dist[dist],))
    key = "intrinsics"
    if model == "pinhole" and dist in ("equidistant", "equi"):
        return _model(lambda: cameras.KannalaBrandt(K, D), file, name, key)
    if model == "pinhole":
        return _model(lambda: cameras.OpenCVPinhole(K, D), file, name, key)
    if model == "omni":
        D = D if len(D) else np.zeros(4)
        return _model(lambda: cameras.UnifiedOmni(K, intr[0], D), file, name, key)
    return _model(lambda: cameras.DoubleSphere(K, intr[0], intr[1]), file, name, key)


def _rigid(value, file, name, key) -> tuple[np.ndarray, np.ndarray]:
    T = _matrix(value, (4, 4), file, name, key)
    if np.abs(T[3] - (0, 0, 0, 1)).max() > 1e-12:
        raise InputError(f"{_where(file, name, key)}: last row must be 0 0 0 1")
    return _rotation(T[:3, :3], file, name, key), T[:3, 3]


def kalibr_rig(d: dict, file: str) -> Rig:
    """A Rig from a Kalibr camchain: cam0 is the rig frame, ``T_cn_cnm1`` chains the rest."""
    names = sorted((k for k in d if re.fullmatch(r"cam\d+", k)), key=lambda k: int(k[3:]))
    if [int(n[3:]) for n in names] != list(range(len(names))):
        raise InputError(f"{file}: cameras must be cam0, cam1, ... without gaps, got "
                         f"{', '.join(names)}")
    R_n_0, t_n_0 = np.eye(3), np.zeros(3)                   # X_cn = R_n_0 X_c0 + t_n_0
    rig = []
    for n, name in enumerate(names):
        c = d[name]
        if not isinstance(c, dict):
            raise InputError(f"{file}: camera {name}: expected a mapping of keys")
        if n > 0:
            if "T_cn_cnm1" not in c:
                raise InputError(f"{_where(file, name, 'T_cn_cnm1')}: missing (the pose of "
                                 f"{name} from cam{n - 1})")
            R, t = _rigid(c["T_cn_cnm1"], file, name, "T_cn_cnm1")
            R_n_0, t_n_0 = R @ R_n_0, R @ t_n_0 + t
        size = _image_size(c, file, name)
        rig.append(RigCamera(n, name, _kalibr_model(c, file, name), R_n_0.T, -R_n_0.T @ t_n_0,
                             size))
    return Rig(rig, file, "kalibr", f"cam0 of {file}", "m (Kalibr's unit)")


# --------------------------------------------------------------------------------------------
# COLMAP cameras.txt and rig file


def _colmap_model(model: str, p: np.ndarray, file: str, name: str):
    """COLMAP camera model name and parameters -> a model of gencam_cli.cameras."""
    def K(fx, fy, cx, cy):
        return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])

    layouts = {
        "SIMPLE_PINHOLE": (3, lambda: cameras.OpenCVPinhole(K(p[0], p[0], p[1], p[2]))),
        "PINHOLE": (4, lambda: cameras.OpenCVPinhole(K(*p[:4]))),
        "SIMPLE_RADIAL": (4, lambda: cameras.OpenCVPinhole(K(p[0], p[0], p[1], p[2]),
                                                           [p[3], 0, 0, 0])),
        "RADIAL": (5, lambda: cameras.OpenCVPinhole(K(p[0], p[0], p[1], p[2]),
                                                    [p[3], p[4], 0, 0])),
        "OPENCV": (8, lambda: cameras.OpenCVPinhole(K(*p[:4]), p[4:8])),
        "FULL_OPENCV": (12, lambda: cameras.OpenCVPinhole(K(*p[:4]), p[4:12])),
        "OPENCV_FISHEYE": (8, lambda: cameras.KannalaBrandt(K(*p[:4]), p[4:8])),
        "SIMPLE_RADIAL_FISHEYE": (4, lambda: cameras.KannalaBrandt(
            K(p[0], p[0], p[1], p[2]), [p[3], 0, 0, 0])),
        "RADIAL_FISHEYE": (5, lambda: cameras.KannalaBrandt(
            K(p[0], p[0], p[1], p[2]), [p[3], p[4], 0, 0])),
    }
    if model not in layouts:
        raise InputError(f"{file}: camera {name}: key MODEL: unknown model {model!r} (gencam "
                         f"reads {', '.join(layouts)})")
    count, build = layouts[model]
    if len(p) != count:
        raise InputError(f"{file}: camera {name}: key PARAMS: {model} needs {count} "
                         f"parameters, got {len(p)}")
    return _model(build, file, name, "PARAMS")


def colmap_rig(text: str, file: str, rig_file: str | None = None) -> Rig:
    """A Rig from COLMAP's cameras.txt, placed by a rig file (without one, only a single
    camera gets the rig frame; the others have no pose)."""
    rig = []
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        try:
            cam_id, model, w, h = int(words[0]), words[1].upper(), int(words[2]), int(words[3])
            params = np.array(words[4:], dtype=float)
        except (IndexError, ValueError):
            raise InputError(f"{file}: line {number}: expected CAMERA_ID MODEL WIDTH HEIGHT "
                             f"PARAMS...") from None
        rig.append(RigCamera(cam_id, str(cam_id), _colmap_model(model, params, file, cam_id),
                             image_size=_size(np.array([w, h]), file, cam_id, "WIDTH HEIGHT"),
                             pixel_origin="corner"))
    if not rig:
        raise InputError(f"{file}: no cameras")
    if rig_file is None:
        if len(rig) == 1:
            rig[0].R_rig_cam, rig[0].t_rig_cam = np.eye(3), np.zeros(3)
        return Rig(rig, file, "colmap", f"camera {rig[0].id} of {file}")
    ref = _colmap_rig_poses(rig, rig_file)
    return Rig(rig, file, "colmap", f"the reference camera {ref} of {rig_file}")


def _colmap_rig_poses(rig: list, rig_file: str) -> int:
    """Set R_rig_cam, t_rig_cam of the cameras from a rig_config.json; return the reference."""
    try:
        config = json.loads(_read_text(rig_file))
    except json.JSONDecodeError as e:
        raise InputError(f"{rig_file}: not valid JSON (a rig_config.json): line {e.lineno}, "
                         f"column {e.colno}: {e.msg}") from None
    config = config.get("rigs", [config]) if isinstance(config, dict) else config
    if not isinstance(config, list) or not all(isinstance(c, dict) for c in config):
        raise InputError(f"{rig_file}: expected a list of rigs (rig_config.json)")
    if len(config) != 1:
        raise InputError(f"{rig_file}: expected one rig, got {len(config)}")
    cfg = config[0]
    ref = _get(cfg, ("ref_camera_id",), rig_file, None)[1]
    by_id = {cam.id: cam for cam in rig}
    for entry in cfg.get("cameras", []):
        cid = _get(entry, ("camera_id",), rig_file, None)[1]
        if cid not in by_id:
            raise InputError(f"{rig_file}: camera {cid}: key camera_id: not in the cameras file")
        if cid == ref:
            R, t = np.eye(3), np.zeros(3)
        else:
            q = _matrix(_get(entry, ("rel_qvec", "cam_from_rig_rotation"), rig_file, cid)[1],
                        (4,), rig_file, cid, "rel_qvec")
            t = _matrix(_get(entry, ("rel_tvec", "cam_from_rig_translation"), rig_file, cid)[1],
                        (3,), rig_file, cid, "rel_tvec")
            if not np.isclose(np.linalg.norm(q), 1, atol=1e-6):
                raise InputError(f"{_where(rig_file, cid, 'rel_qvec')}: not a unit quaternion")
            R = _quaternion_wxyz(q)
        by_id[cid].R_rig_cam, by_id[cid].t_rig_cam = R.T, -R.T @ t   # cam_from_ref inverted
    return ref


def _quaternion_wxyz(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


# --------------------------------------------------------------------------------------------
# gencam JSON and ray tables


def read_ray_table(path: str, camera=None) -> cameras.RayTable:
    """The ray table of an HDF5 file: ``origins``, ``directions`` (H, W, 3) with optional
    ``u`` (W) and ``v`` (H), or (H x W, 3) in row-major grid order with ``u`` and ``v``
    required (then the file is also a ray set that ``gencam classify`` reads)."""
    import h5py

    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if not h5py.is_hdf5(path):
        raise InputError(f"{path}: not an HDF5 ray table")
    with h5py.File(path, "r") as f:
        arrays = {}
        for key in ("origins", "directions", "u", "v"):
            if key in f:
                arrays[key] = np.asarray(f[key], dtype=float)
            elif key in ("origins", "directions"):
                raise InputError(f"{_where(path, camera, key)}: missing")
    o, d = arrays["origins"], arrays["directions"]
    if o.ndim == 2:
        if "u" not in arrays or "v" not in arrays:
            raise InputError(f"{_where(path, camera, 'u')}: missing (a flat table of "
                             f"{len(o)} rays needs the grid's u and v)")
        grid = (arrays["v"].size, arrays["u"].size, 3)
        if o.shape != (grid[0] * grid[1], 3) or d.shape != o.shape:
            raise InputError(f"{_where(path, camera, 'origins')}: expected shape "
                             f"({grid[0] * grid[1]}, 3) for the {grid[0]} x {grid[1]} grid of "
                             f"v and u, got {o.shape} and directions {d.shape}")
        arrays["origins"], arrays["directions"] = o.reshape(grid), d.reshape(grid)
    return _model(lambda: cameras.RayTable(arrays["origins"], arrays["directions"],
                                           arrays.get("u"), arrays.get("v")),
                  path, camera, "origins")


def _gencam_model(c: dict, file: str, name: str):
    kind = _get(c, ("model",), file, name)[1]
    if kind not in cameras.MODELS:
        raise InputError(f"{_where(file, name, 'model')}: unknown model {kind!r} (gencam "
                         f"reads {', '.join(cameras.MODELS)})")
    if kind == "ray_table":
        table = _get(c, ("table",), file, name)[1]
        return read_ray_table(os.path.join(os.path.dirname(file), str(table)), name)
    if kind == "push_broom":
        args = {k: _matrix(_get(c, (k,), file, name)[1], (), file, name, k)
                for k in ("f", "cu")}
        velocity = _matrix(_get(c, ("velocity",), file, name)[1], (3,), file, name, "velocity")
        v0 = _matrix(c.get("v0", 0.0), (), file, name, "v0")
        return _model(lambda: cameras.PushBroom(args["f"], args["cu"], velocity, v0),
                      file, name, "velocity")
    K = _matrix(_get(c, ("K",), file, name)[1], (3, 3), file, name, "K")
    scalars = {k: _matrix(_get(c, (k,), file, name)[1], (), file, name, k)
               for k in {"unified_omni": ("xi",), "double_sphere": ("xi", "alpha")}.get(kind, ())}
    sizes = {"opencv_pinhole": (0, 4, 5, 8, 12, 14), "kannala_brandt": (4,),
             "unified_omni": (4,)}.get(kind)
    D = _matrix(c.get("distortion", [0.0] * 4 if kind == "unified_omni" else []), None,
                file, name, "distortion", sizes=sizes) if sizes else None
    build = {"opencv_pinhole": lambda: cameras.OpenCVPinhole(K, D),
             "kannala_brandt": lambda: cameras.KannalaBrandt(K, D),
             "unified_omni": lambda: cameras.UnifiedOmni(K, scalars["xi"], D),
             "double_sphere": lambda: cameras.DoubleSphere(K, scalars["xi"], scalars["alpha"]),
             "orthographic": lambda: cameras.Orthographic(K)}[kind]
    return _model(build, file, name, "K")


def gencam_rig(d: dict, file: str) -> Rig:
    """A Rig from gencam's calibration JSON (``"cameras"``: a list of camera objects)."""
    entries = d["cameras"]
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{file}: key cameras: expected a non-empty list of cameras")
    rig = []
    for k, c in enumerate(entries):
        if not isinstance(c, dict):
            raise InputError(f"{file}: camera {k}: expected a JSON object")
        cid = c.get("id", k)
        if not isinstance(cid, int) or isinstance(cid, bool):
            raise InputError(f"{_where(file, k, 'id')}: expected an integer, got {cid!r}")
        name = str(c.get("name", cid))
        cam = RigCamera(cid, name, _gencam_model(c, file, name),
                        image_size=_image_size(c, file, name),
                        pixel_origin=c.get("pixel_origin", "center"))
        if cam.pixel_origin not in _PIXEL_CONVENTIONS:
            raise InputError(f"{_where(file, name, 'pixel_origin')}: expected center or corner")
        cam.R_rig_cam = _rotation(c.get("R_rig_cam", np.eye(3)), file, name, "R_rig_cam")
        cam.t_rig_cam = _matrix(c.get("t_rig_cam", np.zeros(3)), (3,), file, name, "t_rig_cam")
        rig.append(cam)
    ids = [c.id for c in rig]
    if len(set(ids)) != len(ids):
        raise InputError(f"{file}: key id: camera ids must be distinct, got {ids}")
    return Rig(rig, file, "gencam", str(d.get("rig_frame", f"camera {ids[0]} of {file}")),
               str(d.get("units", "those of the calibration's translations")))


# --------------------------------------------------------------------------------------------
# Dispatch


def _read_text(path: str) -> str:
    from . import io

    return io.read_text(path, "calibration file",
                        "not a text calibration file (nor an HDF5 ray table)", stdin=False)


def read_calibration(path: str, rig_file: str | None = None) -> Rig:
    """Read a calibration file of any format above.

    Parameters
    ----------
    path : str
        The calibration (its format from the suffix, then the content).
    rig_file : str, optional
        COLMAP's rig extrinsics (rig_config.json) for a cameras.txt of several cameras.
    """
    lower = path.lower()
    if lower.endswith((".h5", ".hdf5")):
        table = read_ray_table(path, "0")
        cam = RigCamera(0, "0", table, np.eye(3), np.zeros(3))
        return Rig([cam], path, "ray_table", f"the frame of the ray table {path}")
    if rig_file is not None and not lower.endswith(".txt"):
        raise InputError(f"{rig_file}: a rig file goes with a COLMAP cameras.txt, not {path}")
    if lower.endswith(".json"):
        from . import io

        d = io.read_json(path)
        return gencam_rig(d, path) if "cameras" in d else opencv_rig(d, path, "opencv-json")
    text = _read_text(path)
    if lower.endswith(".txt"):
        return colmap_rig(text, path, rig_file)
    if lower.endswith(".xml") or text.lstrip().startswith("<"):
        return opencv_rig(_opencv_xml(text, path), path, "opencv-xml")
    d = _opencv_yaml(text, path)
    if any(re.fullmatch(r"cam\d+", str(k)) for k in d):
        return kalibr_rig(d, path)
    return opencv_rig(d, path, "opencv-yaml")
