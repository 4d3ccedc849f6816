"""DAVIS-like benchmark recordings rendered with pybullet, with exact feature ground truth.

Presets modelled on the RPG Event Camera Dataset (Mueggler et al., IJRR 2017), 240x180 like the DAVIS240C:

- ``shapes_translation``, ``shapes_rotation``, ``shapes_6dof``: black shapes on a white plane (an OpenCV-drawn,
  antialiased texture on a pybullet mesh), seen from 0.5 m; the camera translates, rotates, or both, and moves faster
  and faster over the recording (oscillations whose frequency grows linearly with time);
- ``boxes``: checkered boxes standing on a textured ground plane, seen obliquely, so depth varies and corners get
  occluded.

Frames are rendered with TinyRenderer (:func:`sim.camera.render`) at times planned so that the image moves by at most
``max_px`` pixels between two samples (:func:`sim.event_camera.plan_sample_times`), fed to the event camera, and every
``1 / frame_rate`` s one of them is kept as an APS frame. The ground-truth tracks are the projections of the scene's
3-D corner points (the shapes' vertices, the boxes' vertices and checker junctions), written every ``gt_step`` s while
a point is inside the image, in front of the camera and, for ``boxes``, not hidden (a pybullet ray test against the
boxes' collision shapes, which are the rendered geometry). A point that leaves and comes back gets a new track id.
"""

from __future__ import annotations

import contextlib
import json
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from eventbot.run_folder import RunFolder
from sim.camera import look_at, project, render
from sim.errors import SimError
from sim.event_camera import EventCamera, EventCameraConfig, check_motion, plan_sample_times
from sim.sequence_presets import PRESETS
from tracker.io import Calibration, write_dataset
from tracker.tracks import write_tracks


class SequenceError(SimError):
    """Bad sequence parameters (preset, duration, output folder)."""


@dataclass(frozen=True)
class SequenceConfig:
    width: int = 240  # DAVIS240C sensor (RPG Event Camera Dataset)
    height: int = 180
    fx: float = 199.1  # focal length of the RPG shapes sequences' calib.txt (~199 px), no distortion here
    frame_rate: float = 22.0  # APS frame rate of the RPG sequences (about 22 Hz)
    gt_step: float = 0.002  # s between ground-truth track samples
    max_px: float = 1.0  # apparent motion between two rendered samples (ESIM adaptive sampling, v2e: 1 px)
    dt_max: float = 0.01  # s, longest interval between samples even when the camera is almost still
    # The DVS: v2e defaults except the thresholds, raised to 0.3 (log units) so that the shapes' contrast gives event
    # rates of the order of the real recordings (hundreds of thousands per second at speed).
    camera: EventCameraConfig = field(default_factory=lambda: EventCameraConfig(c_pos=0.3, c_neg=0.3))


class SequenceInfo(NamedTuple):
    preset: str
    duration: float
    seed: int
    out: Path | None
    n_events: int
    events_per_s: float
    n_samples: int
    n_frames: int
    n_gt_tracks: int
    max_motion_px: float
    render_time: float  # s spent in pybullet rendering
    event_time: float  # s spent in the event camera model
    total_time: float  # s for the whole generation (writing included)


@dataclass
class Scene:
    """A built pybullet scene: its client, the camera motion and the 3-D points whose tracks are the ground truth."""

    client: int
    pose: Callable[[float], np.ndarray]  # t -> T_world_cam (4x4, OpenCV camera frame)
    corners: np.ndarray  # N x 3 world points (ground-truth features)
    polygons: list[np.ndarray]  # the shapes' outlines (world, M x 3 each), for checks
    motion_points: np.ndarray  # world points sampling the visible scene (for the apparent motion)
    occlusions: bool  # whether corners can hide behind geometry (then checked by ray tests)
    tmpdir: tempfile.TemporaryDirectory = field(repr=False, default=None)
    solid_centres: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # centres of the boxes

    def close(self) -> None:
        import pybullet as pb

        pb.disconnect(self.client)
        if self.tmpdir is not None:
            self.tmpdir.cleanup()


# ----------------------------------------------------------------------------------------------------- textures


def _regular_polygon(n: int, r: float, rot: float, star: bool = False) -> np.ndarray:
    if star:
        ang = rot + np.arange(2 * n) * np.pi / n
        rad = np.where(np.arange(2 * n) % 2 == 0, r, 0.45 * r)
        return np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    ang = rot + np.arange(n) * 2 * np.pi / n
    return np.column_stack([r * np.cos(ang), r * np.sin(ang)])


