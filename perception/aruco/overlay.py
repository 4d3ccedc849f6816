"""Annotated output: detected markers drawn on a copy of the image (outline, first corner, id, distance, axes)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from perception.aruco.detector import MarkerDetection
from perception.camera import CameraModel


def draw_detections(
    image: np.ndarray,
    detections: Sequence[MarkerDetection],
    camera: CameraModel | None = None,
    axis_length: float | None = None,
    note: str | None = None,
) -> np.ndarray:
    """A BGR copy of ``image`` with each marker's outline (first corner marked), id, distance and axes
    (x red, y green, z blue; drawn when the detection has a pose and a camera and ``axis_length`` are given)."""
    img = np.asarray(image)
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img[:, :, :3].copy()
    scale = max(1.0, max(out.shape[:2]) / 640.0)
    thick = max(1, round(1.5 * scale))
    for det in detections:
        pts = det.corners.reshape(-1, 1, 2)
        cv2.polylines(out, [np.round(pts).astype(np.int32)], True, (0, 255, 0), thick, cv2.LINE_AA)
        c0 = tuple(int(round(v)) for v in det.corners[0])
        cv2.circle(out, c0, max(2, round(3 * scale)), (0, 0, 255), -1, cv2.LINE_AA)
        label = f"id {det.id}"
        if det.has_pose:
            label += f"  {np.linalg.norm(det.tvec):.2f} m"
            if camera is not None and axis_length:
                cv2.drawFrameAxes(out, camera.K, camera.dist, det.rvec, det.tvec, axis_length, thick)
        org = (int(det.corners[:, 0].min()), int(det.corners[:, 1].min()) - round(6 * scale))
        cv2.putText(out, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
        cv2.putText(out, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (0, 255, 255), thick, cv2.LINE_AA)
    if note:
        org = (round(8 * scale), round(20 * scale))
        cv2.putText(out, note, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, (0, 0, 0), thick + 2, cv2.LINE_AA)
        cv2.putText(out, note, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, (0, 200, 255), thick, cv2.LINE_AA)
    return out
