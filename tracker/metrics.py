"""Feature-tracking metrics against ground-truth tracks, as the public event-tracking benchmarks define them.

Definitions follow uzh-rpg/deep_ev_tracker (``scripts/benchmark.py``, ``utils/track_utils.py``) and
uzh-rpg/rpg_feature_tracking_analysis:

- the estimated track is interpolated linearly at the ground-truth timestamps (gt samples from its first timestamp
  on); the tracking error is the pixel distance at those times;
- a track *ends* at its first error above the threshold (the last sample before it counts), or where the estimate
  itself ends;
- feature age = end time - start time; the relative age divides it by the ground-truth track's remaining duration
  (from the estimate's start to the end of the gt track), capped at 1 (``mode="gt"``, the default, which counts a
  track the estimator dropped early as lost); with ``mode="sync"`` the gt track is first cropped to the estimate's
  time span, as deep_ev_tracker's ``benchmark.py`` does (``asynchronous=False``), so the relative age is the share of
  the estimate's own life spent within the threshold;
- per threshold in 1..31 px: ``inliers`` = fraction of tracks with a non-zero age, ``age`` = mean relative age of
  those; ``age_mu`` / ``inliers_mu`` = means over the thresholds, ``expected_age`` = mean over the thresholds of
  inliers x age;
- ``te_5`` = mean over tracks (alive at 5 px) of the mean error until the track ends; ``age_5`` = their mean relative
  age at 5 px.

Association (our choice, since estimated tracks start at detected corners and not at the gt ones): each estimated
track is matched to the gt track nearest to it at the estimate's first timestamp, within ``radius`` px, one-to-one
among the estimated tracks that start at the same time (a re-detection later may match the same gt track again).
Unmatched estimated tracks (features without ground truth) are counted but not scored.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tracker.errors import TrackerError
from tracker.tracks import split_tracks

DEFAULT_THRESHOLDS = tuple(range(1, 32))  # px, deep_ev_tracker scripts/benchmark.py: np.arange(1, 32)


class MetricsError(TrackerError):
    """Bad tracks or parameters for the evaluation."""


@dataclass
class TrackScore:
    """One matched estimated track: its errors at the gt times and where it ends for each threshold."""

    est_id: int
    gt_id: int
    start_offset: float  # px between the estimate's first point and the gt track at that time
    t_start: float
    gt_end: float
    est_end: float
    times: np.ndarray  # gt timestamps used (t >= t_start, within the estimate's span)
    errors: np.ndarray  # px at those times
    end_times: np.ndarray  # per threshold: the time the track ends (t_start if it fails at once)
    track_errors: np.ndarray  # per threshold: mean error until the end (nan if it fails at once)

    def age(self, k: int) -> float:
        return float(self.end_times[k] - self.t_start)

    def rel_age(self, k: int, mode: str = "gt") -> float:
        end = self.gt_end if mode == "gt" else min(self.gt_end, self.est_end)
        if end <= self.t_start:
            return 0.0
        return min(1.0, self.age(k) / (end - self.t_start))


@dataclass
class EvalResult:
    thresholds: np.ndarray
    scores: list[TrackScore]
    n_estimated: int
    n_gt: int
    n_unmatched: int
    radius: float
    mode: str = "gt"
    inliers: np.ndarray = field(init=False)  # per threshold
    age: np.ndarray = field(init=False)  # per threshold: mean relative age of the inliers
    age_abs: np.ndarray = field(init=False)  # per threshold: mean absolute age (s) of the inliers

    def __post_init__(self) -> None:
        n_t = len(self.thresholds)
        self.inliers = np.zeros(n_t)
        self.age = np.zeros(n_t)
        self.age_abs = np.zeros(n_t)
        if not self.scores:
            return
        rel = np.array([[s.rel_age(k, self.mode) for k in range(n_t)] for s in self.scores])
        ab = np.array([[s.age(k) for k in range(n_t)] for s in self.scores])
        alive = rel > 0
        self.inliers = alive.mean(axis=0)
        with np.errstate(invalid="ignore"):
            self.age = np.where(
                alive.any(0), np.nansum(np.where(alive, rel, 0), 0) / alive.sum(0).clip(1), 0.0
            )
            self.age_abs = np.where(
                alive.any(0), np.nansum(np.where(alive, ab, 0), 0) / alive.sum(0).clip(1), 0.0
            )

    def _k(self, threshold: float) -> int:
        k = np.flatnonzero(np.isclose(self.thresholds, threshold))
        if not k.size:
            raise MetricsError(
                f"threshold {threshold} px was not evaluated (have {self.thresholds.tolist()})"
            )
        return int(k[0])

    def te(self, threshold: float = 5) -> float:
        """Mean tracking error (px) of the tracks alive at this threshold."""
        k = self._k(threshold)
        v = np.array([s.track_errors[k] for s in self.scores if s.rel_age(k, self.mode) > 0])
        return float(v.mean()) if v.size else float("nan")

    def summary(self) -> dict:
        k5 = self._k(5) if np.any(np.isclose(self.thresholds, 5)) else None
        out = {
            "n_estimated": self.n_estimated,
            "n_matched": len(self.scores),
            "n_unmatched": self.n_unmatched,
            "n_gt": self.n_gt,
            "radius_px": self.radius,
            "mode": self.mode,
            "inliers": float(self.inliers.mean()) if len(self.thresholds) else float("nan"),
            "age_mu": float(self.age.mean()),
            "expected_age": float(np.mean(self.inliers * self.age)),
        }
        if k5 is not None:
            out |= {
                "te_5": self.te(5),
                "age_5": float(self.age[k5]),
                "age_5_abs_s": float(self.age_abs[k5]),
                "inliers_5": float(self.inliers[k5]),
            }
        return out

    def rows(self) -> list[dict]:
        k5 = self._k(5) if np.any(np.isclose(self.thresholds, 5)) else 0
        return [
            {
                "est_id": s.est_id,
                "gt_id": s.gt_id,
                "t_start": s.t_start,
                "gt_end": s.gt_end,
                "start_offset_px": s.start_offset,
                "end_5": float(s.end_times[k5]),
                "age_5_s": s.age(k5),
                "rel_age_5": s.rel_age(k5, self.mode),
                "te_5": None if np.isnan(s.track_errors[k5]) else float(s.track_errors[k5]),
                "max_error_px": float(s.errors.max()) if s.errors.size else None,
            }
            for s in self.scores
        ]

    def to_dict(self) -> dict:
        return {
            **self.summary(),
            "thresholds": self.thresholds.tolist(),
            "inliers_per_threshold": self.inliers.tolist(),
            "age_per_threshold": self.age.tolist(),
            "age_abs_per_threshold": self.age_abs.tolist(),
            "tracks": self.rows(),
        }

    def to_json(self, path: str | os.PathLike | None = None) -> str:
        text = json.dumps(_finite(self.to_dict()), indent=2) + "\n"
        if path is not None:
            Path(path).write_text(text)
        return text


def _finite(obj):
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


def _check_tracks(tr, name: str) -> np.ndarray:
    a = np.asarray(tr, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 4:
        raise MetricsError(f"{name}: expected an N x 4 array (id, t, x, y), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MetricsError(f"{name}: tracks hold non-finite values")
    return a


def _interp_at(track: np.ndarray, t: float) -> np.ndarray | None:
    """Position of a (t, x, y) track at time t, or None outside its span."""
    if t < track[0, 0] - 1e-9 or t > track[-1, 0] + 1e-9:
        return None
    return np.array([np.interp(t, track[:, 0], track[:, 1]), np.interp(t, track[:, 0], track[:, 2])])


def associate(
    est: dict[int, np.ndarray], gt: dict[int, np.ndarray], radius: float
) -> tuple[dict[int, tuple[int, float]], int]:
    """{est id: (gt id, start offset px)} by nearest gt at the estimate's start (one-to-one per start time)."""
    groups: dict[float, list[int]] = {}
    for eid, tr in est.items():
        groups.setdefault(round(float(tr[0, 0]), 6), []).append(eid)
    match: dict[int, tuple[int, float]] = {}
    for eids in groups.values():
        cand = []
        for gid, g in gt.items():
            for eid in eids:
                t0 = float(est[eid][0, 0])  # its own start, not the rounded group key
                if g[-1, 0] <= t0:  # gt must go on after the start
                    continue
                p = _interp_at(g, t0)
                if p is None:
                    continue
                d = float(np.hypot(*(est[eid][0, 1:] - p)))
                if d <= radius:
                    cand.append((d, eid, gid))
        used_e, used_g = set(), set()
        for d, eid, gid in sorted(cand):
            if eid in used_e or gid in used_g:
                continue
            used_e.add(eid)
            used_g.add(gid)
            match[eid] = (gid, d)
    return match, len(est) - len(match)