def _random_shapes(rng: np.random.Generator, region: tuple[float, float, float, float], n: int):
    """Random non-overlapping shapes in region (x0, y0, x1, y1) metres: (polygons with corners, ellipses)."""
    kinds = ["triangle", "square", "rectangle", "pentagon", "hexagon", "star", "ellipse"]
    x0, y0, x1, y1 = region
    placed: list[tuple[np.ndarray, float]] = []
    polys, ellipses = [], []
    for _ in range(n * 40):
        if len(placed) >= n:
            break
        r = rng.uniform(0.035, 0.06)
        c = np.array([rng.uniform(x0 + r, x1 - r), rng.uniform(y0 + r, y1 - r)])
        if any(np.linalg.norm(c - pc) < r + pr + 0.03 for pc, pr in placed):
            continue
        placed.append((c, r))
        kind = kinds[len(placed) % len(kinds)]
        rot = rng.uniform(0, 2 * np.pi)
        if kind == "ellipse":
            ellipses.append((c, (r, 0.6 * r), rot))
            continue
        if kind == "rectangle":
            p = np.array([[-r, -0.55 * r], [r, -0.55 * r], [r, 0.55 * r], [-r, 0.55 * r]])
            cr, sr = np.cos(rot), np.sin(rot)
            p = p @ np.array([[cr, sr], [-sr, cr]])
        else:
            nv = {"triangle": 3, "square": 4, "pentagon": 5, "hexagon": 6, "star": 5}[kind]
            p = _regular_polygon(nv, r, rot, star=kind == "star")
        polys.append(p + c)
    return polys, ellipses


class _Texture(NamedTuple):
    path: Path
    px_per_m: float
    origin: tuple[float, float]  # world (x, y) of texture pixel (0, 0)'s corner; u along -y, v along -x


def _draw_texture(
    path: Path, size: tuple[int, int], px_per_m: float, origin, polys, ellipses, blur_px: float
):
    """Draw shapes (world metres on the plane) dark on white, antialiased, and save to ``path``."""
    w, h = size
    img = np.full((h, w), 235, np.uint8)
    shift = 4

    def to_px(p):  # world (x, y) -> texture (u, v), pixel centres at integers
        u = (origin[1] - p[:, 1]) * px_per_m - 0.5
        v = (origin[0] - p[:, 0]) * px_per_m - 0.5
        return np.column_stack([u, v])

    for p in polys:
        q = np.round(to_px(p) * (1 << shift)).astype(np.int32)
        cv2.fillPoly(img, [q], 20, lineType=cv2.LINE_AA, shift=shift)
    for c, axes, rot in ellipses:
        uc = to_px(np.array([c]))[0]
        cv2.ellipse(
            img,
            (int(round(uc[0] * 16)), int(round(uc[1] * 16))),
            (int(round(axes[0] * px_per_m * 16)), int(round(axes[1] * px_per_m * 16))),
            np.degrees(rot),
            0,
            360,
            20,
            -1,
            cv2.LINE_AA,
            4,
        )
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    if not cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)):
        raise SequenceError(f"{path}: could not write the texture")
    return img


def _textured_plane(pb, client, tex: _Texture, size_m: tuple[float, float], z: float = 0.0) -> int:
    """A horizontal rectangle (world x along -v, y along -u of the texture) carrying the texture."""
    ox, oy = tex.origin
    wx, wy = size_m  # extent along world x and y
    verts = [[ox, oy, z], [ox, oy - wy, z], [ox - wx, oy - wy, z], [ox - wx, oy, z]]
    uvs = [[0, 1], [1, 1], [1, 0], [0, 0]]  # TinyRenderer: v = 0 is the texture's bottom row
    vs = pb.createVisualShape(
        pb.GEOM_MESH,
        vertices=verts,
        indices=[0, 2, 1, 0, 3, 2],  # counter-clockwise seen from above
        uvs=uvs,
        normals=[[0, 0, 1]] * 4,
        physicsClientId=client,
    )
    body = pb.createMultiBody(0, -1, vs, physicsClientId=client)
    tid = pb.loadTexture(str(tex.path), physicsClientId=client)
    pb.changeVisualShape(
        body, -1, textureUniqueId=tid, rgbaColor=[1, 1, 1, 1], specularColor=[0, 0, 0], physicsClientId=client
    )
    return body


# -------------------------------------------------------------------------------------------------------- motion


