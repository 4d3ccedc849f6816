"""ArUco markers as textured quads in pybullet.

A marker is a square texture (``cv2.aruco.generateImageMarker`` plus a white quiet zone) on a two-triangle OBJ quad
with explicit UVs, placed just in front of a box face. The marker frame is OpenCV's ArUco convention: origin at the
centre of the black square, x right and y up on the printed face, z out of the face; the corners in the order
cv2.aruco reports them are top-left, top-right, bottom-right, bottom-left.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

# The project's one dictionary registry (numpy and OpenCV only): world files name any of its dictionaries.
from perception.aruco.dictionaries import get_dictionary as aruco_dictionary


@dataclass(frozen=True, eq=False)
class MarkerInfo:
    """Ground truth of a marker in the world (evaluation only)."""

    dictionary: str
    id: int
    size: float  # m, side of the black square
    T_world_marker: np.ndarray  # 4x4, ArUco marker frame

    def corners_world(self) -> np.ndarray:
        """4 x 3 world corners of the black square: TL, TR, BR, BL."""
        return marker_corners(self.T_world_marker, self.size)


def marker_texture(dictionary: str, marker_id: int, side: float, quiet_zone: float, px_per_cell: int = 12):
    """Grey image of the marker with its white quiet zone; returns (image, quiet zone in pixels)."""
    import cv2

    d = aruco_dictionary(dictionary)
    if not 0 <= marker_id < d.bytesList.shape[0]:
        raise ValueError(f"marker id {marker_id} is outside {dictionary} (0..{d.bytesList.shape[0] - 1})")
    cells = d.markerSize + 2
    side_px = cells * px_per_cell
    img = cv2.aruco.generateImageMarker(d, int(marker_id), side_px, borderBits=1)
    q = int(round(quiet_zone / side * side_px))
    img = cv2.copyMakeBorder(img, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
    return img, q


def texture_half_width(img, q: int, side: float) -> float:
    """Half the width in m of a quad carrying ``img`` so that its black square (``img`` minus the ``q``-pixel quiet
    zone) is exactly ``side`` wide, whatever rounding the quiet zone took."""
    return side / 2 * img.shape[0] / (img.shape[0] - 2 * q)


# A unit quad in the marker frame (x right, y up, z out of the face), counter-clockwise seen from +z.
# Image row 0 (the top of the printed marker) is at v = 1: pybullet flips images on load like OpenGL.
_QUAD_OBJ = """# textured unit quad, marker frame
v -1 -1 0
v 1 -1 0
v 1 1 0
v -1 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
f 1/1/1 2/2/1 3/3/1
f 1/1/1 3/3/1 4/4/1
"""


def write_marker_assets(directory: Path, dictionary: str, marker_id: int, side: float, quiet_zone: float):
    """Write the quad OBJ and the texture PNG; returns (obj path, png path, half width of the quad in m)."""
    import cv2

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    obj = directory / "marker_quad.obj"
    if not obj.exists():
        obj.write_text(_QUAD_OBJ)
    img, q = marker_texture(dictionary, marker_id, side, quiet_zone)
    png = directory / f"{dictionary}_{marker_id}_{side:.4f}_{quiet_zone:.4f}.png"
    cv2.imwrite(str(png), cv2.cvtColor(img, cv2.COLOR_GRAY2RGB))
    return obj, png, texture_half_width(img, q, side)


def marker_corners(T_world_marker: np.ndarray, side: float) -> np.ndarray:
    """4 x 3 world corners TL, TR, BR, BL of a square of ``side`` in the ArUco marker frame."""
    h = side / 2
    local = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    return local @ T_world_marker[:3, :3].T + T_world_marker[:3, 3]


def face_frame(normal_world: np.ndarray, centre_world: np.ndarray) -> np.ndarray:
    """Marker frame on a vertical face: z along the outward normal, y up, x = y cross z."""
    z = np.asarray(normal_world, dtype=np.float64)
    z = z / np.linalg.norm(z)
    y = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, centre_world
    return T


def add_marker_body(client: int, T_world_marker: np.ndarray, obj: Path, png: Path, half: float) -> int:
    """A static, collision-free textured quad at ``T_world_marker``; returns the body id."""
    import pybullet as pb

    vis = pb.createVisualShape(
        pb.GEOM_MESH,
        fileName=str(obj),
        meshScale=[half, half, 1.0],
        rgbaColor=[1, 1, 1, 1],
        physicsClientId=client,
    )
    quat = _quat_from_matrix(T_world_marker[:3, :3])
    body = pb.createMultiBody(0, -1, vis, T_world_marker[:3, 3].tolist(), quat, physicsClientId=client)
    tex = pb.loadTexture(str(png), physicsClientId=client)
    pb.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    return body


def _quat_from_matrix(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat().tolist()  # x, y, z, w as pybullet expects
