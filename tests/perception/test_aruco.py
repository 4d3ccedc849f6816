"""ArUco detection and pose on synthetic images of OpenCV-generated markers with known geometry."""

import cv2
import numpy as np
import pytest

from perception.aruco import (
    DICTIONARIES,
    ArucoConfig,
    ArucoDetector,
    ArucoError,
    dictionary_id,
    generate_marker,
    marker_bits,
    pattern_edges,
    quad_shape,
    rotation_angle_deg,
    square_object_points,
)
from perception.aruco.synthetic import render_marker_view
from perception.camera import CameraModel

W, H = 640, 480
F = 240.0 / np.tan(np.radians(30.0))  # 60 deg vertical field of view, the simulator's camera
K = np.array([[F, 0.0, (W - 1) / 2], [0.0, F, (H - 1) / 2], [0.0, 0.0, 1.0]])
CAM = CameraModel(K, width=W, height=H)
SIZE = 0.15
FACING = np.diag([1.0, -1.0, -1.0])  # marker frame -> camera frame for an upright marker facing the camera


def pose(dist, yaw_deg=0.0, pitch_deg=0.0, roll_deg=0.0, x=0.0, y=0.0):
    """T_cam_marker: the marker at (x, y, dist), turned about its own axes."""
    T = np.eye(4)
    R_tilt = cv2.Rodrigues(np.radians([pitch_deg, yaw_deg, 0.0]))[0]
    R_roll = cv2.Rodrigues(np.array([0.0, 0.0, np.radians(roll_deg)]))[0]
    T[:3, :3] = R_tilt @ FACING @ R_roll
    T[:3, 3] = [x, y, dist]
    return T


def true_corners(T, camera=CAM, size=SIZE):
    obj = square_object_points(size)
    return camera.project(obj @ T[:3, :3].T + T[:3, 3])


def paste_warped(canvas, marker_img, Hm, quiet_px, ss=4):
    """Warp a marker (with a white quiet zone) into the canvas by homography Hm (marker pixels -> image pixels),
    area-averaged over ss x ss samples per pixel."""
    tile = cv2.copyMakeBorder(
        marker_img, quiet_px, quiet_px, quiet_px, quiet_px, cv2.BORDER_CONSTANT, value=255
    )
    shift = np.array([[1.0, 0.0, -quiet_px], [0.0, 1.0, -quiet_px], [0.0, 0.0, 1.0]])
    up = np.array([[ss, 0.0, (ss - 1) / 2], [0.0, ss, (ss - 1) / 2], [0.0, 0.0, 1.0]])  # pixel -> sub-sample
    Ht = up @ Hm @ shift
    size = (canvas.shape[1] * ss, canvas.shape[0] * ss)
    warped = cv2.warpPerspective(tile, Ht, size, flags=cv2.INTER_LINEAR).astype(np.float32)
    mask = cv2.warpPerspective(np.ones(tile.shape, np.float32), Ht, size, flags=cv2.INTER_LINEAR)
    hi = np.kron(canvas.astype(np.float32), np.ones((ss, ss), np.float32)) * (1 - mask) + warped * mask
    return np.round(cv2.resize(hi, canvas.shape[::-1], interpolation=cv2.INTER_AREA)).astype(np.uint8)


def random_homography(rng, centre, side_px):
    """Marker pixels (n x n) -> a random projective quad of about side_px around centre."""
    half = side_px / 2
    dst = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    ang = rng.uniform(0, 2 * np.pi)
    Rz = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    dst = dst @ Rz.T + rng.normal(0, 0.12 * side_px, size=(4, 2)) + centre
    return dst