def _chirp_phase(t: float, f0: float, tau: float) -> float:
    """Phase of an oscillation whose frequency f0 (1 + t / tau) grows linearly with time."""
    return 2 * np.pi * f0 * (t + t * t / (2 * tau))


@dataclass(frozen=True)
class _Oscillation:
    """Camera offsets -A cos(phase) per axis (at rest at t = 0): translation (world, m), rotation (camera axes, rad)."""

    trans_amp: tuple[float, float, float]
    trans_f0: tuple[float, float, float]
    rot_amp: tuple[float, float, float]
    rot_f0: tuple[float, float, float]
    tau: float = 5.0  # s: the motion is twice as fast at 5 s, three times at 10 s...

    def pose(self, base: np.ndarray, t: float) -> np.ndarray:
        tr = [-a * np.cos(_chirp_phase(t, f, self.tau)) for a, f in zip(self.trans_amp, self.trans_f0)]
        rv = [-a * np.cos(_chirp_phase(t, f, self.tau)) for a, f in zip(self.rot_amp, self.rot_f0)]
        T = base.copy()
        T[:3, 3] = base[:3, 3] + np.asarray(tr)
        T[:3, :3] = base[:3, :3] @ Rotation.from_rotvec(rv).as_matrix()
        return T


_MOTIONS = {
    "shapes_translation": _Oscillation((0.07, 0.06, 0.05), (0.31, 0.43, 0.23), (0, 0, 0), (1, 1, 1)),
    "shapes_rotation": _Oscillation((0, 0, 0), (1, 1, 1), (0.1, 0.09, 0.3), (0.37, 0.29, 0.23)),
    "shapes_6dof": _Oscillation(
        (0.05, 0.04, 0.04), (0.31, 0.43, 0.23), (0.07, 0.06, 0.2), (0.37, 0.29, 0.19)
    ),
    "boxes": _Oscillation((0.06, 0.12, 0.05), (0.29, 0.23, 0.31), (0.05, 0.06, 0.05), (0.37, 0.41, 0.27)),
}


# -------------------------------------------------------------------------------------------------------- scenes


def _connect():
    import pybullet as pb

    return pb, pb.connect(pb.DIRECT)


def _shapes_scene(preset: str, rng: np.random.Generator, cfg: SequenceConfig) -> Scene:
    pb, client = _connect()
    tmp = tempfile.TemporaryDirectory(prefix="eventbot-tex-")
    height = 0.5
    size_m = (1.2, 1.6)  # along world x (image up/down), y (image left/right)
    px_per_m = 1280.0
    tex = _Texture(Path(tmp.name) / "shapes.png", px_per_m, (size_m[0] / 2, size_m[1] / 2))
    view = (height * cfg.height / cfg.fx, height * cfg.width / cfg.fx)  # metres seen along x, y
    region = (-0.6 * view[0], -0.6 * view[1], 0.6 * view[0], 0.6 * view[1])
    polys, ellipses = _random_shapes(rng, region, 12)
    texels_per_px = px_per_m * height / cfg.fx
    tsize = (int(round(size_m[1] * px_per_m)), int(round(size_m[0] * px_per_m)))
    _draw_texture(tex.path, tsize, px_per_m, tex.origin, polys, ellipses, blur_px=0.5 * texels_per_px)
    _textured_plane(pb, client, tex, size_m)
    base = look_at([0.0, 0.0, height], [0.0, 0.0, 0.0], up=(1.0, 0.0, 0.0))
    osc = _MOTIONS[preset]

    def pose(t: float) -> np.ndarray:
        return osc.pose(base, t)

    polys3 = [np.column_stack([p, np.zeros(len(p))]) for p in polys]
    corners = np.concatenate(polys3) if polys3 else np.zeros((0, 3))
    gx, gy = np.meshgrid(np.linspace(-0.55, 0.55, 12), np.linspace(-0.75, 0.75, 16))
    grid = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    return Scene(client, pose, corners, polys3, np.concatenate([corners, grid]), False, tmp)


