"""The session's pieces meet the Protocols the tree and the session are written against."""

from __future__ import annotations

import pytest

from behaviors.config import MissionConfig
from behaviors.interface import RobotBackend, RobotInterface
from behaviors.session import BackendRobot, SimBackend


def test_the_simulator_is_a_robot_backend_and_the_tree_gets_a_robot_interface():
    b = SimBackend(MissionConfig().with_overrides({"camera.size": "160x120"}))
    try:
        assert isinstance(b, RobotBackend) and isinstance(BackendRobot(b), RobotInterface)
        batch = b.advance(0.2)
        # odometry at the first physics step, then at 50 Hz; the lidar at 10 Hz
        assert len(batch.odometry) == 11 and len(batch.scans) in (2, 3) and b.time == pytest.approx(0.2)
        assert b.fault() is None and b.ground_truth_pose() is not None
    finally:
        b.close()


def test_the_ros_robot_is_a_robot_backend():
    pytest.importorskip("rclpy")
    from behaviors.ros.robot import RosBackend

    missing = [n for n in ("resolved", "send_velocity", "advance", "fault", "ground_truth_pose", "close", "time")
               if not hasattr(RosBackend, n)]  # fmt: skip
    assert missing == []


def _two_marker_image(dictionary, ids, size, K, w, h):
    """Two markers of ``dictionary`` (``ids``) side by side, 1.2 m away and turned 25 deg."""
    import numpy as np

    from perception.aruco.synthetic import render_marker_view

    def view(mid, x):
        c, s = np.cos(np.radians(25)), np.sin(np.radians(25))
        T = np.eye(4)
        T[:3, :3] = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.diag([1.0, -1.0, -1.0])
        T[:3, 3] = [x, 0.0, 1.2]
        return render_marker_view(dictionary, mid, size, K, T, w, h)

    a, b = view(ids[0], -1.2 * size), view(ids[1], 1.2 * size)
    return np.where(b != 110, b, a)  # b over a where b is not the renderer's grey background


def test_the_mission_refines_only_the_target_pose():
    """The session's detector refines the target's pose and leaves the other markers with their corner pose."""
    import types

    import numpy as np

    from behaviors.nodes import DetectAruco
    from behaviors.session import MissionSession

    session = MissionSession(MissionConfig().with_overrides({"camera.size": "320x240"}))
    try:
        node = next(b for b in session.tree.root.iterate() if isinstance(b, DetectAruco))
        t = session.target
        other = 1 if t.id == 0 else 0
        K = np.array([[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1]])
        gray = _two_marker_image(t.dictionary, (t.id, other), t.size, K, 320, 240)
        det = node.detector_factory(types.SimpleNamespace(rgb=np.dstack([gray] * 3), K=K, dist=np.zeros(5)))
        assert det.config.pose_ids == (t.id,)
        found = {d.id: d for d in det.detect(gray)}
        assert sorted(found) == sorted([t.id, other])
        corner_pose = {i: det.from_corners(i, d.corners) for i, d in found.items()}
        # the other marker: the pose of its corners; the target: refined on its pattern, a different pose
        assert np.allclose(found[other].T_cam_marker, corner_pose[other].T_cam_marker)
        assert not np.allclose(found[t.id].T_cam_marker, corner_pose[t.id].T_cam_marker, atol=1e-9)
    finally:
        session.backend.close()