@pytest.mark.parametrize(
    "dictionary", ["DICT_ARUCO_ORIGINAL", "DICT_4X4_50", "DICT_6X6_250", "DICT_APRILTAG_36h11"]
)
def test_homography_warped_markers_found_with_sub_half_pixel_corners(dictionary):
    rng = np.random.default_rng(11)
    n = 40 * (marker_bits(dictionary) + 2)  # marker image side, pixels
    canvas = np.full((H, W), 120, np.uint8)
    ids = [3, 17, 29, 41]
    expected = {}
    centres = [(160, 120), (480, 120), (160, 360), (480, 360)]
    for mid, centre in zip(ids, centres):
        dst = random_homography(rng, np.array(centre, float), rng.uniform(70, 130))
        # outer corners of the black square in marker-image pixel coordinates (pixel centres at integers)
        src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]])
        Hm = cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32))
        canvas = paste_warped(canvas, generate_marker(dictionary, mid, n), Hm, quiet_px=n // 4)
        expected[mid] = dst
    dets = ArucoDetector(ArucoConfig(dictionary=dictionary)).detect(canvas)
    assert [d.id for d in dets] == ids
    for d in dets:
        err = np.linalg.norm(d.corners - expected[d.id], axis=1)
        assert err.max() < 0.5, (d.id, err)
        assert d.tvec is None and d.T_cam_marker is None  # no camera: no pose


@pytest.mark.parametrize(
    "dist,yaw,pitch,roll,x,y",
    [
        (0.6, 0.0, 0.0, 0.0, 0.0, 0.0),
        (0.8, 25.0, -10.0, 15.0, 0.10, -0.05),
        (1.0, 40.0, 5.0, -30.0, -0.15, 0.05),
        (1.5, -45.0, 10.0, 90.0, 0.20, 0.10),
        (1.2, 10.0, 55.0, 180.0, 0.0, -0.10),
        (2.0, 30.0, 0.0, 0.0, 0.30, 0.0),
    ],
)
def test_pose_of_a_synthetic_view(dist, yaw, pitch, roll, x, y):
    T = pose(dist, yaw, pitch, roll, x, y)
    img = render_marker_view("DICT_ARUCO_ORIGINAL", 7, SIZE, K, T, W, H)
    dets = ArucoDetector(ArucoConfig(marker_size=SIZE), CAM).detect(img)
    assert [d.id for d in dets] == [7]
    d = dets[0]
    assert np.abs(d.corners - true_corners(T)).max() < 0.5
    assert np.linalg.norm(d.tvec - T[:3, 3]) <= 0.01 * dist
    assert rotation_angle_deg(d.T_cam_marker[:3, :3], T[:3, :3]) <= 2.0
    np.testing.assert_allclose(d.T_cam_marker[:3, 3], d.tvec)
    np.testing.assert_allclose(d.T_cam_marker[:3, :3], cv2.Rodrigues(d.rvec)[0], atol=1e-12)
    assert len(d.alternatives) == 1 and d.reprojection_error < 0.5
    # the marker's z axis (out of the printed face) points back towards the camera
    assert d.T_cam_marker[:3, 2] @ d.tvec < 0


def test_pose_with_lens_distortion():
    dist = np.array([-0.25, 0.06, 0.001, -0.0015, 0.0])
    w, h = 320, 240
    k = np.array([[F / 2, 0.0, 161.3], [0.0, F / 2, 118.2], [0.0, 0.0, 1.0]])
    cam = CameraModel(k, dist, w, h)
    T = pose(0.5, 30.0, 0.0, 10.0, x=0.12, y=0.07)  # off-centre, where distortion is strongest
    img = render_marker_view("DICT_4X4_50", 2, SIZE, k, T, w, h, dist=dist, supersample=2)
    d = ArucoDetector(ArucoConfig("DICT_4X4_50", SIZE), cam).detect(img)[0]
    assert np.abs(d.corners - true_corners(T, cam)).max() < 0.5
    assert np.linalg.norm(d.tvec - T[:3, 3]) <= 0.01 * 0.5
    assert rotation_angle_deg(d.T_cam_marker[:3, :3], T[:3, :3]) <= 2.0
    # ignoring the distortion gives a clearly worse pose: the test can tell
    d0 = ArucoDetector(ArucoConfig("DICT_4X4_50", SIZE), CameraModel(k, width=w, height=h)).detect(img)[0]
    assert np.linalg.norm(d0.tvec - T[:3, 3]) > 2 * np.linalg.norm(d.tvec - T[:3, 3])


def test_pattern_pose_follows_curved_edges_under_strong_distortion():
    """Barrel distortion (k1 -0.3) bends the cell edges of a close, off-centre marker: the edge points are sought
    along the boundaries as the camera model projects them, so the pattern pose stays as good as the corners'."""
    dist = np.array([-0.3, 0.12, 0.001, -0.001, 0.0])
    cam = CameraModel(K, dist, width=W, height=H)
    T = pose(0.4, 25.0, -15.0, 20.0, x=0.12, y=-0.08)
    img = render_marker_view("DICT_ARUCO_ORIGINAL", 7, SIZE, K, T, W, H, dist=dist, supersample=4)
    errors = {}
    for mode in ("pattern", "corners"):
        (d,) = ArucoDetector(ArucoConfig(marker_size=SIZE, pose_points=mode), cam).detect(img)
        errors[mode] = rotation_angle_deg(d.T_cam_marker[:3, :3], T[:3, :3])
        assert np.linalg.norm(d.tvec - T[:3, 3]) <= 0.002 * 0.4
    assert errors["pattern"] <= max(0.01, errors["corners"]), errors  # sought along straight lines: 0.075 deg


def test_corner_order_follows_the_printed_marker():
    T = pose(0.7, roll_deg=90.0)  # marker turned a quarter turn in the image
    img = render_marker_view("DICT_ARUCO_ORIGINAL", 7, SIZE, K, T, W, H)
    d = ArucoDetector(ArucoConfig()).detect(img)[0]
    tc = true_corners(T)
    assert np.abs(d.corners - tc).max() < 0.5
    upright = ArucoDetector(ArucoConfig()).detect(
        render_marker_view("DICT_ARUCO_ORIGINAL", 7, SIZE, K, pose(0.7), W, H)
    )
    c = upright[0].corners  # TL TR BR BL in the image when upright
    assert c[0, 0] < c[1, 0] and c[0, 1] < c[3, 1] and c[2, 0] > c[3, 0] and c[2, 1] > c[1, 1]


@pytest.mark.parametrize(
    "marker_dict,detector_dict",
    [
        ("DICT_4X4_50", "DICT_ARUCO_ORIGINAL"),
        ("DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_36h11"),
        ("DICT_6X6_250", "DICT_4X4_50"),
        ("DICT_APRILTAG_36h11", "DICT_5X5_100"),
    ],
)
def test_wrong_dictionary_finds_nothing(marker_dict, detector_dict):
    img = render_marker_view(marker_dict, 1, SIZE, K, pose(0.6, 15.0), W, H)
    assert [d.id for d in ArucoDetector(ArucoConfig(dictionary=marker_dict)).detect(img)] == [1]
    assert ArucoDetector(ArucoConfig(dictionary=detector_dict)).detect(img) == []


def test_dictionary_names():
    assert dictionary_id("DICT_4X4_50") == cv2.aruco.DICT_4X4_50
    assert dictionary_id("dict_apriltag_36h11") == cv2.aruco.DICT_APRILTAG_36h11
    assert "DICT_ARUCO_ORIGINAL" in DICTIONARIES and "DICT_APRILTAG_16H5" in DICTIONARIES
    with pytest.raises(
        ArucoError, match=r"unknown ArUco dictionary 'DICT_9X9_1'.*DICT_4X4_50.*DICT_ARUCO_ORIGINAL"
    ):
        ArucoConfig(dictionary="DICT_9X9_1")


def test_bad_inputs_give_clear_errors():
    with pytest.raises(ArucoError, match="outside DICT_4X4_50"):
        generate_marker("DICT_4X4_50", 50, 100)
    with pytest.raises(ArucoError, match="refinement"):
        ArucoConfig(refinement="magic")
    with pytest.raises(ArucoError, match="marker_size"):
        ArucoConfig(marker_size=0.0)
    det = ArucoDetector(ArucoConfig(marker_size=SIZE), CAM)
    with pytest.raises(ArucoError, match="uint8"):
        det.detect(np.zeros((H, W), np.float32))
    with pytest.raises(ArucoError, match="shape"):
        det.detect(np.zeros((H, W, 2), np.uint8))
    with pytest.raises(ArucoError, match="320 x 240 but the camera model is 640 x 480"):
        det.detect(np.zeros((240, 320), np.uint8))


def test_bgr_and_gray_give_the_same_detection():
    img = render_marker_view("DICT_ARUCO_ORIGINAL", 9, SIZE, K, pose(1.0, 20.0), W, H)
    det = ArucoDetector(ArucoConfig(marker_size=SIZE), CAM)
    a = det.detect(img)[0]
    b = det.detect(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))[0]
    np.testing.assert_allclose(a.corners, b.corners, atol=1e-9)
    np.testing.assert_allclose(a.tvec, b.tvec, atol=1e-9)


