"""Camera models: each against an independent implementation where one exists (OpenCV's
undistortPoints / projectPoints and their fisheye versions), round trips pixel -> ray -> pixel
for every model, the field each model declares, and the classes of their rays."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gencam_cli import cameras, classes
from gencam_cli.cameras import OutsideFieldError
from gencam_cli.rays import RaySet


def opencv():
    return pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless, the test "
                                             "extra) is the implementation compared with")


# cv2.undistortPoints by default runs 5 fixed iterations (its own documentation): converge it
# (TERM_CRITERIA_COUNT | TERM_CRITERIA_EPS = 3).
CV_CRITERIA = (3, 1000, 1e-15)
K = np.array([[512.3, 0.0, 318.7], [0.0, 509.8, 242.1], [0.0, 0.0, 1.0]])
SIZE = (640, 480)

DISTORTIONS = {
    "4": [-0.21, 0.05, 0.0012, -0.0008],
    "5": [-0.2647, -0.0479, 0.00178, -0.00029, 0.2437],
    "8 rational": [-0.31, 0.12, 0.001, -0.002, 0.01, 0.05, 0.01, 0.002],
    "12 thin prism": [-0.3, 0.1, 0.001, -0.002, 0.01, 0.05, 0.01, 0.002,
                      0.001, -0.001, 0.002, 0.0005],
    "14 tilted": [-0.3, 0.1, 0.001, -0.002, 0.01, 0.05, 0.01, 0.002,
                  0.001, -0.001, 0.002, 0.0005, 0.01, -0.02],
}


def image_pixels(n=400, seed=0, size=SIZE):
    return np.random.default_rng(seed).uniform([0, 0], [size[0] - 1, size[1] - 1], (n, 2))


def angle_deg(d1, d2):
    d1 = d1 / np.linalg.norm(d1, axis=1, keepdims=True)
    d2 = d2 / np.linalg.norm(d2, axis=1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(d1, d2), axis=1),
                                 np.sum(d1 * d2, axis=1)))


@pytest.mark.parametrize("name", DISTORTIONS)
def test_opencv_pinhole_matches_cv2(name):
    cv2 = opencv()
    dist = np.array(DISTORTIONS[name])
    cam = cameras.OpenCVPinhole(K, dist)
    uv = image_pixels()
    if hasattr(cv2, "undistortPointsIter"):              # OpenCV 4: criteria there only
        ref = cv2.undistortPointsIter(uv.reshape(-1, 1, 2), K, dist, None, None, CV_CRITERIA)
    else:
        ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, dist, criteria=CV_CRITERIA)
    xy = cam.undistort(uv)
    assert np.abs(xy - ref.reshape(-1, 2)).max() < 1e-9
    X = np.column_stack([xy, np.ones(len(xy))]) * 3.0
    projected, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, dist)
    assert np.abs(cam.project(X) - projected.reshape(-1, 2)).max() < 1e-9
    o, d = cam.unproject(uv)
    assert np.all(o == 0) and np.allclose(np.linalg.norm(d, axis=1), 1, atol=1e-15)
    assert np.abs(cam.project(d * 7.0) - uv).max() < 1e-9          # round trip, pixels


def test_opencv_pinhole_without_distortion_is_K_inverse():
    cam = cameras.OpenCVPinhole(K)
    uv = image_pixels(50)
    xy = cam.undistort(uv)
    expected = (np.linalg.inv(K) @ np.column_stack([uv, np.ones(50)]).T).T[:, :2]
    assert np.abs(xy - expected).max() < 1e-15


def test_fold_of_a_strong_barrel_distortion_is_outside_the_field():
    # r (1 + k1 r^2) with k1 = -0.5 folds at r = sqrt(1 / (3 * 0.5)) = 0.816: the distorted
    # radius peaks at 0.544; pixels beyond that radius have no ray.
    cam = cameras.OpenCVPinhole(K, [-0.5, 0.0, 0.0, 0.0])
    assert cam.r_max == pytest.approx(np.sqrt(1 / 1.5), abs=1e-3)
    inside = K[:2, 2] + [0.5 * 512.3, 0.0]
    outside = K[:2, 2] + [0.6 * 512.3, 0.0]
    cam.unproject(inside[None])
    with pytest.raises(OutsideFieldError, match="valid field") as e:
        cam.unproject(np.array([inside, outside, inside]))
    assert e.value.rows.tolist() == [1]


FISHEYE_K = np.array([[285.7, 0.0, 399.3], [0.0, 286.1, 401.2], [0.0, 0.0, 1.0]])
FISHEYE_D = np.array([0.0123, -0.0061, 0.00213, -0.00041])


def test_fisheye_matches_cv2():
    cv2 = opencv()
    cam = cameras.KannalaBrandt(FISHEYE_K, FISHEYE_D)
    uv = image_pixels(400, seed=1, size=(800, 800))
    o, d = cam.unproject(uv)
    front = d[:, 2] > 0.05                     # cv2's normalised coordinates need z > 0
    ref = cv2.fisheye.undistortPoints(uv[front].reshape(-1, 1, 2), FISHEYE_K, FISHEYE_D,
                                      criteria=(3, 100, 1e-15)).reshape(-1, 2)
    assert np.abs(d[front, :2] / d[front, 2:] - ref).max() < 1e-9
    X = d[front] * 4.0
    projected, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3),
                                             FISHEYE_K, FISHEYE_D)
    assert np.abs(cam.project(X) - projected.reshape(-1, 2)).max() < 1e-9


def test_fisheye_beyond_90_degrees_round_trips_and_its_field_ends():
    cam = cameras.KannalaBrandt(FISHEYE_K, [0.0, 0.0, 0.0, 0.0])   # theta_d = theta
    theta = np.radians([0.0, 30.0, 95.0, 120.0])
    d = np.column_stack([np.sin(theta), np.zeros(4), np.cos(theta)])
    uv = cam.project(d)
    assert np.abs(uv[:, 0] - (399.3 + 285.7 * theta)).max() < 1e-9
    _, back = cam.unproject(uv)
    assert angle_deg(back, d).max() < 1e-9
    folding = cameras.KannalaBrandt(FISHEYE_K, [-0.1, 0.0, 0.0, 0.0])
    # theta (1 - 0.1 theta^2) stops increasing at theta = sqrt(1 / 0.3) = 1.826 rad.
    assert folding.theta_max == pytest.approx(np.sqrt(1 / 0.3), abs=1e-3)
    beyond = np.array([[399.3 + 285.7 * 1.3, 401.2]])     # theta_d above the peak 1.217
    with pytest.raises(OutsideFieldError, match="deg from the axis"):
        folding.unproject(beyond)


def _round_trip(cam, uv, tol_px=1e-9):
    o, d = cam.unproject(uv)
    X = o + d * np.random.default_rng(3).uniform(0.5, 20.0, (len(uv), 1))
    assert np.abs(cam.project(X) - uv).max() < tol_px
    return o, d


@settings(max_examples=25, deadline=None)
@given(xi=st.floats(0.0, 1.8), k1=st.floats(-0.3, 0.1), p1=st.floats(-2e-3, 2e-3))
def test_unified_omni_round_trip(xi, k1, p1):
    cam = cameras.UnifiedOmni(FISHEYE_K, xi, [k1, 0.02, p1, -5e-4])
    r = np.linspace(0, 250, 26)
    phi = np.linspace(0, 2 * np.pi, 26)
    uv = FISHEYE_K[:2, 2] + np.column_stack([r * np.cos(phi), r * np.sin(phi)])
    try:
        _round_trip(cam, uv)
    except OutsideFieldError as e:
        # Only where the model has no ray: the lift's discriminant, or a fold of radtan.
        assert xi > 1 or k1 < -0.2, (xi, k1, str(e))


@settings(max_examples=25, deadline=None)
@given(xi=st.floats(-0.4, 0.9), alpha=st.floats(0.0, 0.8))
def test_double_sphere_round_trip(xi, alpha):
    cam = cameras.DoubleSphere(FISHEYE_K, xi, alpha)
    m = np.random.default_rng(4).uniform(-0.6, 0.6, (60, 2))
    uv = cam.intrinsics.to_pixels(m)
    _round_trip(cam, uv)


def test_double_sphere_outside_its_field():
    cam = cameras.DoubleSphere(FISHEYE_K, -0.2, 0.75)         # r^2 <= 1 / (2 alpha - 1) = 2
    uv = cam.intrinsics.to_pixels(np.array([[1.0, 0.0], [1.5, 0.0]]))
    with pytest.raises(OutsideFieldError) as e:
        cam.unproject(uv)
    assert e.value.rows.tolist() == [1]


def test_orthographic_rays_are_parallel_and_round_trip():
    cam = cameras.Orthographic(np.array([[200.0, 0, 320], [0, 200.0, 240], [0, 0, 1]]))
    uv = image_pixels(100, seed=5)
    o, d = _round_trip(cam, uv)
    assert np.all(d == [0, 0, 1]) and np.all(o[:, 2] == 0)
    assert classes.classify(RaySet.from_origins(o, d)).name == "central_infinite"


def test_push_broom_is_x_slit_infinite_and_round_trips():
    cam = cameras.PushBroom(f=400.0, cu=320.0, velocity=[0.01, 0.05, 0.002], v0=240.0)
    uv = image_pixels(200, seed=6)
    o, d = _round_trip(cam, uv)
    assert classes.classify(RaySet.from_origins(o, d)).name == "x_slit_infinite"


def _table_of(cam, step=16.0, size=SIZE):
    u, v = np.arange(0, size[0], step), np.arange(0, size[1], step)
    U, V = np.meshgrid(u, v)
    o, d = cam.unproject(np.column_stack([U.ravel(), V.ravel()]))
    return cameras.RayTable(o.reshape(len(v), len(u), 3), d.reshape(len(v), len(u), 3), u, v)


def test_ray_table_reproduces_its_nodes_and_stays_central():
    pinhole = cameras.OpenCVPinhole(K, DISTORTIONS["5"])
    table = _table_of(pinhole)
    U, V = np.meshgrid(table.u, table.v)
    nodes = np.column_stack([U.ravel(), V.ravel()])
    o, d = table.unproject(nodes)
    assert angle_deg(d, pinhole.unproject(nodes)[1]).max() < 1e-12
    uv = np.random.default_rng(7).uniform([0, 0], [table.u[-1], table.v[-1]], (300, 2))
    o, d = _round_trip(table, uv)
    assert np.all(o == 0)
    # Bilinear between nodes 16 px apart: within 0.05 deg of the model it samples.
    assert angle_deg(d, pinhole.unproject(uv)[1]).max() < 0.05


def test_ray_table_of_a_push_broom_is_its_class():
    table = _table_of(cameras.PushBroom(400.0, 320.0, [0.0, 0.05, 0.0]))
    o, d = table.unproject(np.random.default_rng(8).uniform([0, 0], [620, 460], (200, 2)))
    # Interpolation keeps directions in the sensor plane and origins on the path: the class.
    assert classes.classify(RaySet.from_origins(o, d)).name == "x_slit_infinite"


def test_ray_table_field_outside_the_grid_and_at_missing_rays():
    table = _table_of(cameras.OpenCVPinhole(K))
    with pytest.raises(OutsideFieldError, match="outside the table's grid") as e:
        table.unproject(np.array([[10.0, 10.0], [700.0, 10.0]]))
    assert e.value.rows.tolist() == [1]
    o, d = table.origins.copy(), table.directions.copy()
    d[2, 3] = np.nan                                     # grid pixel (v = 32, u = 48)
    holey = cameras.RayTable(o, d, table.u, table.v)
    holey.unproject(np.array([[16.0, 16.0], [48.0, 16.0]]))    # on a grid line next to it
    with pytest.raises(OutsideFieldError, match="without a ray"):
        holey.unproject(np.array([[40.0, 30.0]]))


@pytest.mark.parametrize("bad, match", [
    (lambda: cameras.OpenCVPinhole(K, [0.1, 0.2, 0.3]), "0, 4, 5, 8, 12 or 14"),
    (lambda: cameras.OpenCVPinhole(np.eye(2)), "3 x 3"),
    (lambda: cameras.OpenCVPinhole(np.diag([-1.0, 1.0, 1.0])), "fx must be a positive"),
    (lambda: cameras.KannalaBrandt(K, [0.1]), "4 finite"),
    (lambda: cameras.DoubleSphere(K, 0.1, 1.5), "alpha"),
    (lambda: cameras.PushBroom(400.0, 320.0, [1.0, 0.0, 0.0]), "sensor plane"),
    (lambda: cameras.RayTable(np.zeros((1, 4, 3)), np.ones((1, 4, 3))), "2 x 2"),
])
def test_bad_parameters_say_what_is_wrong(bad, match):
    with pytest.raises(ValueError, match=match):
        bad()
