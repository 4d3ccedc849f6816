"""Figures in the spirit of the paper's Figs. 4-10 and 13 (matplotlib, Agg). Plotting only: no tracking here."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tracker.backends import get_backend
from tracker.binning import event_image
from tracker.config import TrackerConfig
from tracker.detection import detect_features
from tracker.registration import Feature, apply, data_points
from tracker.tracks import split_tracks


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _patch_box(ax, c, half, **kw):
    from matplotlib.patches import Rectangle

    ax.add_patch(
        Rectangle((c[0] - half - 0.5, c[1] - half - 0.5), 2 * half + 1, 2 * half + 1, fill=False, **kw)
    )


def plot_bins(events: np.ndarray, sensor_size, t_start: float, out: Path, sizes=(250, 1000, 4000)) -> Path:
    """Fig. 4: event frames for several bin sizes (the larger the bin, the thicker the edges)."""
    plt = _plt()
    i0 = int(np.searchsorted(events["t"], t_start))
    fig, axes = plt.subplots(1, len(sizes), figsize=(4 * len(sizes), 3.4))
    for ax, n in zip(np.atleast_1d(axes), sizes, strict=True):
        ax.imshow(event_image(events[i0 : i0 + n], sensor_size), cmap="gray")
        ax.set_title(f"{n} events")
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_detection(gray: np.ndarray, cfg: TrackerConfig, out_dir: Path) -> list[Path]:
    """Figs. 5-8: corners, edge map, patches, model points before/after outlier rejection."""
    plt = _plt()
    det = detect_features(gray, cfg.detection, cfg.tracking.border_margin)
    half = cfg.detection.half
    paths = []
    fig, ax = plt.subplots(figsize=(6, 4.6))
    ax.imshow(det.gray, cmap="gray")
    ax.plot(det.all_corners[:, 0], det.all_corners[:, 1], "b+", ms=9, mew=1.5)
    ax.set_title(f"Shi-Tomasi corners ({len(det.all_corners)})")
    ax.axis("off")
    paths.append(out_dir / "fig05_corners.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    axes[0].imshow(det.gray, cmap="gray")
    axes[0].set_title("intensity frame")
    axes[1].imshow(det.edges, cmap="gray")
    axes[1].set_title("Canny edge map")
    for a in axes:
        a.axis("off")
    paths.append(out_dir / "fig06_edges.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    axes[0].imshow(det.edges, cmap="gray")
    for c in det.all_corners:
        _patch_box(axes[0], c, half, color="lime", lw=0.8)
    axes[0].set_title(f"{cfg.detection.patch_size}x{cfg.detection.patch_size} patches, all corners")
    axes[1].imshow(det.edges * 0, cmap="gray", vmin=0, vmax=1)
    for c, m in zip(det.corners, det.models, strict=True):
        _patch_box(axes[1], c, half, color="lime", lw=0.8)
        axes[1].plot(m[:, 0], m[:, 1], ".", color="red", ms=1.5)
    axes[1].set_title(f"model points after outlier rejection ({len(det.corners)} features)")
    for a in axes:
        a.axis("off")
    paths.append(out_dir / "fig07_08_patches_model_points.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return paths


def plot_icp_step(
    gray: np.ndarray, events: np.ndarray, sensor_size, cfg: TrackerConfig, out_dir: Path
) -> list[Path]:
    """Figs. 9-10: data points in the patches of the first event frame, model points before (red) / after (blue) ICP."""
    plt = _plt()
    det = detect_features(gray, cfg.detection, cfg.tracking.border_margin)
    half = cfg.detection.half
    img = event_image(events, sensor_size)
    feats = [Feature(i, c, m) for i, (c, m) in enumerate(zip(det.corners, det.models, strict=True))]
    regs = get_backend(cfg.backend)(img, feats, half, cfg.tracking, cfg.icp)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    axes[0].imshow(img, cmap="gray")
    for f in feats:
        _patch_box(axes[0], f.center, half, color="lime", lw=0.8)
        d = data_points(img, f, half, cfg.tracking.max_model_distance)
        axes[0].plot(d[:, 0], d[:, 1], "s", color="red", ms=1.5)
    axes[0].set_title(f"data points ({events.size} events)")
    axes[1].imshow(img * 0, cmap="gray")
    for f, r in zip(feats, regs, strict=True):
        axes[1].plot(f.model[:, 0], f.model[:, 1], ".", color="red", ms=1.5)
        moved = apply(r.T, f.model)
        axes[1].plot(moved[:, 0], moved[:, 1], ".", color="deepskyblue", ms=1.5)
    axes[1].set_title("model points before (red) and after (blue) ICP")
    for a in axes:
        a.axis("off")
    paths = [out_dir / "fig09_10_data_points_icp.png"]
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")
    plt.close(fig)
    return paths


def plot_trajectories(tracks: np.ndarray, background: np.ndarray | None, out: Path, title: str = "") -> Path:
    """Fig. 13: feature trajectories over an intensity frame."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5.4))
    if background is not None:
        ax.imshow(background, cmap="gray")
    cmap = plt.get_cmap("tab20")
    for k, (_, tr) in enumerate(split_tracks(tracks).items()):
        ax.plot(tr[:, 1], tr[:, 2], "-", color=cmap(k % 20), lw=1)
        ax.plot(tr[-1, 1], tr[-1, 2], "o", color=cmap(k % 20), ms=2.5)
    if background is not None:
        ax.set_xlim(0, background.shape[1] - 1)
        ax.set_ylim(background.shape[0] - 1, 0)
    else:
        ax.invert_yaxis()
    ax.set_title(title or "feature trajectories")
    ax.axis("off")
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out


def plot_feature_count(live: np.ndarray, out: Path) -> Path:
    """Live features after each event frame (reinitialisations show as jumps)."""
    plt = _plt()
    t, counts = live[:, 0], live[:, 1]
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.step(t, counts, where="post")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("live features")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_figures(dataset, result, cfg: TrackerConfig, out_dir: Path) -> list[Path]:
    """All figures of one run into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    first = dataset.frames[0]
    gray = first.load()
    paths = [plot_bins(dataset.events, dataset.sensor_size, first.t, out_dir / "fig04_bins.png")]
    paths += plot_detection(gray, cfg, out_dir)
    i0 = int(np.searchsorted(dataset.events["t"], first.t))
    n = cfg.binning.events_per_bin
    paths += plot_icp_step(gray, dataset.events[i0 : i0 + n], dataset.sensor_size, cfg, out_dir)
    if len(result.tracks):
        paths.append(plot_trajectories(result.tracks, gray, out_dir / "fig13_trajectories.png"))
        paths.append(plot_feature_count(result.live, out_dir / "feature_count.png"))
    return paths
