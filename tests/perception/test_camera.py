"""Camera models: the pybullet projection-matrix inverse, and the calibration file loaders."""

import cv2
import numpy as np
import pybullet as pb
import pytest

from perception.camera import (
    CameraError,
    CameraModel,
    load_camera,
    load_opencv_calibration,
    load_ros_camera_info,
    load_rpg_calib,
)
from sim.camera import intrinsics_from_fov, project, projection_matrix
from tracker.io import Calibration, DatasetError, write_calib

K_ODD = np.array([[512.3, 0.0, 301.7], [0.0, 498.9, 250.2], [0.0, 0.0, 1.0]])
DIST = np.array([-0.21, 0.034, 0.0012, -0.0007, 0.0])


@pytest.mark.parametrize(
    "K,w,h",
    [
        (intrinsics_from_fov(640, 480, 60.0), 640, 480),
        (intrinsics_from_fov(320, 240, 45.0), 320, 240),
        (K_ODD, 640, 480),
        (np.array([[900.0, 0.0, 655.0], [0.0, 910.0, 340.5], [0.0, 0.0, 1.0]]), 1280, 720),
    ],
)
def test_projection_matrix_round_trip(K, w, h):
    flat = projection_matrix(K, w, h)  # pybullet's column-major 16 floats
    cam = CameraModel.from_projection_matrix(flat, w, h)
    np.testing.assert_allclose(cam.K, K, atol=1e-9)
    assert cam.size == (w, h)
    # the 4x4 row-major form gives the same camera
    cam2 = CameraModel.from_projection_matrix(np.asarray(flat).reshape(4, 4).T, w, h)
    np.testing.assert_allclose(cam2.K, K, atol=1e-9)


def test_projection_matrix_from_pybullet_fov():
    flat = pb.computeProjectionMatrixFOV(fov=60.0, aspect=640 / 480, nearVal=0.02, farVal=20.0)
    cam = CameraModel.from_projection_matrix(flat, 640, 480)
    # the same focal length as intrinsics_from_fov; the centre of the window in TinyRenderer's pixel convention
    np.testing.assert_allclose(
        cam.K[[0, 1], [0, 1]], intrinsics_from_fov(640, 480, 60.0)[[0, 1], [0, 1]], rtol=1e-6
    )
    np.testing.assert_allclose(cam.K[:2, 2], [320.0, 239.0], atol=1e-6)
    np.testing.assert_allclose(projection_matrix(cam.K, 640, 480), flat, atol=1e-6)


def test_projection_matrix_rejects_non_perspective():
    P = np.asarray(projection_matrix(K_ODD, 640, 480)).reshape(4, 4).T.copy()
    P[3] = [0.0, 0.0, 0.0, 1.0]  # orthographic
    with pytest.raises(CameraError, match="perspective"):
        CameraModel.from_projection_matrix(P, 640, 480)
    with pytest.raises(CameraError, match="16 floats"):
        CameraModel.from_projection_matrix([1.0, 2.0], 640, 480)


def test_project_matches_sim_projection():
    rng = np.random.default_rng(3)
    pts = rng.uniform([-1, -1, 1], [1, 1, 5], size=(50, 3))
    cam = CameraModel(K_ODD, width=640, height=480)
    uv_sim, _ = project(K_ODD, np.eye(4), pts)
    np.testing.assert_allclose(cam.project(pts), uv_sim, atol=1e-9)


def test_invalid_models_are_rejected():
    with pytest.raises(CameraError, match="3x3"):
        CameraModel(np.eye(2))
    with pytest.raises(CameraError, match="focal"):
        CameraModel(np.diag([-1.0, 1.0, 1.0]))
    with pytest.raises(CameraError, match="distortion"):
        CameraModel(K_ODD, np.zeros(3))
    with pytest.raises(CameraError, match="width"):
        CameraModel(K_ODD, width=0, height=10)


def _write_opencv(path, keys=("camera_matrix", "distortion_coefficients", "image_width", "image_height")):
    # as OpenCV's calibration sample (samples/cpp/calibration.cpp) writes it
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("calibration_time", "Sat Dec 12 2026")
    fs.write("nr_of_frames", 25)
    if "image_width" in keys:
        fs.write("image_width", 640)
    if "image_height" in keys:
        fs.write("image_height", 480)
    fs.write("flags", 0)
    if "camera_matrix" in keys:
        fs.write("camera_matrix", K_ODD)
    if "distortion_coefficients" in keys:
        fs.write("distortion_coefficients", DIST.reshape(5, 1))
    fs.write("avg_reprojection_error", 0.21)
    fs.release()