def test_plausibility_filter():
    img = render_marker_view("DICT_ARUCO_ORIGINAL", 4, SIZE, K, pose(1.0, 55.0), W, H)
    d = ArucoDetector(ArucoConfig()).detect(img)
    assert len(d) == 1
    assert ArucoDetector(ArucoConfig(min_side_px=d[0].min_side + 1.0)).detect(img) == []
    assert ArucoDetector(ArucoConfig(max_skew_deg=d[0].skew_deg - 0.5)).detect(img) == []
    assert len(ArucoDetector(ArucoConfig(min_side_px=d[0].min_side - 1.0)).detect(img)) == 1


def test_edge_refinement_improves_corners():
    rng = np.random.default_rng(5)
    errs = {True: [], False: []}
    for _ in range(6):
        T = pose(rng.uniform(1.0, 2.5), rng.uniform(-40, 40), rng.uniform(-20, 20), rng.uniform(0, 360))
        img = render_marker_view("DICT_ARUCO_ORIGINAL", 7, SIZE, K, T, W, H)
        for on in (True, False):
            d = ArucoDetector(ArucoConfig(edge_refinement=on)).detect(img)[0]
            errs[on].append(np.abs(d.corners - true_corners(T)).max())
    assert np.mean(errs[True]) < 0.6 * np.mean(errs[False])


