"""Each behaviour against a fake robot, status asserted after each tick."""

import numpy as np
import py_trees
from bt_fakes import T_BASE_CAM, FakeDetection, GeometricDetector, KinematicRobot, ScriptedRobot, box
from py_trees.common import Status

from behaviors.navigation import ExploreFrontiers, NavigateToGoal, Recover
from behaviors.nodes import (
    ComputeStandoffGoal,
    Confirm,
    DetectAruco,
    DetectionConfig,
    MarkerEstimate,
    MarkerKnown,
    SensorsToBlackboard,
    SimTimeout,
)
from perception.mapping import OccupancyGrid
from perception.readings import CameraImage, LidarScan, Odometry
from perception.slam import ScanMatchingSlam

BB = py_trees.blackboard.Blackboard


def tick(b):
    for _ in b.tick():
        pass
    return b.status


def setup(b, **kw):
    for node in b.iterate():
        node.setup(**kw)
    return b


def mapped(robot, slam, n=3):
    """Run sensors for ``n`` steps so the map and pose exist."""
    s = setup(SensorsToBlackboard("s"), robot=robot, slam=slam)
    for _ in range(n):
        assert tick(s) == Status.RUNNING
        robot.step()
    tick(s)
    return s


def test_sensors_to_blackboard_feeds_slam_and_map():
    r = ScriptedRobot()
    slam = ScanMatchingSlam(grid=OccupancyGrid.around((-3, -3, 3, 3)), initial_pose=(0.5, 0.0, 0.0))
    s = setup(SensorsToBlackboard("s"), robot=r, slam=slam)
    assert tick(s) == Status.RUNNING and BB.get("/pose") is None  # nothing yet
    a = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    r.batch.odometry.append(Odometry(0.1, 0.0, 0.0, 0.0))
    r.batch.scans.append(LidarScan(0.1, a, np.full(90, 2.0), 0.12, 8.0, np.eye(4)))
    r.batch.images.append("img")
    r.t = 0.1
    assert tick(s) == Status.RUNNING
    np.testing.assert_allclose(BB.get("/pose"), [0.5, 0.0, 0.0])
    assert BB.get("/grid").occupied().sum() > 50
    assert BB.get("/new_images") == ["img"] and BB.get("/t") == 0.1
    assert len(BB.get("/scan_points")) == 90
    tick(s)
    assert BB.get("/new_images") == []


def _image(t):
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    return CameraImage(t, t, np.zeros((4, 4, 3), np.uint8), K, np.zeros(5), T_BASE_CAM)


class ListDetector:
    def __init__(self, dets):
        self.dets = dets

    def detect(self, rgb, t=None):
        return self.dets


def test_detect_aruco_estimates_world_position_after_min_detections():
    slam = ScanMatchingSlam(initial_pose=(1.0, 2.0, np.pi / 2))
    slam.add_odometry(0.0, (0.0, 0.0, 0.0))
    T_cm = np.eye(4)
    T_cm[:3, :3] = np.diag([-1.0, 1.0, -1.0])  # marker facing the camera
    T_cm[:3, 3] = [0.0, 0.0, 1.5]  # 1.5 m straight ahead of the camera
    other = FakeDetection(3, T_cm.copy())
    d = setup(
        DetectAruco("d", target_id=7, config=DetectionConfig(min_detections=3)),
        robot=ScriptedRobot(),
        slam=slam,
        detector=ListDetector([FakeDetection(7, T_cm), other]),
    )
    for k in range(3):
        BB.set("/new_images", [_image(0.1 * k)])
        assert tick(d) == Status.RUNNING
        assert (BB.get("/marker") is None) == (k < 2)
    m = BB.get("/marker")
    # base at (1, 2) facing +y; camera 0.1 m ahead and 0.3 m up; marker 1.5 m further along +y
    np.testing.assert_allclose(m.position, [1.0, 3.6, 0.3], atol=1e-9)
    np.testing.assert_allclose(m.normal, [0.0, -1.0], atol=1e-9)
    assert m.n == 3 and len(d.frames) == 3