def _score(
    eid: int, gid: int, offset: float, e: np.ndarray, g: np.ndarray, thr: np.ndarray
) -> TrackScore | None:
    t0, t_end_est = float(e[0, 0]), float(e[-1, 0])
    g_end = float(g[-1, 0])
    if g_end - t0 <= 0:
        return None
    sel = (g[:, 0] >= t0 - 1e-9) & (g[:, 0] <= t_end_est + 1e-9)
    times = g[sel, 0]
    if len(e) > 1:
        ex = np.interp(times, e[:, 0], e[:, 1])
        ey = np.interp(times, e[:, 0], e[:, 2])
    else:
        ex = np.full(times.shape, e[0, 1])
        ey = np.full(times.shape, e[0, 2])
    err = np.hypot(ex - g[sel, 1], ey - g[sel, 2])
    end_times = np.full(len(thr), t0)
    track_err = np.full(len(thr), np.nan)
    if times.size:
        bad = err[None, :] > thr[:, None]
        first = np.where(bad.any(1), bad.argmax(1), len(err))  # index of the first failure (len: none)
        for k, f in enumerate(first):
            if f > 0:
                end_times[k] = times[f - 1]
                track_err[k] = float(err[:f].mean())
    return TrackScore(eid, gid, offset, t0, g_end, t_end_est, times, err, end_times, track_err)