def test_previous_pose_resolves_the_ambiguity():
    """With every frame treated as ambiguous, the solution nearer the previous pose of the same id wins."""
    T = pose(1.5, 12.0, 4.0)
    corners = true_corners(T) + np.random.default_rng(0).normal(0.0, 0.02, (4, 2))
    det = ArucoDetector(ArucoConfig(marker_size=SIZE, decisive_ratio=1e-9), CAM)
    first = det.from_corners(7, corners, t=0.0)
    assert first.choice == "error-ambiguous"
    assert rotation_angle_deg(first.T_cam_marker[:3, :3], T[:3, :3]) < 1.0
    mirror = first.alternatives[0].T_cam_marker
    assert rotation_angle_deg(mirror[:3, :3], T[:3, :3]) > 10.0
    det.reset()
    det.from_corners(7, true_corners(mirror), t=0.0)  # remembers the mirrored pose
    second = det.from_corners(7, corners, t=0.1)
    assert second.choice == "previous"
    assert rotation_angle_deg(second.T_cam_marker[:3, :3], mirror[:3, :3]) < 1.0
    assert second.ambiguity_ratio > 1.0  # the chosen solution has the larger reprojection error
    # another id has no memory; a stale memory is ignored
    assert det.from_corners(8, corners, t=0.1).choice == "error-ambiguous"
    det.from_corners(7, true_corners(mirror), t=0.2)
    assert det.from_corners(7, corners, t=5.0).choice == "error-ambiguous"


def test_clear_error_ratio_overrides_the_previous_pose():
    T = pose(0.6, 40.0)  # close and oblique: one solution reprojects far worse
    corners = true_corners(T)
    det = ArucoDetector(ArucoConfig(marker_size=SIZE), CAM)
    first = det.from_corners(7, corners, t=0.0)
    assert first.choice == "error" and first.ambiguity_ratio < 0.2
    mirror = first.alternatives[0].T_cam_marker
    det.reset()
    det.from_corners(7, true_corners(mirror), t=0.0)
    again = det.from_corners(7, corners, t=0.1)
    assert again.choice == "error"
    assert rotation_angle_deg(again.T_cam_marker[:3, :3], T[:3, :3]) < 0.01


@pytest.mark.parametrize("pose_points", ["pattern", "corners"])
def test_sequence_through_ambiguous_views_does_not_flip(pose_points):
    """A marker receding to 3.5 m while turning square-on, in noise: no frame of the sequence picks the mirrored
    pose, and the previous pose decides where single frames are ambiguous."""
    rng = np.random.default_rng(2)
    det = ArucoDetector(ArucoConfig(marker_size=SIZE, pose_points=pose_points), CAM)
    flips, choices = 0, []
    for i, (yaw, dist) in enumerate(zip(np.linspace(20.0, 6.0, 16), np.linspace(1.0, 3.5, 16))):
        T = pose(dist, yaw, 3.0, x=0.05)
        img = render_marker_view("DICT_ARUCO_ORIGINAL", 7, SIZE, K, T, W, H)
        img = np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
        (d,) = det.detect(img, t=0.1 * i)
        e = rotation_angle_deg(d.T_cam_marker[:3, :3], T[:3, :3])
        e_alt = rotation_angle_deg(d.alternatives[0].T_cam_marker[:3, :3], T[:3, :3])
        flips += e > e_alt + 5.0
        choices.append(d.choice)
    assert flips == 0
    assert "previous" in choices and choices[0] == "error"


