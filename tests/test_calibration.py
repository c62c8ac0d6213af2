"""Calibration readers: OpenCV FileStorage YAML / XML (written by OpenCV itself where it is
installed) and JSON, Kalibr camchain chains, COLMAP cameras.txt with a rig file, gencam's JSON
and HDF5 ray tables; bad files give one InputError naming the file, the camera and the key."""

from __future__ import annotations

import json
import textwrap

import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gencam_cli import calibration, cameras
from gencam_cli.errors import InputError

K0 = np.array([[512.3, 0.0, 318.7], [0.0, 509.8, 242.1], [0.0, 0.0, 1.0]])
K1 = np.array([[515.1, 0.0, 322.4], [0.0, 512.6, 239.5], [0.0, 0.0, 1.0]])
D0 = np.array([-0.21, 0.05, 0.0012, -0.0008, 0.01])
D1 = np.array([-0.19, 0.04, -0.0006, 0.0011, 0.02])
R_1_0 = Rotation.from_rotvec([0.01, -0.03, 0.02]).as_matrix()   # X_cam1 = R X_cam0 + T
T_1_0 = np.array([-0.3, 0.01, 0.002])


def check_stereo(rig):
    assert [c.id for c in rig.cameras] == [0, 1]
    c0, c1 = rig.cameras
    assert np.array_equal(c0.model.intrinsics.K, K0) and np.array_equal(c0.model.dist, D0)
    assert np.array_equal(c1.model.intrinsics.K, K1) and np.array_equal(c1.model.dist, D1)
    assert np.array_equal(c0.R_rig_cam, np.eye(3)) and np.array_equal(c0.t_rig_cam, np.zeros(3))
    # Camera 1's centre in the rig (camera 0) frame is -R^T T; its axes are the rows of R.
    assert np.abs(c1.t_rig_cam - (-R_1_0.T @ T_1_0)).max() < 1e-15
    assert np.abs(c1.R_rig_cam - R_1_0.T).max() < 1e-15
    assert c0.image_size == (640, 480)


@pytest.mark.parametrize("ext", ["yml", "xml"])
def test_opencv_filestorage_written_by_opencv(tmp_path, ext):
    cv2 = pytest.importorskip("cv2", reason="OpenCV writes the FileStorage files read here")
    path = str(tmp_path / f"stereo.{ext}")
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    for key, value in (("M1", K0), ("D1", D0[None]), ("M2", K1), ("D2", D1[None]),
                       ("R", R_1_0), ("T", T_1_0[:, None])):
        fs.write(key, value)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.release()
    rig = calibration.read_calibration(path)
    check_stereo(rig)
    assert rig.format == ("opencv-yaml" if ext == "yml" else "opencv-xml")


def test_opencv_yaml_1_0_as_old_opencv_writes_it(tmp_path):
    text = "%YAML:1.0\n" + "".join(
        f"{key}: !!opencv-matrix\n   rows: {m.shape[0]}\n   cols: {m.shape[1]}\n   dt: d\n"
        f"   data: [ {', '.join(repr(float(x)) for x in m.ravel())} ]\n"
        for key, m in (("cameraMatrix1", K0), ("distCoeffs1", D0[None]), ("cameraMatrix2", K1),
                       ("distCoeffs2", D1[None]), ("R", R_1_0), ("T", T_1_0[:, None])))
    text += "imageSize: [ 640, 480 ]\n"
    path = tmp_path / "stereo.yml"
    path.write_text(text)
    check_stereo(calibration.read_calibration(str(path)))


def test_opencv_json_and_single_fisheye_camera(tmp_path):
    path = tmp_path / "calib.json"
    path.write_text(json.dumps({"K1": K0.tolist(), "D1": D0.tolist(), "K2": K1.tolist(),
                                "D2": D1.tolist(), "R": R_1_0.tolist(), "T": T_1_0.tolist(),
                                "image_size": [640, 480]}))
    check_stereo(calibration.read_calibration(str(path)))
    path.write_text(json.dumps({"camera_matrix": K0.tolist(), "distortion_model": "fisheye",
                                "distortion_coefficients": [0.01, -0.002, 0.0, 0.0]}))
    rig = calibration.read_calibration(str(path))
    assert isinstance(rig.cameras[0].model, cameras.KannalaBrandt)
    path.write_text(json.dumps({"K": K0.tolist(), "D": [-0.2, 0.04, 0.0, 0.0], "xi": [[1.1]]}))
    model = calibration.read_calibration(str(path)).cameras[0].model
    assert isinstance(model, cameras.UnifiedOmni) and model.xi == 1.1    # cv::omnidir


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


