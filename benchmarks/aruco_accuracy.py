"""ArUco pose accuracy in the simulator: a 0.15 m marker seen from 0.5-4 m and 0-60 degrees.

A ``sim.world.World`` holds one marker box carrying a 0.15 m DICT_ARUCO_ORIGINAL marker (3 cm quiet zone); its camera
(640 x 480, 60 degree vertical field of view, ``Camera.render``; the project's rasteriser by default, whose textures
are area-sampled over each pixel's footprint as a sensor integrates light, or pybullet's TinyRenderer with
``--renderer tiny``, which point-samples the nearest texel) is placed at the marker's height, at each distance and
viewing angle (between the marker's normal and the line of sight), aimed off-centre so the marker lands anywhere in
the middle half of the image. ``perception.aruco.ArucoDetector`` runs on each frame. Per cell: detection rate,
position error (% of the distance), rotation error (degrees), flips (the chosen IPPE solution is more than 5 degrees
further from the truth than the other one). Two modes: single frames (the detector's memory reset before each
frame), and sequences (for each angle the camera backs away from 0.5 m to 4 m in 10 cm steps at 30 Hz, the marker
about (80, 40) px off the image centre, memory kept). Square-on is the hard case: with the line of sight along the
marker's normal a tilt of 3 degrees moves the corners of a 0.15 m marker at 3 m by about 0.015 px.

The main sweep: 3 x 3 samples per pixel and Gaussian read noise of ``--noise`` grey levels (2 by default, seeded)
added to every frame, as a sensor's frames carry; a second sweep at one sample per pixel without noise (the sim
camera's defaults). Detection time per frame (OpenCV on one thread): CPU time of the calling thread and wall-clock
time, per frame the median of 25 calls, on ten frames.

    .venv/bin/python benchmarks/aruco_accuracy.py [--out out/aruco_accuracy] [--samples 3] [--supersample 3]
        [--noise 2] [--blur 0] [--renderer raster|tiny] [--pose-points pattern|corners] [--edge-iterations 2]
        [--no-second]

Prints tables, writes ``aruco_accuracy_main.png``, ``aruco_accuracy_ss1.png`` and ``results.json`` to ``--out``; the
last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np

from perception.aruco import ArucoConfig, ArucoDetector, rotation_angle_deg
from perception.camera import CameraModel
from sim.camera import look_at, projection_matrix
from sim.sensors import CameraConfig
from sim.world import World
from sim.world_spec import MarkerBox, MarkerSpec, WorldSpec

DICT, MARKER_ID, SIZE = "DICT_ARUCO_ORIGINAL", 7, 0.15
W, H, VFOV = 640, 480, 60.0  # the simulator's camera (CameraConfig defaults)
DISTANCES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
ANGLES = (0.0, 15.0, 30.0, 45.0, 60.0)
FLIP_MARGIN_DEG = 5.0
MARKER_HEIGHT = 0.3  # m, about the robot camera's height


def make_world(supersample: int, renderer: str = "raster") -> World:
    box = MarkerBox(
        x=0.0,
        y=0.0,
        size=(0.4, 0.4, 0.5),
        markers=(MarkerSpec(DICT, MARKER_ID, SIZE, face="-x", height=MARKER_HEIGHT, quiet_zone=0.03),),
    )
    spec = WorldSpec(name="aruco-benchmark", marker_boxes=(box,), robot_start=(8.0, 8.0, 0.0))
    return World(
        spec,
        camera=CameraConfig(width=W, height=H, vfov_deg=VFOV, supersample=supersample, renderer=renderer),
    )


def camera_pose(T_world_marker: np.ndarray, dist: float, angle_deg: float, aim: np.ndarray) -> np.ndarray:
    """T_world_cam at ``dist`` from the marker centre, ``angle_deg`` off its normal (horizontally), looking at
    ``aim`` (a point near the centre, so the marker is not always at the image centre)."""
    a = np.radians(angle_deg)
    n, x = T_world_marker[:3, 2], T_world_marker[:3, 0]
    eye = T_world_marker[:3, 3] + dist * (np.cos(a) * n + np.sin(a) * x)
    return look_at(eye, aim)


def measure(det: ArucoDetector, bgr: np.ndarray, T_true: np.ndarray, t: float | None) -> dict:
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
        "ratio": d.ambiguity_ratio,
    }


def sweep(world: World, det: ArucoDetector, samples: int, seed: int, noise: float = 0.0, blur: float = 0.0):
    """Single frames over the (distance, angle) grid, then one sequence per angle (0.5 -> 4 m, 0.1 m steps);
    ``noise``: standard deviation (grey levels) of the Gaussian noise added to each frame, after a Gaussian blur of
    ``blur`` px (optics out of focus)."""
    rng = np.random.default_rng(seed)
    noise_rng = np.random.default_rng(seed + 1)  # the views stay the same whatever the noise
    T_wm = world.markers[0].T_world_marker
    centre, right, up = T_wm[:3, 3], T_wm[:3, 0], T_wm[:3, 1]
    f = world.camera.K[0, 0]

    def frame(T_wc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rgb, _ = world.camera.render(T_wc)
        if blur > 0:
            rgb = cv2.GaussianBlur(rgb.astype(np.float32), (0, 0), blur)
        if noise > 0 or blur > 0:
            grey_noise = noise_rng.normal(0.0, noise, rgb.shape[:2])[:, :, None]
            rgb = np.clip(np.rint(rgb + grey_noise), 0, 255).astype(np.uint8)
        return np.ascontiguousarray(rgb[:, :, ::-1]), np.linalg.inv(T_wc) @ T_wm

    cells: dict[tuple[float, float], list[dict]] = {}
    for dist in DISTANCES:
        for ang in ANGLES:
            rows = []
            for _ in range(samples):
                # aim off the centre: the marker lands anywhere within the middle half of the image
                off = rng.uniform(-1, 1, 2) * np.array([0.25 * W, 0.25 * H]) / f * dist
                T_wc = camera_pose(T_wm, dist, ang, centre + off[0] * right + off[1] * up)
                det.reset()
                rows.append(measure(det, *frame(T_wc), None))
            cells[(dist, ang)] = rows
    seq: dict[float, list[dict]] = {}
    for ang in ANGLES:
        det.reset()
        rows = []
        for i, dist in enumerate(np.arange(0.5, 4.0001, 0.1)):
            # the marker about 80 px and 40 px off the image centre: not the symmetric square-on case
            T_wc = camera_pose(T_wm, float(dist), ang, centre + (80.0 * right + 40.0 * up) / f * dist)
            rows.append(measure(det, *frame(T_wc), i / 30.0) | {"dist": float(dist)})
        seq[ang] = rows
    return cells, seq


def time_detection(det: ArucoDetector, frames: list[np.ndarray], repeats: int = 25) -> dict:
    """Detection with pose per 640 x 480 frame, OpenCV on one thread: wall-clock ms (per frame the median of
    ``repeats`` calls) and CPU ms of the calling thread (unaffected by other processes on a shared machine); the
    median and maximum over frames."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    wall, cpu = [], []
    try:
        for img in frames:
            w, c = [], []
            for _ in range(repeats):
                det.reset()
                t0, c0 = time.perf_counter(), time.thread_time()
                det.detect(img)
                w.append(1e3 * (time.perf_counter() - t0))
                c.append(1e3 * (time.thread_time() - c0))
            wall.append(float(np.median(w)))
            cpu.append(float(np.median(c)))
    finally:
        cv2.setNumThreads(threads)
    return {
        "wall_ms_median": float(np.median(wall)),
        "wall_ms_max": float(np.max(wall)),
        "cpu_ms_median": float(np.median(cpu)),
        "cpu_ms_max": float(np.max(cpu)),
        "frames": len(frames),
    }


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/aruco_accuracy")
    ap.add_argument("--samples", type=int, default=3, help="views per (distance, angle) cell")
    ap.add_argument("--supersample", type=int, default=3, help="camera supersampling of the main sweep")
    ap.add_argument(
        "--noise", type=float, default=2.0, help="grey-level noise std of the main sweep's frames"
    )
    ap.add_argument("--blur", type=float, default=0.0, help="Gaussian blur (px) of the main sweep's frames")
    ap.add_argument(
        "--renderer", choices=("raster", "tiny"), default="raster", help="the sim camera's renderer"
    )
    ap.add_argument(
        "--no-second",
        "--no-aliased",
        dest="no_second",
        action="store_true",
        help="skip the second sweep (one sample per pixel, no noise)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--pose-points",
        choices=("corners", "pattern"),
        default=ArucoConfig.pose_points,
        help="ArucoConfig.pose_points: IPPE on the 4 corners, or refined on the cell edges",
    )
    ap.add_argument(
        "--edge-iterations",
        type=int,
        default=ArucoConfig.edge_iterations,
        help="ArucoConfig.edge_iterations: rounds of the corners' edge-line fit",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    config = ArucoConfig(
        dictionary=DICT, marker_size=SIZE, pose_points=args.pose_points, edge_iterations=args.edge_iterations
    )
    worlds = [make_world(args.supersample, args.renderer)]
    worlds += [] if args.no_second else [make_world(1, args.renderer)]
    try:
        K = worlds[0].camera.K
        camera = CameraModel.from_projection_matrix(projection_matrix(K, W, H), W, H)  # the renderer's camera
        det = ArucoDetector(config, camera)
        cells, seq = sweep(worlds[0], det, args.samples, args.seed, args.noise, args.blur)
        T_wm = worlds[0].markers[0].T_world_marker
        timing_frames = [
            np.ascontiguousarray(worlds[0].camera.render(camera_pose(T_wm, d, a, T_wm[:3, 3]))[0][:, :, ::-1])
            for d in (0.5, 1.0, 2.0, 3.0, 4.0)
            for a in (0.0, 45.0)
        ]
        timing = time_detection(det, timing_frames)
        second = sweep(worlds[1], det, args.samples, args.seed) if len(worlds) > 1 else None
    finally:
        for w in worlds:
            w.close()

    summary = summarise(cells, seq)
    summary["supersample"] = args.supersample
    summary["pose_points"] = args.pose_points
    summary["noise"] = args.noise
    summary["blur"] = args.blur
    summary["renderer"] = args.renderer
    summary["cpu_ms_per_frame_median"] = timing["cpu_ms_median"]
    summary["cpu_ms_per_frame_max"] = timing["cpu_ms_max"]
    summary["wall_ms_per_frame_median"] = timing["wall_ms_median"]
    summary["wall_ms_per_frame_max"] = timing["wall_ms_max"]
    summary["targets"]["le_10ms_per_frame"] = timing["cpu_ms_max"] <= 10.0
    label = f"{args.renderer}, {args.supersample}x{args.supersample} samples per pixel, noise {args.noise:g}"
    label += f", blur {args.blur:g} px" if args.blur > 0 else ""
    print(f"== camera: {label}")
    print_table(cells, seq)
    plot(cells, seq, out / "aruco_accuracy_main.png", label)
    if second is not None:
        print(f"== camera: {args.renderer}, 1 sample per pixel, no noise (the sim camera's defaults)")
        print_table(*second)
        plot(*second, out / "aruco_accuracy_ss1.png", f"{args.renderer}, 1 sample per pixel, no noise")
        summary["one_sample_no_noise"] = {k: v for k, v in summarise(*second).items() if k != "targets"}
    doc = {
        "summary": summary,
        "config": config.__dict__,
        "timing": timing,
        "cells": {f"{d}m_{a}deg": rows for (d, a), rows in cells.items()},
        "sequences": {f"{a}deg": rows for a, rows in seq.items()},
    }
    (out / "results.json").write_text(json.dumps(_finite(doc), indent=1, allow_nan=False) + "\n")
    print(json.dumps(_finite(summary), allow_nan=False))
    return 0


def _agg(rows: list[dict], key: str, fn=np.max) -> float:
    """fn of ``key`` over the rows with a detection; NaN when none (for the printed tables)."""
    vals = [r[key] for r in rows if r["found"]]
    return float(fn(vals)) if vals else float("nan")


def _stat(rows: list[dict], key: str, fn=np.max) -> float | None:
    """As :func:`_agg`, None when no row has a detection (null in the JSON)."""
    v = _agg(rows, key, fn)
    return v if np.isfinite(v) else None


def _le(value: float | None, bound: float) -> bool:
    return value is not None and value <= bound


def _finite(obj):
    """The object with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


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
        "max_pos_err_pct_upto_3m": _stat(within, "pos_pct"),
        "median_pos_err_pct_upto_3m": _stat(within, "pos_pct", np.median),
        "max_angle_err_deg_upto_3m_45deg": _stat(within45, "ang"),
        "median_angle_err_deg_upto_3m_45deg": _stat(within45, "ang", np.median),
        "max_angle_err_deg_all": _stat(allrows, "ang"),
        "max_angle_err_deg_upto_45deg_all_distances": _stat(
            [r for (d, a), rows in cells.items() if a <= 45.0 for r in rows], "ang"
        ),
        "flips_single_frame": int(sum(r.get("flip", False) for r in allrows)),
        "flips_single_frame_upto_3m": int(sum(r.get("flip", False) for r in within)),
        "sequence_frames": len(seqrows),
        "flips_sequence": int(sum(r.get("flip", False) for r in seqrows)),
        "flips_sequence_upto_3m": int(sum(r.get("flip", False) for r in seq3)),
        "max_angle_err_deg_sequence_upto_3m_45deg": _stat(
            [r for a, rows in seq.items() if a <= 45 for r in rows if r["dist"] <= 3.0], "ang"
        ),
        "max_angle_err_deg_upto_3m_15to45deg_without_flips": _stat(
            [
                r
                for (d, a), rows in cells.items()
                if d <= 3.0 and 15.0 <= a <= 45.0
                for r in rows
                if not r.get("flip")
            ],
            "ang",
        ),
        "max_angle_err_deg_by_distance_upto_45deg": {
            f"{d:.1f}": _stat(
                [r for (e, a), rows in cells.items() if e == d and a <= 45.0 for r in rows], "ang"
            )
            for d in DISTANCES
        },
        "max_angle_err_deg_upto_3m_by_angle": {
            f"{a:.0f}": _stat(
                [r for (d, b), rows in cells.items() if d <= 3.0 and b == a for r in rows], "ang"
            )
            for a in ANGLES
        },
    }
    s["targets"] = {
        "pos_err_le_2pct_upto_3m": _le(s["max_pos_err_pct_upto_3m"], 2.0),
        "angle_err_le_3deg_upto_45deg_3m": _le(s["max_angle_err_deg_upto_3m_45deg"], 3.0),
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


def plot(cells, seq, path: Path, label: str) -> None:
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
    fig.suptitle(f"{DICT} {SIZE} m marker, sim camera {W}x{H} {VFOV:.0f} deg vFOV, {label}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