@pytest.mark.parametrize("suffix", [".yml", ".yaml", ".xml"])
def test_opencv_calibration_loads(tmp_path, suffix):
    path = tmp_path / f"calib{suffix}"
    _write_opencv(path)
    for cam in (load_opencv_calibration(path), load_camera(path)):
        np.testing.assert_allclose(cam.K, K_ODD)
        np.testing.assert_allclose(cam.dist, DIST)
        assert cam.size == (640, 480)


@pytest.mark.parametrize(
    "missing", ["camera_matrix", "distortion_coefficients", "image_width", "image_height"]
)
def test_opencv_calibration_missing_key(tmp_path, missing):
    path = tmp_path / "calib.yml"
    keys = {"camera_matrix", "distortion_coefficients", "image_width", "image_height"} - {missing}
    _write_opencv(path, keys)
    with pytest.raises(CameraError, match=f"calib.yml: missing key '{missing}'"):
        load_camera(path)


ROS_YAML = """image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [512.3, 0.0, 301.7, 0.0, 498.9, 250.2, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.21, 0.034, 0.0012, -0.0007, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [512.3, 0.0, 301.7, 0.0, 0.0, 498.9, 250.2, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def test_ros_camera_info_loads(tmp_path):
    path = tmp_path / "camera_info.yaml"
    path.write_text(ROS_YAML)
    for cam in (load_ros_camera_info(path), load_camera(path)):
        np.testing.assert_allclose(cam.K, K_ODD)
        np.testing.assert_allclose(cam.dist, DIST)
        assert cam.size == (640, 480)


@pytest.mark.parametrize(
    "old,new,key",
    [
        ("image_width: 640\n", "", "image_width"),
        ("  data: [512.3, 0.0, 301.7, 0.0, 498.9, 250.2, 0.0, 0.0, 1.0]\n", "", "camera_matrix.data"),
        ("distortion_model: plumb_bob\n", "", "distortion_model"),
        ("  data: [-0.21, 0.034, 0.0012, -0.0007, 0.0]\n", "", "distortion_coefficients.data"),
    ],
)
def test_ros_camera_info_missing_key(tmp_path, old, new, key):
    path = tmp_path / "camera_info.yaml"
    path.write_text(ROS_YAML.replace(old, new, 1))
    with pytest.raises(CameraError, match=rf"camera_info.yaml: missing key '{key}'"):
        load_camera(path)


@pytest.mark.parametrize(
    "old,new,key",
    [
        ("image_width: 640", "image_width: abc", "image_width"),
        ("image_height: 480", "image_height: -480", "image_height"),
        ("image_width: 640", "image_width: 640.5", "image_width"),
        ("data: [512.3, 0.0, 301.7,", "data: [fx, 0.0, 301.7,", "camera_matrix.data"),
        ("data: [-0.21, 0.034,", "data: [k1, 0.034,", "distortion_coefficients.data"),
    ],
)
def test_ros_camera_info_non_numeric_values_name_the_file_and_key(tmp_path, old, new, key):
    path = tmp_path / "camera_info.yaml"
    path.write_text(ROS_YAML.replace(old, new, 1))
    with pytest.raises(CameraError, match=rf"camera_info.yaml: key '{key}' must"):
        load_camera(path)


def test_model_with_a_non_numeric_size_is_rejected():
    with pytest.raises(CameraError, match="width must be a positive integer"):
        CameraModel(K_ODD, width="abc", height=10)


def test_ros_camera_info_unsupported_model(tmp_path):
    path = tmp_path / "camera_info.yaml"
    path.write_text(ROS_YAML.replace("plumb_bob", "equidistant"))
    with pytest.raises(CameraError, match="'distortion_model' is 'equidistant'"):
        load_camera(path)


def test_rpg_calib_loads(tmp_path):
    path = tmp_path / "calib.txt"
    write_calib(path, Calibration(512.3, 498.9, 301.7, 250.2, tuple(DIST)))
    cam = load_camera(path, 240, 180)
    np.testing.assert_allclose(cam.K, K_ODD)
    np.testing.assert_allclose(cam.dist, DIST)
    assert cam.size == (240, 180)
    assert load_rpg_calib(path).size is None
    path.write_text("512.3 498.9\n")
    with pytest.raises(DatasetError, match="calib.txt"):
        load_camera(path)


def test_missing_file_and_garbage(tmp_path):
    with pytest.raises(CameraError, match="not found"):
        load_camera(tmp_path / "nope.yml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<<< not xml")
    with pytest.raises(CameraError, match="bad.xml"):
        load_camera(bad)