def crop_to_border(tracks: np.ndarray, sensor_size: tuple[int, int], border: float) -> np.ndarray:
    """Tracks with the samples closer than ``border`` px to the image edge removed; each remaining run of a track
    becomes a track of its own (new ids)."""
    w, h = sensor_size
    tr = np.asarray(tracks, dtype=np.float64)
    rows, nid = [], 0
    for _, t in split_tracks(tr[:, :4]).items():
        x, y = t[:, 1], t[:, 2]
        ok = (x >= border) & (x <= w - 1 - border) & (y >= border) & (y <= h - 1 - border)
        d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            if b - a >= 2:
                rows.append(np.column_stack([np.full(b - a, nid), t[a:b]]))
                nid += 1
    return np.concatenate(rows) if rows else np.zeros((0, 4))


def evaluate_tracks(
    est_tracks: np.ndarray,
    gt_tracks: np.ndarray,
    thresholds=DEFAULT_THRESHOLDS,
    *,
    radius: float = 4.0,
    mode: str = "gt",
    border: float = 0.0,
    sensor_size: tuple[int, int] | None = None,
) -> EvalResult:
    """Score estimated tracks (N x 4: id, t, x, y) against ground-truth tracks (same layout).

    ``mode``: "gt" (relative age against the gt track's remaining duration) or "sync" (against the estimate's own
    span within the gt track, deep_ev_tracker's synchronous benchmark). ``border`` > 0 (with ``sensor_size`` =
    (width, height)) ends the gt tracks where they come within that many pixels of the image edge (a patch tracker
    cannot follow a feature there); 0, the public benchmarks' choice, keeps them up to the edge."""
    if mode not in ("gt", "sync"):
        raise MetricsError(f"mode must be 'gt' or 'sync', got {mode!r}")
    if border < 0 or (border > 0 and sensor_size is None):
        raise MetricsError(
            f"border must be >= 0 px and needs the sensor size, got {border} and {sensor_size}"
        )
    est_a = _check_tracks(est_tracks, "estimated tracks")
    gt_a = _check_tracks(gt_tracks, "ground-truth tracks")
    thr = np.asarray(list(thresholds), dtype=np.float64)
    if thr.size == 0 or np.any(thr <= 0):
        raise MetricsError(f"thresholds must be positive pixel values, got {thr.tolist()}")
    if not radius > 0:
        raise MetricsError(f"the association radius must be positive, got {radius}")
    if len(gt_a) == 0:
        raise MetricsError("ground-truth tracks: there are none")
    est = split_tracks(est_a) if len(est_a) else {}
    if border > 0:
        gt_a = crop_to_border(gt_a, sensor_size, border)
        if len(gt_a) == 0:
            raise MetricsError(f"ground-truth tracks: none is more than {border} px inside the image")
    gt = split_tracks(gt_a)
    match, n_unmatched = associate(est, gt, radius)
    scores = []
    for eid in sorted(match):
        gid, off = match[eid]
        s = _score(eid, gid, off, est[eid], gt[gid], thr)
        if s is not None:
            scores.append(s)
    return EvalResult(thr, scores, len(est), len(gt), n_unmatched, float(radius), mode)


# --------------------------------------------------------------------------------------------------------- plots


def plot_errors(
    result: EvalResult, path: str | os.PathLike, *, max_tracks: int = 60, threshold: float = 5
) -> Path:
    """Tracking error over time, one line per matched track, with the threshold; written as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for s in result.scores[:max_tracks]:
        ax.plot(s.times, s.errors, lw=0.8, alpha=0.7)
    ax.axhline(threshold, color="k", ls="--", lw=1, label=f"{threshold:g} px")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tracking error [px]")
    ax.set_ylim(0, max(2 * threshold, 1))
    ax.set_title(f"{min(len(result.scores), max_tracks)} of {len(result.scores)} matched tracks")
    ax.legend(loc="upper right")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_age_vs_threshold(result: EvalResult, path: str | os.PathLike) -> Path:
    """Relative feature age and inlier ratio against the error threshold; written as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(result.thresholds, result.age, "o-", ms=3, label="relative age (inliers)")
    ax.plot(result.thresholds, result.inliers, "s-", ms=3, label="inlier ratio")
    ax.plot(result.thresholds, result.age * result.inliers, "^-", ms=3, label="expected age")
    ax.set_xlabel("error threshold [px]")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


__all__ = [
    "DEFAULT_THRESHOLDS",
    "EvalResult",
    "MetricsError",
    "TrackScore",
    "associate",
    "crop_to_border",
    "evaluate_tracks",
    "plot_age_vs_threshold",
    "plot_errors",
]