def test_detect_aruco_ignores_far_detections():
    slam = ScanMatchingSlam()
    slam.add_odometry(0.0, (0.0, 0.0, 0.0))
    T_cm = np.eye(4)
    T_cm[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    T_cm[2, 3] = 5.0
    d = setup(
        DetectAruco("d", target_id=7),
        robot=ScriptedRobot(),
        slam=slam,
        detector=ListDetector([FakeDetection(7, T_cm)]),
    )
    for k in range(5):
        BB.set("/new_images", [_image(0.1 * k)])
        tick(d)
    assert BB.get("/marker") is None and len(d.frames) == 5


def test_marker_known_and_standoff_goal():
    k, g = MarkerKnown("k"), ComputeStandoffGoal("g", standoff=0.5)
    assert tick(k) == Status.FAILURE and tick(g) == Status.FAILURE
    BB.set("/marker", MarkerEstimate(np.array([2.0, 1.0, 0.3]), np.array([0.0, 1.0]), 3, 0.0, 1.0))
    assert tick(k) == Status.SUCCESS and tick(g) == Status.SUCCESS
    np.testing.assert_allclose(BB.get("/goal"), [2.0, 1.5, -np.pi / 2])


def test_navigate_reaches_goal_then_succeeds():
    robot = KinematicRobot(box(0, 0, 4, 3), start=(0.6, 0.6, 0.0))
    slam = ScanMatchingSlam(grid=OccupancyGrid.around((0, 0, 4, 3)), initial_pose=(0.6, 0.6, 0.0))
    s = mapped(robot, slam)
    BB.set("/goal", np.array([3.0, 2.0, np.pi]))
    nav = setup(NavigateToGoal("nav"), robot=robot)
    statuses = []
    for _ in range(400):
        tick(s)
        statuses.append(tick(nav))
        if statuses[-1] != Status.RUNNING:
            break
        robot.step()
    assert statuses[0] == Status.RUNNING and statuses[-1] == Status.SUCCESS
    assert np.hypot(robot.pose[0] - 3.0, robot.pose[1] - 2.0) < 0.06
    assert abs(np.angle(np.exp(1j * (robot.pose[2] - np.pi)))) < np.radians(4)
    assert robot.commands[-1] == (0.0, 0.0)
    assert tick(nav) == Status.SUCCESS  # already there: succeeds at once


def test_navigate_blocked_sets_stuck_and_fails():
    robot = KinematicRobot(box(0, 0, 4, 3), start=(0.6, 1.5, 0.0))
    slam = ScanMatchingSlam(grid=OccupancyGrid.around((0, 0, 4, 3)), initial_pose=(0.6, 1.5, 0.0))
    s = mapped(robot, slam)
    BB.set("/goal", np.array([3.0, 1.5, 0.0]))
    nav = setup(NavigateToGoal("nav"), robot=robot)
    statuses = []
    for _ in range(100):
        tick(s)
        BB.set("/scan_points", np.array([[0.25, 0.0]]))  # something right ahead, unseen by the map
        statuses.append(tick(nav))
        if statuses[-1] != Status.RUNNING:
            break
        robot.step()
    assert statuses[-1] == Status.FAILURE and BB.get("/stuck") is True
    assert 25 <= len(statuses) <= 40  # blocked_timeout 3 s at 10 Hz
    assert abs(robot.pose[0] - 0.6) < 1e-9  # never drove into it
    assert tick(nav) == Status.FAILURE  # while stuck


def test_recover_backs_up_rotates_and_clears_stuck():
    robot = KinematicRobot(box(0, 0, 4, 3), start=(2.0, 1.5, 0.0))
    slam = ScanMatchingSlam(grid=OccupancyGrid.around((0, 0, 4, 3)), initial_pose=(2.0, 1.5, 0.0))
    s = mapped(robot, slam, n=1)
    rec = setup(Recover("rec"), robot=robot)
    assert tick(rec) == Status.FAILURE  # not stuck
    BB.set("/stuck", True)
    start = robot.pose.copy()
    for _ in range(100):
        tick(s)
        assert tick(rec) == Status.RUNNING
        if not BB.get("/stuck"):
            break
        robot.step()
    assert not BB.get("/stuck") and BB.get("/recoveries") == 1
    assert robot.pose[0] < start[0] - 0.15  # backed up
    assert abs(np.angle(np.exp(1j * (robot.pose[2] - start[2])))) > np.radians(80)
    assert tick(rec) == Status.FAILURE


def test_confirm_waits_for_fresh_detections_at_the_goal():
    robot = ScriptedRobot()
    BB.set("/goal", np.array([1.0, 1.0, 0.0]))
    BB.set("/pose", np.array([1.5, 1.0, 0.0]))
    BB.set("/marker", MarkerEstimate(np.zeros(3), np.array([1.0, 0.0]), 3, 0.0, 0.0))
    c = setup(Confirm("c", settle=0.5, fresh=2), robot=robot)
    assert tick(c) == Status.RUNNING  # not at the goal: navigation takes over
    c.stop(Status.INVALID)
    BB.set("/pose", np.array([1.02, 1.0, 0.01]))
    assert tick(c) == Status.RUNNING
    robot.t = 1.0
    assert tick(c) == Status.RUNNING  # settled but no fresh detection
    BB.set("/marker", MarkerEstimate(np.zeros(3), np.array([1.0, 0.0]), 5, 0.0, 1.0))
    assert tick(c) == Status.SUCCESS and BB.get("/arrived") is True
    assert robot.commands[-1] == (0.0, 0.0)


def test_explore_moves_towards_frontier_and_fails_when_explored():
    # a closed 3 x 2 m room: explored after the first scans
    robot = KinematicRobot(box(0, 0, 3, 2), start=(1.0, 1.0, 0.0))
    slam = ScanMatchingSlam(grid=OccupancyGrid.around((0, 0, 3, 2)), initial_pose=(1.0, 1.0, 0.0))
    s = mapped(robot, slam)
    ex = setup(ExploreFrontiers("ex"), robot=robot)
    statuses = []
    for _ in range(200):
        tick(s)
        statuses.append(tick(ex))
        if statuses[-1] != Status.RUNNING:
            break
        robot.step()
    assert statuses[-1] == Status.FAILURE and BB.get("/explored") is True
    assert "explored" in BB.get("/failure_reason")


def test_explore_drives_into_unknown_corridor():
    walls = box(0, 0, 12, 1.2)
    robot = KinematicRobot(walls, start=(0.6, 0.6, 0.0))
    slam = ScanMatchingSlam(grid=OccupancyGrid.around((0, 0, 12, 1.2)), initial_pose=(0.6, 0.6, 0.0))
    s = mapped(robot, slam)
    ex = setup(ExploreFrontiers("ex"), robot=robot)
    statuses = []
    for _ in range(400):
        tick(s)
        statuses.append(tick(ex))
        if statuses[-1] != Status.RUNNING:
            break
        robot.step()
    assert statuses.count(Status.RUNNING) > 20 and statuses[-1] == Status.FAILURE
    assert robot.pose[0] > 3.0  # went down the corridor, beyond the initial 3 m of cleared space
    assert BB.get("/explored") is True  # the corridor's far end is mapped now
    assert BB.get("/grid").free()[tuple(BB.get("/grid").world_to_cell([[11.5, 0.6]])[0])]


def test_sim_timeout_uses_robot_clock():
    robot = ScriptedRobot()
    child = py_trees.behaviours.StatusQueue("child", [Status.RUNNING] * 10, eventually=Status.SUCCESS)
    to = SimTimeout("to", child, duration=1.0)
    to.setup(robot=robot)
    assert tick(to) == Status.RUNNING
    robot.t = 0.9
    assert tick(to) == Status.RUNNING
    robot.t = 1.2
    assert tick(to) == Status.FAILURE and child.status == Status.INVALID
    assert "time budget" in BB.get("/failure_reason")
    child2 = py_trees.behaviours.StatusQueue("child2", [Status.RUNNING], eventually=Status.SUCCESS)
    to2 = SimTimeout("to2", child2, duration=1.0)
    to2.setup(robot=robot)
    assert tick(to2) == Status.RUNNING and tick(to2) == Status.SUCCESS


def test_geometric_detector_fake_agrees_with_detect_aruco():
    robot = KinematicRobot(box(0, 0, 4, 3), start=(1.0, 1.5, 0.0))
    slam = ScanMatchingSlam(grid=OccupancyGrid.around((0, 0, 4, 3)), initial_pose=(1.0, 1.5, 0.0))
    s = mapped(robot, slam)
    det = GeometricDetector(robot, (3.0, 1.6, 0.3), np.pi, marker_id=7)
    d = setup(DetectAruco("d", 7), robot=robot, slam=slam, detector=det)
    for _ in range(20):
        tick(s)
        tick(d)
        robot.step()
    np.testing.assert_allclose(BB.get("/marker").position, [3.0, 1.6, 0.3], atol=1e-6)


def test_detect_aruco_keeps_detections_until_slam_has_odometry():
    slam = ScanMatchingSlam(initial_pose=(1.0, 2.0, np.pi / 2))  # no odometry yet
    T_cm = np.eye(4)
    T_cm[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    T_cm[:3, 3] = [0.0, 0.0, 1.5]
    d = setup(
        DetectAruco("d", target_id=7),
        robot=ScriptedRobot(),
        slam=slam,
        detector=ListDetector([FakeDetection(7, T_cm)]),
    )
    BB.set("/new_images", [_image(0.0)])
    assert tick(d) == Status.RUNNING  # an image before the first odometry
    assert BB.get("/marker") is None and len(d.frames) == 1
    slam.add_odometry(0.05, (0.0, 0.0, 0.0))
    BB.set("/new_images", [])
    assert tick(d) == Status.RUNNING
    np.testing.assert_allclose(BB.get("/marker").position, [1.0, 3.6, 0.3], atol=1e-9)


def test_detect_aruco_gives_the_detector_the_gray_of_the_rgb_image():
    import cv2

    from perception.aruco import ArucoConfig, ArucoDetector, generate_marker
    from perception.camera import CameraModel

    # white as pure red and black as pure blue (RGB): read as BGR, the marker would come out inverted
    code = generate_marker("DICT_4X4_50", 7, 120)
    page = np.full((240, 320), 255, np.uint8)
    page[60:180, 100:220] = code
    rgb = np.where(page[..., None] > 127, [255, 0, 0], [0, 0, 255]).astype(np.uint8)
    assert ArucoDetector(ArucoConfig("DICT_4X4_50")).detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))  # sanity
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    slam = ScanMatchingSlam()
    slam.add_odometry(0.0, (0.0, 0.0, 0.0))
    d = setup(
        DetectAruco("d", target_id=7),
        robot=ScriptedRobot(),
        slam=slam,
        detector=ArucoDetector(
            ArucoConfig("DICT_4X4_50", 0.15), camera=CameraModel(K, np.zeros(5), 320, 240)
        ),
    )
    BB.set("/new_images", [CameraImage(0.0, 0.0, rgb, K, np.zeros(5), T_BASE_CAM)])
    assert tick(d) == Status.RUNNING
    assert len(d.frames) == 1 and [det.id for det in d.frames[0][1]] == [7]
    assert BB.get("/marker") is not None