def _box_mesh(pb, client, centre, size, yaw, tex_id) -> tuple[np.ndarray, np.ndarray]:
    """A box (mesh with a 2x2 checker texture on each face); returns (8 vertices, checker junctions) in world."""
    hx, hy, hz = np.asarray(size) / 2
    faces = [  # (normal, u axis, v axis) in the box frame
        ([1, 0, 0], [0, 1, 0], [0, 0, 1]),
        ([-1, 0, 0], [0, -1, 0], [0, 0, 1]),
        ([0, 1, 0], [-1, 0, 0], [0, 0, 1]),
        ([0, -1, 0], [1, 0, 0], [0, 0, 1]),
        ([0, 0, 1], [1, 0, 0], [0, 1, 0]),
    ]
    half = np.array([hx, hy, hz])
    verts, uvs, normals, idx, junctions = [], [], [], [], []
    for n, u, v in faces:
        n, u, v = (np.asarray(a, float) for a in (n, u, v))
        c = n * half
        eu, ev = u * half, v * half
        k = len(verts)
        for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            verts.append(c + su * eu + sv * ev)
            uvs.append([(su + 1) / 2, (sv + 1) / 2])
            normals.append(n)
        idx += [k, k + 1, k + 2, k, k + 2, k + 3]
        junctions += [c] + [c + s * eu for s in (-1, 1)] + [c + s * ev for s in (-1, 1)]
    R = Rotation.from_euler("z", yaw).as_matrix()
    pos = np.asarray(centre, float)
    vs = pb.createVisualShape(
        pb.GEOM_MESH,
        vertices=np.asarray(verts).tolist(),
        indices=idx,
        uvs=uvs,
        normals=np.asarray(normals).tolist(),
        physicsClientId=client,
    )
    q = Rotation.from_matrix(R).as_quat()
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hy, hz], physicsClientId=client)
    body = pb.createMultiBody(
        0, col, vs, basePosition=pos.tolist(), baseOrientation=q.tolist(), physicsClientId=client
    )
    pb.changeVisualShape(
        body,
        -1,
        textureUniqueId=tex_id,
        rgbaColor=[1, 1, 1, 1],
        specularColor=[0, 0, 0],
        physicsClientId=client,
    )
    corners8 = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    junc = np.unique(np.round(np.asarray(junctions), 9), axis=0)
    return corners8 @ R.T + pos, junc @ R.T + pos


def _boxes_scene(rng: np.random.Generator, cfg: SequenceConfig) -> Scene:
    pb, client = _connect()
    tmp = tempfile.TemporaryDirectory(prefix="eventbot-tex-")
    size_m = (2.6, 2.4)
    px_per_m = 800.0
    tex = _Texture(Path(tmp.name) / "ground.png", px_per_m, (1.7, size_m[1] / 2))
    polys, ellipses = _random_shapes(rng, (-0.1, -0.5, 0.7, 0.5), 14)
    tsize = (int(round(size_m[1] * px_per_m)), int(round(size_m[0] * px_per_m)))
    _draw_texture(tex.path, tsize, px_per_m, tex.origin, polys, ellipses, blur_px=1.5)
    _textured_plane(pb, client, tex, size_m)
    checker = np.full((256, 256), 200, np.uint8)
    checker[:128, :128] = 45
    checker[128:, 128:] = 45
    checker = cv2.GaussianBlur(checker, (0, 0), 4.0)  # ~0.5 screen px: box faces span 25-60 px of the image
    cpath = Path(tmp.name) / "checker.png"
    cv2.imwrite(str(cpath), checker)
    tid = pb.loadTexture(str(cpath), physicsClientId=client)
    box_pts, centres = [], []
    placed: list[tuple[np.ndarray, float]] = []
    for _ in range(200):
        if len(placed) >= 6:
            break
        s = rng.uniform(0.07, 0.14, 3)
        s[2] = rng.uniform(0.06, 0.16)
        c = np.array([rng.uniform(0.0, 0.6), rng.uniform(-0.35, 0.35)])
        r = 0.75 * max(s[0], s[1])
        if any(np.linalg.norm(c - pc) < r + pr + 0.02 for pc, pr in placed):
            continue
        placed.append((c, r))
        centres.append([c[0], c[1], s[2] / 2 + 1e-4])
        v8, junc = _box_mesh(pb, client, centres[-1], s, rng.uniform(0, np.pi), tid)
        box_pts += [v8, junc]
    base = look_at([-0.35, 0.0, 0.6], [0.35, 0.0, 0.0], up=(0.0, 0.0, 1.0))
    osc = _MOTIONS["boxes"]

    def pose(t: float) -> np.ndarray:
        return osc.pose(base, t)

    polys3 = [np.column_stack([p, np.zeros(len(p))]) for p in polys]
    corners = np.concatenate(polys3 + box_pts)
    gx, gy = np.meshgrid(np.linspace(-0.2, 1.4, 12), np.linspace(-1.0, 1.0, 12))
    grid = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    return Scene(
        client,
        pose,
        corners,
        polys3,
        np.concatenate([corners, grid]),
        True,
        tmp,
        solid_centres=np.array(centres),
    )