@pytest.mark.parametrize("supersample", [1, 3])
def test_pose_in_the_simulator(supersample):
    """A marker box in sim.world, seen by the simulated camera (TinyRenderer) from known poses."""
    from sim.camera import look_at
    from sim.sensors import CameraConfig
    from sim.world import World
    from sim.world_spec import MarkerBox, MarkerSpec, WorldSpec

    marker = MarkerSpec("DICT_ARUCO_ORIGINAL", 5, SIZE, face="-x", height=0.3, quiet_zone=0.03)
    spec = WorldSpec(
        name="aruco-test", marker_boxes=(MarkerBox(0.0, 0.0, markers=(marker,)),), robot_start=(6, 6, 0)
    )
    with World(spec, camera=CameraConfig(supersample=supersample)) as world:
        T_wm = world.markers[0].T_world_marker
        cam = CameraModel(world.camera.K, width=W, height=H)
        det = ArucoDetector(ArucoConfig(marker_size=SIZE), cam)
        for dist, ang in [(0.8, 30.0), (1.2, 45.0), (1.0, 20.0)]:
            a = np.radians(ang)
            eye = T_wm[:3, 3] + dist * (np.cos(a) * T_wm[:3, 2] + np.sin(a) * T_wm[:3, 0])
            T_wc = look_at(eye, T_wm[:3, 3] + [0.0, 0.03, 0.02])
            rgb, _ = world.camera.render(T_wc)
            T = np.linalg.inv(T_wc) @ T_wm
            det.reset()
            dets = det.detect(np.ascontiguousarray(rgb[:, :, ::-1]))
            assert [d.id for d in dets] == [5]
            assert np.linalg.norm(dets[0].tvec - T[:3, 3]) <= 0.01 * dist
            assert rotation_angle_deg(dets[0].T_cam_marker[:3, :3], T[:3, :3]) <= 2.0


def test_square_on_at_3_m_in_the_simulator_pattern_pins_the_tilt():
    """The line of sight along the marker's normal at 3 m (a 3 degree tilt moves the corners by ~0.015 px), sensor
    noise of 2 grey levels: the pose fitted to the cell edges stays within 3 degrees in every view; the 4 corners
    alone do not."""
    from sim.camera import look_at
    from sim.sensors import CameraConfig
    from sim.world import World
    from sim.world_spec import MarkerBox, MarkerSpec, WorldSpec

    marker = MarkerSpec("DICT_ARUCO_ORIGINAL", 7, SIZE, face="-x", height=0.3, quiet_zone=0.03)
    spec = WorldSpec(
        name="aruco-test", marker_boxes=(MarkerBox(0.0, 0.0, markers=(marker,)),), robot_start=(6, 6, 0)
    )
    rng = np.random.default_rng(5)
    errors = {"pattern": [], "corners": []}
    with World(spec, camera=CameraConfig(width=W, height=H)) as world:
        T_wm = world.markers[0].T_world_marker
        cam = CameraModel(world.camera.K, width=W, height=H)
        dets = {m: ArucoDetector(ArucoConfig(marker_size=SIZE, pose_points=m), cam) for m in errors}
        for _ in range(6):
            off = rng.uniform(-1, 1, 2) * [0.6, 0.45]  # the marker anywhere in the middle half of the image
            eye = T_wm[:3, 3] + 3.0 * T_wm[:3, 2]
            T_wc = look_at(eye, T_wm[:3, 3] + off[0] * T_wm[:3, 0] + off[1] * T_wm[:3, 1])
            rgb, _ = world.camera.render(T_wc)
            img = np.clip(np.rint(rgb[:, :, 1] + rng.normal(0.0, 2.0, (H, W))), 0, 255).astype(np.uint8)
            T = np.linalg.inv(T_wc) @ T_wm
            for mode, det in dets.items():
                det.reset()
                (d,) = det.detect(img)
                errors[mode].append(rotation_angle_deg(d.T_cam_marker[:3, :3], T[:3, :3]))
                assert np.linalg.norm(d.tvec - T[:3, 3]) <= 0.02 * 3.0
    assert max(errors["pattern"]) <= 3.0, errors
    assert max(errors["corners"]) > 3.0, errors