def _marker_seen_at(view_deg: float) -> np.ndarray:
    """T_cam_marker of a marker 1.5 m ahead on the optical axis, its normal turned ``view_deg`` from the line of
    sight (about the camera's vertical axis)."""
    a = np.radians(view_deg)
    T = np.eye(4)
    z = np.array([np.sin(a), 0.0, -np.cos(a)])  # the outward normal, towards the camera when view_deg = 0
    y = np.array([0.0, 1.0, 0.0])
    T[:3, :3] = np.stack([np.cross(y, z), y, z], axis=1)
    T[:3, 3] = [0.0, 0.0, 1.5]
    return T


class _OneByOne:
    """A detector that sees the next of ``dets`` in each image."""

    def __init__(self, dets):
        self.dets = list(dets)

    def detect(self, rgb, t=None):
        return [self.dets.pop(0)]


def test_detections_seen_too_obliquely_are_not_observations():
    """Past max_view_angle (60 deg) the planar pose ambiguity leaves the normal unknown: such views are counted and
    dropped; a view at 50 deg is used."""
    slam = ScanMatchingSlam(initial_pose=(1.0, 2.0, np.pi / 2))
    slam.add_odometry(0.0, (0.0, 0.0, 0.0))
    views = [75.0, 65.0, 50.0]
    d = setup(
        DetectAruco("d", target_id=7),
        robot=ScriptedRobot(),
        slam=slam,
        detector=_OneByOne([FakeDetection(7, _marker_seen_at(v)) for v in views]),
    )
    for k in range(2):
        BB.set("/new_images", [_image(0.0)])
        tick(d)
        assert BB.get("/marker") is None and d.oblique == k + 1
    BB.set("/new_images", [_image(0.0)])
    tick(d)
    assert d.oblique == 2 and BB.get("/marker") is not None and BB.get("/marker").n == 1