def build_scene(preset: str, rng: np.random.Generator, cfg: SequenceConfig | None = None) -> Scene:
    """Build a preset's pybullet scene (headless)."""
    cfg = cfg or SequenceConfig()
    if preset not in PRESETS:
        raise SequenceError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    if preset == "boxes":
        return _boxes_scene(rng, cfg)
    return _shapes_scene(preset, rng, cfg)


def intrinsics(cfg: SequenceConfig) -> np.ndarray:
    return np.array(
        [[cfg.fx, 0.0, (cfg.width - 1) / 2], [0.0, cfg.fx, (cfg.height - 1) / 2], [0.0, 0.0, 1.0]]
    )


# ---------------------------------------------------------------------------------------------------- generation


def _in_image(uv: np.ndarray, z: np.ndarray, cfg: SequenceConfig, margin: float = 0.0) -> np.ndarray:
    return (
        (z > 0.05)
        & (uv[:, 0] >= -margin)
        & (uv[:, 0] <= cfg.width - 1 + margin)
        & (uv[:, 1] >= -margin)
        & (uv[:, 1] <= cfg.height - 1 + margin)
    )


def visible_points(
    K: np.ndarray, T_world_cam: np.ndarray, points: np.ndarray, cfg: SequenceConfig, client: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Project points; returns (N x 2 pixels, visible mask): inside the image, in front and, given a pybullet client,
    not hidden: the ray from the camera centre to the point, stopped 3 mm short, hits no collision geometry."""
    uv, z = project(K, T_world_cam, points)
    ok = _in_image(uv, z, cfg)
    if client is not None and ok.any():
        import pybullet as pb

        i = np.flatnonzero(ok)
        c = T_world_cam[:3, 3]
        d = points[i] - c
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        ends = c + d * (1.0 - 0.003 / dist)
        hits = pb.rayTestBatch([c.tolist()] * len(i), ends.tolist(), physicsClientId=client)
        ok[i] = np.array([hit[0] < 0 for hit in hits])
    return uv, ok


def _tracks_from_visibility(
    times: np.ndarray, uv: np.ndarray, vis: np.ndarray, min_len: int = 2
) -> np.ndarray:
    """N x 4 (id, t, x, y) from per-time projections (T x P x 2) and visibility (T x P); one id per visible run."""
    runs = []
    for j in range(vis.shape[1]):
        v = np.concatenate([[False], vis[:, j], [False]]).astype(np.int8)
        d = np.diff(v)
        for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            if e - s >= min_len:
                runs.append((s, j, e))
    runs.sort()
    rows = []
    for tid, (s, j, e) in enumerate(runs):
        rows.append(np.column_stack([np.full(e - s, tid), times[s:e], uv[s:e, j]]))
    return np.concatenate(rows) if rows else np.zeros((0, 4))


def _pose_row(t: float, T: np.ndarray) -> list[float]:
    q = Rotation.from_matrix(T[:3, :3]).as_quat()  # x y z w
    return [t, *T[:3, 3].tolist(), *q.tolist()]


def generate_sequence(
    preset: str,
    duration: float,
    seed: int = 0,
    out: str | Path | None = None,
    progress: bool = True,
    config: SequenceConfig | None = None,
    overwrite: bool = False,
) -> SequenceInfo:
    """Render a preset for ``duration`` seconds and write an RPG-layout dataset to ``out`` (if given).

    The folder gets events.txt, images.txt + images/, calib.txt, groundtruth.txt (T_world_cam, OpenCV camera frame),
    gt_tracks.txt (id t x y) and sequence.json (parameters and figures). It is written as a run folder
    (:mod:`eventbot.run_folder`): staged beside ``out`` and swapped in whole, so an interrupted run never leaves new
    events beside old frames and ground truth; an existing folder no eventbot command wrote is refused unless
    ``overwrite``."""
    t_start = time.perf_counter()
    if preset not in PRESETS:
        raise SequenceError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    if not (np.isfinite(duration) and duration > 0):
        raise SequenceError(f"duration must be a positive number of seconds, got {duration!r}")
    if int(seed) != seed or seed < 0:
        raise SequenceError(f"seed must be a non-negative integer, got {seed!r}")
    cfg = config or SequenceConfig()
    folder = None
    if out is not None:
        out = Path(out)
        if out.exists() and not out.is_dir():
            raise SequenceError(f"{out}: the output path exists and is not a folder")
        folder = RunFolder(
            out, command="eventbot-events sequence", overwrite=overwrite
        )  # checked before rendering
    rng = np.random.default_rng(int(seed))
    with folder or contextlib.nullcontext() as run:
        scene = build_scene(preset, rng, cfg)
        try:
            stage = run.path if run is not None else None
            info = _generate(scene, preset, float(duration), int(seed), stage, progress, cfg, rng, t_start)
        finally:
            scene.close()
    return info._replace(out=out)


def _generate(scene, preset, duration, seed, out, progress, cfg, rng, t_start) -> SequenceInfo:
    K = intrinsics(cfg)
    w, h = cfg.width, cfg.height
    mp = scene.motion_points

    def displacement(ta: float, tb: float) -> float:
        uva, za = project(K, scene.pose(ta), mp)
        uvb, zb = project(K, scene.pose(tb), mp)
        ok = _in_image(uva, za, cfg, 30.0) | _in_image(uvb, zb, cfg, 30.0)
        ok &= (za > 0.05) & (zb > 0.05)
        return check_motion(uva[ok], uvb[ok], math.inf)  # largest motion; the planner keeps it <= max_px

    frame_times = np.arange(0.0, duration + 1e-9, 1.0 / cfg.frame_rate)
    samples = plan_sample_times(
        0.0, duration, displacement, max_px=cfg.max_px, dt_max=cfg.dt_max, include=frame_times
    )
    gt_times = np.arange(0.0, duration + 1e-9, cfg.gt_step)
    nearest = np.searchsorted(0.5 * (samples[:-1] + samples[1:]), gt_times)
    cam = EventCamera(w, h, cfg.camera, rng)
    n_c = len(scene.corners)
    gt_uv = np.zeros((len(gt_times), n_c, 2))
    gt_vis = np.zeros((len(gt_times), n_c), bool)
    chunks, frames = [], []
    t_render = t_events = 0.0
    fi = 0
    it = range(len(samples))
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"{preset}", unit="sample", leave=False)
    g0 = 0
    occ = scene.client if scene.occlusions else None
    for i in it:
        t = float(samples[i])
        T = scene.pose(t)
        r0 = time.perf_counter()
        r = render(scene.client, T, K, w, h)
        gray = cv2.cvtColor(r.rgb, cv2.COLOR_RGB2GRAY)
        r1 = time.perf_counter()
        chunks.append(cam.feed(t, gray))
        t_events += time.perf_counter() - r1
        t_render += r1 - r0
        if fi < len(frame_times) and abs(t - frame_times[fi]) < 1e-9:
            frames.append((t, gray))
            fi += 1
        g1 = int(np.searchsorted(nearest, i, side="right"))
        for k in range(g0, g1):
            gt_uv[k], gt_vis[k] = visible_points(K, scene.pose(gt_times[k]), scene.corners, cfg, occ)
        g0 = g1
    events = np.concatenate(chunks)
    tracks = _tracks_from_visibility(gt_times, gt_uv, gt_vis)
    max_motion = max(displacement(a, b) for a, b in zip(samples[:-1], samples[1:]))
    if out is not None:
        poses = np.array([_pose_row(t, scene.pose(t)) for t in gt_times])
        calib = Calibration(K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        write_dataset(out, events, frames, calib, poses)
        write_tracks(out / "gt_tracks.txt", tracks)
    info = SequenceInfo(
        preset=preset,
        duration=duration,
        seed=seed,
        out=out,
        n_events=int(events.size),
        events_per_s=events.size / duration,
        n_samples=len(samples),
        n_frames=len(frames),
        n_gt_tracks=int(len(np.unique(tracks[:, 0]))) if len(tracks) else 0,
        max_motion_px=float(max_motion),
        render_time=t_render,
        event_time=t_events,
        total_time=time.perf_counter() - t_start,
    )
    if out is not None:
        meta = {
            "config": asdict(cfg),
            "summary": {k: v for k, v in info._asdict().items() if k != "out"},
        }
        (out / "sequence.json").write_text(json.dumps(meta, indent=2) + "\n")
    return info


__all__ = [
    "PRESETS",
    "Scene",
    "SequenceConfig",
    "SequenceError",
    "SequenceInfo",
    "build_scene",
    "generate_sequence",
    "intrinsics",
    "visible_points",
]