def test_exactly_square_on_marker_has_a_finite_pose():
    """IPPE_SQUARE returns NaN for a perfect fronto-parallel square at the principal point; the pose stays finite."""
    k = np.array([[415.69219382, 0.0, 319.5], [0.0, 415.69219382, 239.5], [0.0, 0.0, 1.0]])
    det = ArucoDetector(ArucoConfig(marker_size=SIZE), CameraModel(k, width=W, height=H))
    s = 0.075 * k[0, 0] / 2.7
    corners = np.array([[-s, -s], [s, -s], [s, s], [-s, s]]) + [319.5, 239.5]
    d = det.from_corners(1, corners, t=0.0)
    assert np.all(np.isfinite(d.T_cam_marker))
    np.testing.assert_allclose(d.tvec, [0.0, 0.0, 2.7], atol=1e-6)
    assert rotation_angle_deg(d.T_cam_marker[:3, :3], FACING) < 1e-3
    # the next frame's choice still works against a finite memory
    assert det.from_corners(1, corners + 0.01, t=0.1).choice in ("error", "error-ambiguous")


def test_quad_shape_known_answers():
    s = 37.5
    square = np.array([[10.0, 20.0], [10.0 + s, 20.0], [10.0 + s, 20.0 + s], [10.0, 20.0 + s]])
    area, min_side, skew = quad_shape(square)
    assert (
        area == pytest.approx(s * s) and min_side == pytest.approx(s) and skew == pytest.approx(0.0, abs=1e-9)
    )
    # rhombus of side a with corner angles 60 and 120 degrees: area a^2 sin 60, skew 30
    a, th = 20.0, np.radians(60.0)
    rhombus = np.array(
        [[0.0, 0.0], [a, 0.0], [a + a * np.cos(th), a * np.sin(th)], [a * np.cos(th), a * np.sin(th)]]
    )
    area, min_side, skew = quad_shape(rhombus + 5.0)
    assert area == pytest.approx(a * a * np.sin(th))
    assert min_side == pytest.approx(a) and skew == pytest.approx(30.0)
    # a 40 x 10 rectangle: shortest side 10, no skew
    area, min_side, skew = quad_shape(np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 10.0], [0.0, 10.0]]))
    assert (area, min_side) == pytest.approx((400.0, 10.0)) and skew == pytest.approx(0.0, abs=1e-9)


def test_pattern_edges_of_marker_7_known_answer():
    """DICT_ARUCO_ORIGINAL id 7 (7 x 7 cells with the border): 28 outer border/quiet-zone segments and 22 inner ones,
    each one cell long with its black cell on the left (x right, y up)."""
    edges = pattern_edges("DICT_ARUCO_ORIGINAL", 7, SIZE)
    cell, h = SIZE / 7, SIZE / 2
    assert edges.shape == (50, 2, 3)
    np.testing.assert_allclose(np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1), cell)
    on_outline = np.all(np.isclose(np.abs(edges[:, :, :2]), h).any(axis=2), axis=1)
    on_outline &= np.isclose(edges[:, 0, :2], edges[:, 1, :2]).any(axis=1)  # both ends on the same outer side
    assert int(on_outline.sum()) == 28
    bits = generate_marker("DICT_ARUCO_ORIGINAL", 7, 7) < 128  # row 0 at the top: y = h
    d = edges[:, 1, :2] - edges[:, 0, :2]
    mid = 0.5 * (edges[:, 0, :2] + edges[:, 1, :2])
    left = np.column_stack([-d[:, 1], d[:, 0]]) / cell
    for side, want_black in ((0.5, True), (-0.5, False)):
        p = mid + side * cell * left
        col, row = np.floor((p[:, 0] + h) / cell).astype(int), np.floor((h - p[:, 1]) / cell).astype(int)
        inside = (row >= 0) & (row < 7) & (col >= 0) & (col < 7)
        black = np.zeros(len(p), bool)
        black[inside] = bits[row[inside], col[inside]]  # outside the marker: the white quiet zone
        assert np.all(black == want_black)
    # the white data cell at row 1, column 1 meets the border above it: a segment along +x at y = h - cell
    want = np.array([[-h + cell, h - cell, 0.0], [-h + 2 * cell, h - cell, 0.0]])
    assert np.any(np.all(np.isclose(edges, want), axis=(1, 2)))


