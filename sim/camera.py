"""Pinhole cameras in pybullet, in the OpenCV convention.

The one place where pybullet's OpenGL matrices meet the project's conventions: camera frame x right, y down,
z forward; pixel (u, v) with integer values at pixel centres, v downwards. :func:`projection_matrix` and
:func:`view_matrix` build pybullet's matrices from an intrinsic matrix ``K`` and a pose ``T_world_cam`` (4x4, OpenCV
camera frame), and :func:`render` returns the image with metric depth. Renderer-agnostic users (the event camera) only
need the images.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# OpenCV camera axes expressed in OpenGL camera axes: x same, y and z flipped.
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics_from_fov(width: int, height: int, vfov_deg: float) -> np.ndarray:
    """K for square pixels, principal point at the image centre, and a vertical field of view."""
    fy = 0.5 * height / np.tan(np.radians(vfov_deg) / 2.0)
    return np.array([[fy, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def projection_matrix(
    K: np.ndarray, width: int, height: int, near: float = 0.02, far: float = 20.0
) -> list[float]:
    """pybullet (column-major OpenGL) projection matrix that renders exactly as ``K`` projects.

    TinyRenderer samples pixel column i at window x = i and image row j at window y = height - 1 - j (integer pixel
    centres, rows flipped), hence the principal-point terms below (measured: rendered blob centroids match the
    projected ones to < 0.1 px; the textbook OpenGL (i + 0.5) terms put the image half a pixel off in x and y)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if K[0, 1] != 0:
        raise ValueError(f"projection_matrix: skewed intrinsics are not supported (K[0,1] = {K[0, 1]})")
    P = np.array(
        [
            [2 * fx / width, 0.0, 1.0 - 2.0 * cx / width, 0.0],
            [0.0, 2 * fy / height, 2.0 * (cy + 1.0) / height - 1.0, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return P.T.reshape(-1).tolist()


def view_matrix(T_world_cam: np.ndarray) -> list[float]:
    """pybullet view matrix for a camera at ``T_world_cam`` (4x4, OpenCV camera frame)."""
    T_world_gl = np.asarray(T_world_cam, dtype=np.float64) @ _CV_TO_GL
    return np.linalg.inv(T_world_gl).T.reshape(-1).tolist()


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_cam (OpenCV frame) of a camera at ``eye`` looking at ``target`` with image-up towards ``up``."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError(f"look_at: the view direction {z} is parallel to up {up}")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def project(
    K: np.ndarray, T_world_cam: np.ndarray, points_world: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Project N x 3 world points; returns (N x 2 pixels, N depths along the optical axis)."""
    pts = np.atleast_2d(np.asarray(points_world, dtype=np.float64))
    T_cam_world = np.linalg.inv(T_world_cam)
    pc = pts @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (pc[:, :2] / z[:, None]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return uv, z


class Render(NamedTuple):
    rgb: np.ndarray  # H x W x 3 uint8
    depth: np.ndarray | None  # H x W float32 metres along the optical axis
    segmentation: np.ndarray | None  # H x W int32 body unique ids (-1: background)


def render(
    client: int,
    T_world_cam: np.ndarray,
    K: np.ndarray,
    width: int,
    height: int,
    *,
    near: float = 0.02,
    far: float = 20.0,
    depth: bool = False,
    segmentation: bool = False,
    shadows: bool = False,
) -> Render:
    """Render with pybullet's TinyRenderer (headless) from ``T_world_cam`` through ``K``."""
    import pybullet as pb

    flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
    _, _, rgba, dbuf, seg = pb.getCameraImage(
        width,
        height,
        viewMatrix=view_matrix(T_world_cam),
        projectionMatrix=projection_matrix(K, width, height, near, far),
        renderer=pb.ER_TINY_RENDERER,
        shadow=int(shadows),
        flags=flags,
        physicsClientId=client,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
    d = None
    if depth:
        buf = np.asarray(dbuf, dtype=np.float32).reshape(height, width)
        d = (far * near / (far - (far - near) * buf)).astype(np.float32)
    s = np.asarray(seg, dtype=np.int32).reshape(height, width) if segmentation else None
    return Render(rgb, d, s)
