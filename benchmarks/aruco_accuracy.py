"""ArUco pose accuracy in the simulator: a 0.15 m marker seen from 0.5-4 m and 0-60 degrees.

Renders with pybullet's TinyRenderer through ``sim.camera.render`` (640 x 480, 60 degree vertical field of view, the
simulator's camera) a textured quad carrying the marker and its white quiet zone on a grey wall, and runs
``perception.aruco.ArucoDetector`` on each frame. Per distance and viewing angle (between the marker's normal and the
line of sight): detection rate, position error (% of the distance), rotation error (degrees), flips (the chosen IPPE
solution is more than 5 degrees further from the truth than the other one) and detection time per frame. Two modes:
single frames (the detector's memory reset before each frame), and sequences (for each angle the camera backs away
from 0.5 m to 4 m in 10 cm steps at 30 Hz, memory kept). The main sweep renders 3 x 3 samples per pixel and
area-averages them (a sensor integrates light over its pixels); a second sweep at one sample per pixel shows what the
aliased TinyRenderer image alone gives.

    .venv/bin/python benchmarks/aruco_accuracy.py [--out out/aruco_accuracy] [--samples 3] [--supersample 3]

Prints tables, writes ``aruco_accuracy_ss3.png``, ``aruco_accuracy_ss1.png`` and ``results.json`` to ``--out``; the
last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pybullet as pb

from perception.aruco import ArucoConfig, ArucoDetector, generate_marker, marker_bits, rotation_angle_deg
from perception.camera import CameraModel
from sim.camera import intrinsics_from_fov, look_at, projection_matrix, render

DICT, MARKER_ID, SIZE = "DICT_ARUCO_ORIGINAL", 7, 0.15
W, H, VFOV = 640, 480, 60.0
DISTANCES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
ANGLES = (0.0, 15.0, 30.0, 45.0, 60.0)
FLIP_MARGIN_DEG = 5.0
# marker in the world: centre 1 m high, facing -x (its z axis), its x axis along world -y, y axis up
T_WORLD_MARKER = np.array(
    [[0.0, 0.0, -1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]]
)


def build_scene(client: int, tmp: Path) -> None:
    """A grey wall and, 2 mm in front of it, the marker quad (black square + two-module white quiet zone)."""
    bits = marker_bits(DICT) + 2
    ppm = 16  # texture pixels per module
    quiet = 2 * ppm
    n = bits * ppm
    tex = np.full((n + 2 * quiet, n + 2 * quiet), 255, np.uint8)
    tex[quiet : quiet + n, quiet : quiet + n] = generate_marker(DICT, MARKER_ID, n)
    cv2.imwrite(str(tmp / "marker.png"), cv2.cvtColor(tex, cv2.COLOR_GRAY2BGR))
    half = SIZE / 2 * (n + 2 * quiet) / n
    # quad in the marker frame (x right, y up, z out of the face); UV v = 0 at the bottom of the texture
    obj = [
        f"v {-half} {-half} 0",
        f"v {half} {-half} 0",
        f"v {half} {half} 0",
        f"v {-half} {half} 0",
        "vt 0 0",
        "vt 1 0",
        "vt 1 1",
        "vt 0 1",
        "vn 0 0 1",
        "f 1/1/1 2/2/1 3/3/1",
        "f 1/1/1 3/3/1 4/4/1",
    ]
    (tmp / "marker.obj").write_text("\n".join(obj) + "\n")
    vis = pb.createVisualShape(pb.GEOM_MESH, fileName=str(tmp / "marker.obj"), physicsClientId=client)
    R = T_WORLD_MARKER[:3, :3]
    quat = _quat(R)
    body = pb.createMultiBody(0, -1, vis, T_WORLD_MARKER[:3, 3].tolist(), quat, physicsClientId=client)
    texture = pb.loadTexture(str(tmp / "marker.png"), physicsClientId=client)
    pb.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    wall = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=[0.01, 3.0, 3.0], rgbaColor=[0.45, 0.45, 0.45, 1], physicsClientId=client
    )
    pb.createMultiBody(0, -1, wall, [0.012, 0.0, 1.0], physicsClientId=client)


def _quat(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat().tolist()  # x y z w, as pybullet


def camera_pose(dist: float, angle_deg: float, aim: np.ndarray) -> np.ndarray:
    """T_world_cam at ``dist`` from the marker centre, ``angle_deg`` off its normal (horizontally), looking at
    ``aim`` (a point near the centre, so the marker is not always at the image centre)."""
    a = np.radians(angle_deg)
    n, x = T_WORLD_MARKER[:3, 2], T_WORLD_MARKER[:3, 0]
    eye = T_WORLD_MARKER[:3, 3] + dist * (np.cos(a) * n + np.sin(a) * x)
    return look_at(eye, aim)


def measure(det: ArucoDetector, rgb: np.ndarray, T_true: np.ndarray, t: float | None) -> dict:
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    t0 = time.perf_counter()
    dets = det.detect(bgr, t)
    ms = 1e3 * (time.perf_counter() - t0)
    found = [d for d in dets if d.id == MARKER_ID]
    if not found:
        return {"found": False, "ms": ms, "false_ids": len(dets)}
    d = found[0]
    dist = float(np.linalg.norm(T_true[:3, 3]))
    ang = rotation_angle_deg(d.T_cam_marker[:3, :3], T_true[:3, :3])
    alt = min(
        (rotation_angle_deg(a.T_cam_marker[:3, :3], T_true[:3, :3]) for a in d.alternatives), default=ang
    )
    return {
        "found": True,
        "ms": ms,
        "false_ids": len(dets) - 1,
        "pos_pct": 100.0 * float(np.linalg.norm(d.tvec - T_true[:3, 3])) / dist,
        "ang": ang,
        "flip": bool(ang > alt + FLIP_MARGIN_DEG),
        "choice": d.choice,
    }


def render_view(client: int, T_world_cam: np.ndarray, K: np.ndarray, supersample: int) -> np.ndarray:
    """BGR frame from pybullet; with ``supersample`` > 1 rendered at that many times the size through the scaled
    camera and area-averaged down (pixels integrate light as a sensor's do; TinyRenderer alone does not
    anti-alias, which quantises a square-on edge to whole pixels)."""
    f = int(supersample)
    Kf = K.copy()
    Kf[:2, :2] *= f
    Kf[:2, 2] = f * (K[:2, 2] + 0.5) - 0.5
    rgb = render(client, T_world_cam, Kf, W * f, H * f).rgb
    if f > 1:
        rgb = cv2.resize(rgb, (W, H), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb[:, :, ::-1])


def sweep(client: int, det: ArucoDetector, K: np.ndarray, supersample: int, samples: int, seed: int):
    """Single frames over the (distance, angle) grid, then one sequence per angle (0.5 -> 4 m, 0.1 m steps)."""
    rng = np.random.default_rng(seed)
    centre = T_WORLD_MARKER[:3, 3]
    cells: dict[tuple[float, float], list[dict]] = {}
    for dist in DISTANCES:
        for ang in ANGLES:
            rows = []
            for _ in range(samples):
                # aim off the centre: the marker lands anywhere within the middle half of the image
                off = rng.uniform(-1, 1, 2) * np.array([0.25 * W, 0.25 * H]) / K[0, 0] * dist
                aim = centre + off[0] * np.array([0.0, 1.0, 0.0]) + off[1] * np.array([0.0, 0.0, 1.0])
                T_wc = camera_pose(dist, ang, aim)
                det.reset()
                img = render_view(client, T_wc, K, supersample)
                rows.append(measure(det, img, np.linalg.inv(T_wc) @ T_WORLD_MARKER, None))
            cells[(dist, ang)] = rows
    seq: dict[float, list[dict]] = {}
    for ang in ANGLES:
        det.reset()
        rows = []
        for i, dist in enumerate(np.arange(0.5, 4.0001, 0.1)):
            T_wc = camera_pose(float(dist), ang, centre)
            img = render_view(client, T_wc, K, supersample)
            rows.append(
                measure(det, img, np.linalg.inv(T_wc) @ T_WORLD_MARKER, i / 30.0) | {"dist": float(dist)}
            )
        seq[ang] = rows
    return cells, seq


def time_detection(det: ArucoDetector, frames: list[np.ndarray], repeats: int = 25) -> dict:
    """Detection with pose, ms per 640 x 480 frame: per frame the median over ``repeats`` calls (the CPU is shared:
    the median of repeats rejects other processes' bursts), then the median and maximum over frames."""
    per_frame = []
    for img in frames:
        ts = []
        for _ in range(repeats):
            det.reset()
            t0 = time.perf_counter()
            det.detect(img)
            ts.append(1e3 * (time.perf_counter() - t0))
        per_frame.append(float(np.median(ts)))
    return {
        "ms_median": float(np.median(per_frame)),
        "ms_max": float(np.max(per_frame)),
        "frames": len(frames),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/aruco_accuracy")
    ap.add_argument("--samples", type=int, default=3, help="views per (distance, angle) cell")
    ap.add_argument("--supersample", type=int, default=3, help="render supersampling of the main sweep")
    ap.add_argument("--no-aliased", action="store_true", help="skip the second sweep at one sample per pixel")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    K = intrinsics_from_fov(W, H, VFOV)
    camera = CameraModel.from_projection_matrix(projection_matrix(K, W, H), W, H)  # the renderer's own camera
    config = ArucoConfig(dictionary=DICT, marker_size=SIZE)
    det = ArucoDetector(config, camera)
    client = pb.connect(pb.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            build_scene(client, Path(tmp))
        cells, seq = sweep(client, det, K, args.supersample, args.samples, args.seed)
        centre = T_WORLD_MARKER[:3, 3]
        timing_frames = [
            render_view(client, camera_pose(d, a, centre), K, args.supersample)
            for d in (0.5, 1.0, 2.0, 3.0, 4.0)
            for a in (0.0, 45.0)
        ]
        timing = time_detection(det, timing_frames)
        aliased = None if args.no_aliased else sweep(client, det, K, 1, args.samples, args.seed)
    finally:
        pb.disconnect(client)

    summary = summarise(cells, seq)
    summary["supersample"] = args.supersample
    summary["ms_per_frame_median"] = timing["ms_median"]
    summary["ms_per_frame_max"] = timing["ms_max"]
    summary["targets"]["le_10ms_per_frame"] = timing["ms_max"] <= 10.0
    print(f"== rendered at {args.supersample}x{args.supersample} samples per pixel, area-averaged")
    print_table(cells, seq)
    plot(cells, seq, out / f"aruco_accuracy_ss{args.supersample}.png")
    if aliased is not None:
        print("== rendered at 1 sample per pixel (TinyRenderer as is: aliased edges)")
        print_table(*aliased)
        plot(*aliased, out / "aruco_accuracy_ss1.png")
        a = summarise(*aliased)
        summary["aliased"] = {k: v for k, v in a.items() if k != "targets"}
    (out / "results.json").write_text(
        json.dumps({"summary": summary, "config": config.__dict__}, indent=2) + "\n"
    )
    print(json.dumps(summary))
    return 0


def _agg(rows: list[dict], key: str, fn=np.max) -> float:
    vals = [r[key] for r in rows if r["found"]]
    return float(fn(vals)) if vals else float("nan")


def summarise(cells, seq) -> dict:
    allrows = [r for rows in cells.values() for r in rows]
    within = [r for (d, a), rows in cells.items() if d <= 3.0 for r in rows]
    within45 = [r for (d, a), rows in cells.items() if d <= 3.0 and a <= 45.0 for r in rows]
    seqrows = [r for rows in seq.values() for r in rows]
    seq3 = [r for r in seqrows if r["dist"] <= 3.0]
    s = {
        "frames": len(allrows),
        "detection_rate": float(np.mean([r["found"] for r in allrows])),
        "detection_rate_upto_3m": float(np.mean([r["found"] for r in within])),
        "false_ids": int(sum(r["false_ids"] for r in allrows + seqrows)),
        "max_pos_err_pct_upto_3m": _agg(within, "pos_pct"),
        "median_pos_err_pct_upto_3m": _agg(within, "pos_pct", np.median),
        "max_angle_err_deg_upto_3m_45deg": _agg(within45, "ang"),
        "median_angle_err_deg_upto_3m_45deg": _agg(within45, "ang", np.median),
        "max_angle_err_deg_all": _agg(allrows, "ang"),
        "flips_single_frame": int(sum(r.get("flip", False) for r in allrows)),
        "flips_single_frame_upto_3m": int(sum(r.get("flip", False) for r in within)),
        "sequence_frames": len(seqrows),
        "flips_sequence": int(sum(r.get("flip", False) for r in seqrows)),
        "flips_sequence_upto_3m": int(sum(r.get("flip", False) for r in seq3)),
        "max_angle_err_deg_sequence_upto_3m_45deg": _agg(
            [r for a, rows in seq.items() if a <= 45 for r in rows if r["dist"] <= 3.0], "ang"
        ),
        "max_angle_err_deg_upto_3m_15to45deg_without_flips": _agg(
            [
                r
                for (d, a), rows in cells.items()
                if d <= 3.0 and 15.0 <= a <= 45.0
                for r in rows
                if not r.get("flip")
            ],
            "ang",
        ),
    }
    s["targets"] = {
        "pos_err_le_2pct_upto_3m": s["max_pos_err_pct_upto_3m"] <= 2.0,
        "angle_err_le_3deg_upto_45deg_3m": s["max_angle_err_deg_upto_3m_45deg"] <= 3.0,
        "no_flips_sequence": s["flips_sequence"] == 0,
        "no_flips_single_frame": s["flips_single_frame"] == 0,
    }
    return s


def print_table(cells, seq) -> None:
    head = "dist m | " + " | ".join(f"{a:>4.0f} deg: det  pos%   ang  flip" for a in ANGLES)
    print("single frames (max over views)")
    print(head)
    for d in DISTANCES:
        parts = []
        for a in ANGLES:
            rows = cells[(d, a)]
            rate = np.mean([r["found"] for r in rows])
            flips = sum(r.get("flip", False) for r in rows)
            parts.append(f"{rate:9.2f} {_agg(rows, 'pos_pct'):5.2f} {_agg(rows, 'ang'):5.2f} {flips:5d}")
        print(f"{d:6.1f} | " + " | ".join(parts))
    print("sequences 0.5 -> 4 m (max over frames up to 3 m / beyond)")
    for a, rows in seq.items():
        near = [r for r in rows if r["dist"] <= 3.0]
        far = [r for r in rows if r["dist"] > 3.0]
        print(
            f"{a:4.0f} deg: det {np.mean([r['found'] for r in rows]):.2f}  pos% {_agg(near, 'pos_pct'):.2f} / "
            f"{_agg(far, 'pos_pct'):.2f}  ang {_agg(near, 'ang'):.2f} / {_agg(far, 'ang'):.2f}  "
            f"flips {sum(r.get('flip', False) for r in rows)}  "
            f"by previous pose {sum(r.get('choice') == 'previous' for r in rows)}"
        )


def plot(cells, seq, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(18, 4.2))
    for a in ANGLES:
        d = np.array(DISTANCES)
        axes[0].plot(d, [np.mean([r["found"] for r in cells[(x, a)]]) for x in d], "o-", label=f"{a:.0f} deg")
        axes[1].plot(d, [_agg(cells[(x, a)], "pos_pct") for x in d], "o-", label=f"{a:.0f} deg")
        axes[2].plot(d, [_agg(cells[(x, a)], "ang") for x in d], "o-", label=f"{a:.0f} deg")
        rows = [r for r in seq[a] if r["found"]]
        axes[3].plot([r["dist"] for r in rows], [r["ang"] for r in rows], ".-", label=f"{a:.0f} deg")
    axes[1].axhline(2.0, color="k", ls="--", lw=0.8)
    for ax in axes[2:]:
        ax.axhline(3.0, color="k", ls="--", lw=0.8)
        ax.set_yscale("log")
    titles = [
        "detection rate",
        "position error, max (% of distance)",
        "angle error, max (deg)",
        "sequence angle error",
    ]
    for ax, title in zip(axes, titles):
        ax.set_title(title)
        ax.set_xlabel("distance (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(title="view angle")
    fig.suptitle(f"{DICT} {SIZE} m marker, {W}x{H} {VFOV:.0f} deg vFOV, pybullet TinyRenderer")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