@pytest.mark.parametrize("dist", [1.5, 1.75])
def test_pattern_points_fix_the_square_on_tilt(dist):
    """Square-on, 3 x 3 samples per pixel: the 4 corners leave the tilt off by more than 3 degrees; the pose refined
    on the cell edges is within 2 degrees and 1 % of the distance."""
    T = pose(dist, x=0.05, y=0.15)
    img = render_marker_view("DICT_ARUCO_ORIGINAL", 7, SIZE, K, T, W, H, supersample=3)
    corners = ArucoDetector(ArucoConfig(marker_size=SIZE, pose_points="corners"), CAM).detect(img)[0]
    pattern = ArucoDetector(ArucoConfig(marker_size=SIZE), CAM).detect(img)[0]  # the default: "pattern"
    assert rotation_angle_deg(corners.T_cam_marker[:3, :3], T[:3, :3]) > 3.0
    assert rotation_angle_deg(pattern.T_cam_marker[:3, :3], T[:3, :3]) <= 2.0
    assert np.linalg.norm(pattern.tvec - T[:3, 3]) <= 0.01 * dist
    np.testing.assert_allclose(pattern.T_cam_marker[:3, :3], cv2.Rodrigues(pattern.rvec)[0], atol=1e-9)
    assert len(pattern.alternatives) == 1 and pattern.reprojection_error < 0.5


def test_pattern_points_at_15_degrees():
    """15 degrees off the normal at 2 m: the 4 corners give 2.4 degrees, the cell edges under 1 degree."""
    T = pose(2.0, yaw_deg=15.0, x=0.1)
    img = render_marker_view("DICT_ARUCO_ORIGINAL", 7, SIZE, K, T, W, H, supersample=3)
    c = ArucoDetector(ArucoConfig(marker_size=SIZE, pose_points="corners"), CAM).detect(img)[0]
    d = ArucoDetector(ArucoConfig(marker_size=SIZE), CAM).detect(img)[0]
    assert rotation_angle_deg(c.T_cam_marker[:3, :3], T[:3, :3]) > 2.0
    assert rotation_angle_deg(d.T_cam_marker[:3, :3], T[:3, :3]) <= 1.0
    assert rotation_angle_deg(d.alternatives[0].T_cam_marker[:3, :3], T[:3, :3]) > 10.0
    with pytest.raises(ArucoError, match="pose_points"):
        ArucoConfig(pose_points="edges")


@pytest.mark.parametrize("dictionary", ["DICT_APRILTAG_36h11", "DICT_APRILTAG_25h9", "DICT_APRILTAG_16h5"])
def test_apriltag_families_through_the_apriltag_library_match_opencv(dictionary):
    """The AprilTag library reads OpenCV's AprilTag markers with the same ids and corners in OpenCV's order."""
    img = np.full((300, 400), 255, np.uint8)
    img[60:220, 100:260] = generate_marker(dictionary, 3, 160)
    img = cv2.GaussianBlur(img, (3, 3), 0.8)
    ours = ArucoDetector(ArucoConfig(dictionary=dictionary, edge_refinement=False)).detect(img)
    cfg = ArucoConfig(dictionary=dictionary, backend="opencv", edge_refinement=False)
    ref = ArucoDetector(cfg).detect(img)
    assert [d.id for d in ours] == [d.id for d in ref] == [3]
    assert np.max(np.abs(ours[0].corners - ref[0].corners)) < 1.5
    assert np.allclose(ours[0].corners[0], [99.5, 59.5], atol=1.5)  # TL first


def test_backend_apriltag_needs_an_apriltag_family():
    with pytest.raises(ArucoError, match="backend 'apriltag' needs an AprilTag dictionary"):
        ArucoConfig(dictionary="DICT_4X4_50", backend="apriltag")