CAMCHAIN = """\
cam0:
  camera_model: pinhole
  intrinsics: [461.6, 460.3, 366.3, 249.0]
  distortion_model: radtan
  distortion_coeffs: [-0.27, 0.06, 0.0002, 0.00002]
  resolution: [752, 480]
cam1:
  T_cn_cnm1:
{T1}
  camera_model: pinhole
  intrinsics: [285.7, 286.1, 399.3, 401.2]
  distortion_model: equidistant
  distortion_coeffs: [0.0123, -0.0061, 0.00213, -0.00041]
  resolution: [800, 800]
cam2:
  T_cn_cnm1:
{T2}
  camera_model: omni
  intrinsics: [0.9, 700.0, 701.0, 320.0, 240.0]
  distortion_model: radtan
  distortion_coeffs: [-0.2, 0.04, 0.0001, -0.0002]
  resolution: [640, 480]
cam3:
  T_cn_cnm1:
{T3}
  camera_model: ds
  intrinsics: [-0.2, 0.6, 350.0, 351.0, 320.0, 240.0]
  distortion_model: none
  distortion_coeffs: []
  resolution: [640, 480]
"""


def _camchain(tmp_path, poses):
    def block(T):
        return "\n".join(f"  - [{', '.join(repr(float(x)) for x in row)}]" for row in T)

    path = tmp_path / "camchain.yaml"
    path.write_text(CAMCHAIN.format(**{f"T{n}": block(T) for n, T in enumerate(poses, 1)}))
    return str(path)


def test_kalibr_chain_places_every_camera_in_cam0(tmp_path):
    rng = np.random.default_rng(0)
    # T_cn_c0 of each camera (X_cn = T X_c0), then the chain's T_cn_cnm1 = T_cn_c0 T_c0_cnm1.
    T_n_0 = [np.eye(4)] + [_T(Rotation.random(random_state=k).as_matrix(), rng.normal(size=3))
                           for k in range(3)]
    chain = [T_n_0[n] @ np.linalg.inv(T_n_0[n - 1]) for n in (1, 2, 3)]
    rig = calibration.read_calibration(_camchain(tmp_path, chain))
    assert [type(c.model) for c in rig.cameras] == [cameras.OpenCVPinhole, cameras.KannalaBrandt,
                                                   cameras.UnifiedOmni, cameras.DoubleSphere]
    assert rig.cameras[2].model.xi == 0.9 and rig.cameras[3].model.alpha == 0.6
    assert rig.cameras[1].image_size == (800, 800)
    for cam, T in zip(rig.cameras, T_n_0):
        T_0_n = np.linalg.inv(T)
        assert np.abs(cam.R_rig_cam - T_0_n[:3, :3]).max() < 1e-12
        assert np.abs(cam.t_rig_cam - T_0_n[:3, 3]).max() < 1e-12
    assert "cam0" in rig.rig_frame


def test_colmap_cameras_with_a_rig_file(tmp_path):
    cams = tmp_path / "cameras.txt"
    cams.write_text("# Camera list with one line of data per camera:\n"
                    "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                    "1 OPENCV 640 480 512.3 509.8 320 240 -0.2 0.05 0.001 -0.001\n"
                    "2 OPENCV_FISHEYE 800 800 285.7 286.1 400 400 0.01 -0.006 0.002 -0.0004\n"
                    "3 SIMPLE_RADIAL 640 480 500 320 240 -0.1\n")
    q = Rotation.from_rotvec([0.0, 0.4, 0.0])
    w_xyz = np.roll(q.as_quat(), 1)                     # COLMAP's qvec is (w, x, y, z)
    t = [-0.25, 0.0, 0.01]
    rig_file = tmp_path / "rig_config.json"
    rig_file.write_text(json.dumps([{"ref_camera_id": 1, "cameras": [
        {"camera_id": 1, "image_prefix": "left/"},
        {"camera_id": 2, "image_prefix": "right/", "rel_qvec": w_xyz.tolist(), "rel_tvec": t}]}]))
    rig = calibration.read_calibration(str(cams), str(rig_file))
    assert [c.id for c in rig.cameras] == [1, 2, 3]
    assert all(c.pixel_origin == "corner" for c in rig.cameras)
    c2 = rig.cameras[1]
    # rel_* give X_cam = R X_ref + t, so the camera centre in the rig is -R^T t.
    assert np.abs(c2.t_rig_cam - (-q.as_matrix().T @ t)).max() < 1e-12
    assert np.abs(c2.R_rig_cam - q.as_matrix().T).max() < 1e-12
    assert rig.cameras[2].R_rig_cam is None             # not in the rig: no pose
    assert c2.outside_image(np.array([[800.0, 0.0], [800.01, 0.0]])).tolist() == [False, True]


