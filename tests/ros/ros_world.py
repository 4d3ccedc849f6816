"""Helpers of the bridge and recording tests: a small world: the robot starts 1 m in front of an ArUco box."""

from __future__ import annotations

import numpy as np

WORLD = """\
name: facing
robot: {start: [0.8, 2.0], yaw_deg: 0}
walls:
  - {from: [0.0, 0.0], to: [4.0, 0.0]}
  - {from: [4.0, 0.0], to: [4.0, 4.0]}
  - {from: [4.0, 4.0], to: [0.0, 4.0]}
  - {from: [0.0, 4.0], to: [0.0, 0.0]}
marker_boxes:
  - pose: [2.2, 2.0]
    size: [0.4, 0.4, 0.5]
    markers:
      - {dictionary: DICT_4X4_50, id: 3, side: 0.2, face: -x, height: 0.3, quiet_zone: 0.03}
"""

CAMERA_SIZE = (160, 120)  # small images keep the tests fast
CAMERA_RATE = 10.0  # Hz


def true_T_cam_marker(world_file) -> np.ndarray:
    """The marker's pose in the camera frame with the robot at its start pose (ground truth)."""
    from perception.messages import se2_transform
    from sim.sensors import CameraConfig
    from sim.world import load_world_spec
    from sim.world_spec import marker_pose

    spec = load_world_spec(world_file)
    box = spec.marker_boxes[0]
    T_world_marker = marker_pose(box, box.markers[0])
    T_world_cam = se2_transform(*spec.robot_start) @ CameraConfig().T_base_cam
    return np.linalg.inv(T_world_cam) @ T_world_marker


def stop_process(proc, timeout: float = 20.0) -> None:
    """End a node started by a test: SIGINT (its clean shutdown), then SIGKILL if it does not end in time."""
    import signal
    import subprocess

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