def test_gencam_json_with_a_ray_table(tmp_path):
    o = np.zeros((3, 4, 3))
    d = np.dstack(np.meshgrid(np.linspace(-0.2, 0.2, 4), np.linspace(-0.1, 0.1, 3)) +
                  (np.ones((3, 4)),))
    with h5py.File(tmp_path / "table.h5", "w") as f:
        f["origins"], f["directions"] = o.reshape(-1, 3), d.reshape(-1, 3)
        f["u"], f["v"] = [0.0, 10.0, 20.0, 30.0], [0.0, 10.0, 20.0]
    (tmp_path / "rig.json").write_text(json.dumps({"units": "mm", "cameras": [
        {"id": 3, "model": "ray_table", "table": "table.h5", "t_rig_cam": [5, 0, 0]},
        {"id": 4, "model": "push_broom", "f": 400, "cu": 320, "velocity": [0, 1, 0]}]}))
    rig = calibration.read_calibration(str(tmp_path / "rig.json"))
    assert rig.units == "mm" and [c.id for c in rig.cameras] == [3, 4]
    table = rig.cameras[0].model
    assert table.origins.shape == (3, 4, 3) and table.u[-1] == 30
    direct = calibration.read_calibration(str(tmp_path / "table.h5"))
    assert direct.format == "ray_table"


def _one_line(excinfo, *words):
    message = str(excinfo.value)
    assert "\n" not in message
    for word in words:
        assert word in message, (word, message)


@pytest.mark.parametrize("edit, words", [
    (lambda d: d.pop("K2"), ["camera_matrix"]),            # no second camera: read as mono
    (lambda d: d.update(D1=[0.1, 0.2, 0.3]), ["camera 0", "key D1", "4 or 5"]),
    (lambda d: d.update(K1=[[1, 0], [0, 1]]), ["camera 0", "key K1", "shape (3, 3)"]),
    (lambda d: d.update(R=(2 * R_1_0).tolist()), ["key R", "not a rotation"]),
    (lambda d: d.update(T=[1, "x", 0]), ["key T", "expected numbers"]),
    (lambda d: d.update(K2=[[-5, 0, 1], [0, 5, 1], [0, 0, 1]]), ["camera 1", "fx"]),
])
def test_bad_opencv_json_names_file_camera_and_key(tmp_path, edit, words):
    d = {"K1": K0.tolist(), "D1": D0.tolist(), "K2": K1.tolist(), "D2": D1.tolist(),
         "R": R_1_0.tolist(), "T": T_1_0.tolist()}
    edit(d)
    if "K2" not in d:
        d.pop("K1")
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(InputError) as e:
        calibration.read_calibration(str(path))
    _one_line(e, str(path), *words)


@pytest.mark.parametrize("old, new, words", [
    ("camera_model: ds", "camera_model: eucm", ["cam3", "camera_model", "unknown model 'eucm'"]),
    ("distortion_model: none", "distortion_model: radtan", ["cam3", "distortion_model"]),
    ("intrinsics: [0.9, 700.0,", "intrinsics: [700.0,", ["cam2", "intrinsics", "5 numbers"]),
    ("  T_cn_cnm1:\n{T1}\n", "", ["cam1", "T_cn_cnm1", "missing"]),
    ("resolution: [800, 800]", "resolution: [800, -1]", ["cam1", "resolution"]),
    ("distortion_coeffs: [0.0123, -0.0061, 0.00213, -0.00041]", "distortion_coeffs: [0.01]",
     ["cam1", "distortion_coeffs"]),
])
def test_bad_camchain_names_file_camera_and_key(tmp_path, old, new, words):
    global CAMCHAIN
    saved = CAMCHAIN
    assert old in CAMCHAIN
    CAMCHAIN = CAMCHAIN.replace(old, new)
    try:
        path = _camchain(tmp_path, [np.eye(4)] * 3)
    finally:
        CAMCHAIN = saved
    with pytest.raises(InputError) as e:
        calibration.read_calibration(path)
    _one_line(e, path, *words)


@pytest.mark.parametrize("text, words", [
    ("1 THIN_PRISM_FISHEYE 640 480 1 2 3 4 5 6 7 8 9 10 11 12\n", ["camera 1", "MODEL",
                                                                   "THIN_PRISM_FISHEYE"]),
    ("1 PINHOLE 640 480 500 500 320\n", ["camera 1", "PARAMS", "needs 4"]),
    ("1 PINHOLE 640\n", ["line 1", "CAMERA_ID MODEL WIDTH HEIGHT"]),
])
def test_bad_colmap_names_file_camera_and_key(tmp_path, text, words):
    path = tmp_path / "cameras.txt"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        calibration.read_calibration(str(path))
    _one_line(e, str(path), *words)


def test_bad_yaml_and_unknown_files(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text(textwrap.dedent("""\
        %YAML:1.0
        K: !!opencv-matrix
           rows: 3
           cols: 3
           data: [ 1, 2 ]
        """))
    with pytest.raises(InputError) as e:
        calibration.read_calibration(str(path))
    _one_line(e, str(path), "opencv-matrix")
    with pytest.raises(InputError) as e:
        calibration.read_calibration(str(tmp_path / "none.yaml"))
    _one_line(e, "none.yaml", "no such file")
    (tmp_path / "rig.json").write_text(json.dumps({"cameras": [{"model": "kannala"}]}))
    with pytest.raises(InputError) as e:
        calibration.read_calibration(str(tmp_path / "rig.json"))
    _one_line(e, "rig.json", "camera 0", "key model", "unknown model 'kannala'")
