"""A DVS (event camera) model driven by intensity frames from any renderer.

Per pixel the log intensity ``L = log(eps + I)`` (``I`` in [0, 1]; uint8 images are divided by 255) is compared with a
reference level. Between two samples ``(t0, L0)`` and ``(t1, L1)`` the signal is taken as linear in time (the ESIM
model, Rebecq et al., CoRL 2018): every level ``ref + k C+`` (or ``ref - k C-``) crossed in between gives one event whose
timestamp is interpolated linearly, several per pixel and interval if the change is large. The reference moves to
each crossed level, also when the event is dropped by the refractory period (as ESIM's ``event_simulator.cpp`` does).

Pixel-to-pixel threshold mismatch is drawn once per pixel (v2e, Hu et al., CVPRW 2021). Leak events are modelled as
v2e does, as a slow drift of the reference, written here as a ramp ``leak_rate * C+ * t`` added to ``L`` (so they get
interpolated timestamps like any other event); shot noise is a Poisson process of events of random polarity.

Two effects of real sensors are options (off by default): hot pixels (``hot_pixel_fraction`` of the pixels, drawn
once, fire Poisson events of random polarity at ``hot_pixel_rate``) and lamp flicker (the lit pixels, the top
``flicker_fraction`` of the rows, see ``I (1 + a sin(2 pi f t))``, taken as ``log(1 + a sin)`` added to ``L`` and
sampled 32 times per period, so a flickering lamp needs no faster frame rate).

The timestamps only mean something if the scene moves by about a pixel or less between samples:
:func:`plan_sample_times` picks sample times from a known apparent-motion function, and :func:`check_motion` checks
given image-point displacements.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np

from sim.errors import SimError
from tracker.events import EVENT_DTYPE


class EventCameraError(SimError):
    """Bad event-camera parameters or input frames."""


@dataclass(frozen=True)
class EventCameraConfig:
    """DVS parameters. Thresholds are in natural-log intensity units."""

    c_pos: float = 0.2  # C+: v2e --pos_thres default 0.2 (v2ecore/v2e_args.py)
    c_neg: float = 0.2  # C-: v2e --neg_thres default 0.2
    sigma: float = 0.03  # per-pixel threshold std: v2e --sigma_thres default 0.03
    min_threshold: float = (
        0.01  # lower clip of the per-pixel thresholds (v2e clips sampled thresholds at 0.01)
    )
    refractory_period: float = 0.0005  # s: v2e --refractory_period default 0.5 ms (ESIM default: 0)
    shot_noise_rate: float = 0.001  # Hz per pixel, ON+OFF: v2e --shot_noise_rate_hz default 0.001
    leak_rate: float = 0.01  # Hz per pixel (ON events): v2e --leak_rate_hz default 0.01
    log_eps: float = 0.001  # eps of log(eps + I), I in [0, 1]: ESIM log_eps default 0.001
    # real-sensor effects (none by default, as v2e and ESIM): hot pixels fire at a high rate whatever the scene, a
    # random polarity each; a mains-powered lamp modulates the light at twice the mains frequency
    hot_pixel_fraction: float = 0.0  # share of the pixels that are hot (drawn once)
    hot_pixel_rate: float = 500.0  # Hz: Poisson event rate of a hot pixel
    flicker_hz: float = 0.0  # lamp flicker frequency (100 Hz on 50 Hz mains, 120 Hz on 60 Hz); 0: none
    flicker_amplitude: float = 0.3  # the lit pixels see I (1 + a sin(2 pi f t)), added as log(1 + a sin) to L
    flicker_fraction: float = 1.0  # share of the rows, from the top, lit by the lamp (ceiling lamps in view)

    def __post_init__(self) -> None:
        for name in ("c_pos", "c_neg", "min_threshold", "log_eps"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise EventCameraError(f"EventCameraConfig.{name} must be a positive number, got {v!r}")
        for name in (
            "sigma",
            "refractory_period",
            "shot_noise_rate",
            "leak_rate",
            "hot_pixel_rate",
            "flicker_hz",
        ):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise EventCameraError(f"EventCameraConfig.{name} must be >= 0, got {v!r}")
        for name in ("hot_pixel_fraction", "flicker_fraction"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise EventCameraError(f"EventCameraConfig.{name} must be in [0, 1], got {v!r}")
        if not 0 <= self.flicker_amplitude < 1:
            raise EventCameraError(
                f"EventCameraConfig.flicker_amplitude must be in [0, 1), got {self.flicker_amplitude!r}"
            )


# A clean camera (no mismatch, no refractory period, no noise): for tests with known answers.
IDEAL = EventCameraConfig(sigma=0.0, refractory_period=0.0, shot_noise_rate=0.0, leak_rate=0.0)


@numba.njit(cache=True, nogil=True)
def _crossings(a_img, b_img, ref, cp, cn, last_t, t0, t1, refractory, out_x, out_y, out_t, out_p):
    """Emit the threshold crossings of every pixel between samples (t0, a) and (t1, b); returns the count."""
    h, w = a_img.shape
    dt = t1 - t0
    n = 0
    for y in range(h):
        for x in range(w):
            a = a_img[y, x]
            b = b_img[y, x]
            d = b - a
            if abs(d) < 1e-9:
                continue
            r = ref[y, x]
            if d > 0:
                c = cp[y, x]
                pol = 1
            else:
                c = -cn[y, x]
                pol = -1
            while True:
                level = r + c
                if (pol > 0 and level > b) or (pol < 0 and level < b):
                    break
                r = level
                tc = t0 + (level - a) / d * dt
                if tc - last_t[y, x] >= refractory:
                    out_x[n] = x
                    out_y[n] = y
                    out_t[n] = tc
                    out_p[n] = pol
                    n += 1
                    last_t[y, x] = tc
            ref[y, x] = r
    return n


class EventCamera:
    """A width x height DVS; feed it frames in time order with :meth:`feed`."""

    def __init__(
        self,
        width: int,
        height: int,
        config: EventCameraConfig | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        if int(width) <= 0 or int(height) <= 0:
            raise EventCameraError(f"EventCamera: width and height must be positive, got {width}x{height}")
        self.width, self.height = int(width), int(height)
        self.config = config if config is not None else EventCameraConfig()
        if not isinstance(self.config, EventCameraConfig):
            raise EventCameraError(
                f"EventCamera: config must be an EventCameraConfig, got {type(config).__name__}"
            )
        self.rng = rng if rng is not None else np.random.default_rng(0)
        c = self.config
        shape = (self.height, self.width)
        self.c_pos = self._thresholds(c.c_pos, shape)
        self.c_neg = self._thresholds(c.c_neg, shape)
        self._leak_phase = self.rng.uniform(0.0, 1.0, shape) if c.leak_rate > 0 else None
        n_pix = self.width * self.height
        k_hot = int(round(c.hot_pixel_fraction * n_pix))
        #: flat indices (y * width + x) of the hot pixels, and the H x W mask of the pixels lit by a flickering lamp
        self.hot_pixels = (
            np.sort(self.rng.choice(n_pix, k_hot, replace=False)) if k_hot else np.zeros(0, np.int64)
        )
        self.flicker_mask = np.zeros(shape, bool)
        if c.flicker_hz > 0 and c.flicker_amplitude > 0:
            self.flicker_mask[: int(round(c.flicker_fraction * self.height))] = (
                True  # a lamp lights the top rows
            )
        self._ref: np.ndarray | None = None
        self._last_L: np.ndarray | None = None
        self._last_t = -np.inf
        self._last_event_t = np.full(shape, -np.inf)

    def _thresholds(self, mean: float, shape: tuple[int, int]) -> np.ndarray:
        c = self.config
        if c.sigma == 0:
            return np.full(shape, mean)
        return np.maximum(self.rng.normal(mean, c.sigma, shape), c.min_threshold)

    @property
    def time(self) -> float:
        """Time of the last sample fed (-inf before the first)."""
        return self._last_t

    def log_intensity(self, image: np.ndarray, t: float) -> np.ndarray:
        """``log(eps + I)`` of an image (plus the leak ramp at time t)."""
        img = np.asarray(image)
        if img.shape != (self.height, self.width):
            raise EventCameraError(
                f"EventCamera.feed: expected a gray {self.height}x{self.width} (rows x cols) image, got shape {img.shape}"
            )
        if img.dtype == np.uint8:
            intensity = img.astype(np.float64) * (1.0 / 255.0)
        elif np.issubdtype(img.dtype, np.floating):
            intensity = img.astype(np.float64)
            if not np.all(np.isfinite(intensity)) or intensity.min() < 0:
                raise EventCameraError(
                    "EventCamera.feed: a float image must hold finite intensities >= 0 (in [0, 1])"
                )
        else:
            raise EventCameraError(
                f"EventCamera.feed: expected a uint8 or float image, got dtype {img.dtype}"
            )
        L = np.log(self.config.log_eps + intensity)
        if self.config.leak_rate > 0:
            L += self.c_pos * (self.config.leak_rate * t)
        return L + self._flicker(t)

    def _flicker(self, t: float) -> np.ndarray | float:
        """The lamp's term of L at time t: log(1 + a sin(2 pi f t)) on the lit pixels."""
        c = self.config
        if not self.flicker_mask.any():
            return 0.0
        return self.flicker_mask * np.log1p(c.flicker_amplitude * np.sin(2 * np.pi * c.flicker_hz * t))

    def reset(self, t: float, image: np.ndarray) -> None:
        """Set the reference levels to this frame (no events)."""
        L = self.log_intensity(image, t)
        self._ref = L.copy()
        if self._leak_phase is not None:  # random position of each pixel in its leak cycle (v2e)
            self._ref -= self._leak_phase * self.c_pos
        self._last_L = L
        self._last_t = float(t)

    def feed(self, t: float, image: np.ndarray) -> np.ndarray:
        """Add the frame sampled at time ``t``; returns the events since the previous frame, sorted by time.

        The first frame only sets the reference levels and returns no events."""
        t = float(t)
        if not np.isfinite(t):
            raise EventCameraError(f"EventCamera.feed: the time must be finite, got {t}")
        if self._last_L is None:
            self.reset(t, image)
            return np.empty(0, dtype=EVENT_DTYPE)
        if t <= self._last_t:
            raise EventCameraError(
                f"EventCamera.feed: frames out of order: t={t:.9f} s is not after the previous frame at {self._last_t:.9f} s"
            )
        L = self.log_intensity(image, t)
        c = self.config
        xs, ys, ts, ps = self._events_between(self._last_L, L, self._last_t, t)
        if c.shot_noise_rate > 0:
            xs, ys, ts, ps = self._add_shot_noise(xs, ys, ts, ps, self._last_t, t)
        if self.hot_pixels.size:
            xs, ys, ts, ps = self._add_hot_pixels(xs, ys, ts, ps, self._last_t, t)
        order = np.argsort(ts, kind="stable")
        ev = np.empty(ts.size, dtype=EVENT_DTYPE)
        ev["x"], ev["y"], ev["t"], ev["p"] = xs[order], ys[order], ts[order], ps[order]
        self._last_L = L
        self._last_t = t
        return ev

    def _crossings_once(self, a: np.ndarray, b: np.ndarray, t0: float, t1: float):
        cmin = np.minimum(self.c_pos, self.c_neg)
        bound = int(np.sum(np.floor(np.abs(b - a) / cmin) + (np.abs(b - a) >= 1e-9)))
        xs, ys, ps = (np.empty(bound, np.int64) for _ in range(3))
        ts = np.empty(bound, np.float64)
        n = _crossings(
            a, b, self._ref, self.c_pos, self.c_neg, self._last_event_t, t0, t1,
            self.config.refractory_period, xs, ys, ts, ps,
        )  # fmt: skip
        return xs[:n], ys[:n], ts[:n], ps[:n]

    def _events_between(self, a: np.ndarray, b: np.ndarray, t0: float, t1: float):
        """Threshold crossings between the samples; with a flickering lamp, in sub-steps of 1/32 of its period
        (the scene linear in between, the lamp's term exact at each sub-step)."""
        c = self.config
        if not self.flicker_mask.any():
            return self._crossings_once(a, b, t0, t1)
        a_scene, b_scene = a - self._flicker(t0), b - self._flicker(t1)
        k = max(int(np.ceil((t1 - t0) * c.flicker_hz * 32)), 1)
        times = np.linspace(t0, t1, k + 1)
        parts, prev = [], a
        for i in range(k):
            s = times[i + 1]
            nxt = (
                b if i == k - 1 else a_scene + (b_scene - a_scene) * ((s - t0) / (t1 - t0)) + self._flicker(s)
            )
            parts.append(self._crossings_once(prev, nxt, times[i], s))
            prev = nxt
        return (np.concatenate([p[j] for p in parts]) for j in range(4))

    def _add_hot_pixels(self, xs, ys, ts, ps, t0: float, t1: float):
        counts = self.rng.poisson(self.config.hot_pixel_rate * (t1 - t0), self.hot_pixels.size)
        idx = np.repeat(self.hot_pixels, counts)
        k = idx.size
        if k == 0:
            return xs, ys, ts, ps
        nt = self.rng.uniform(t0, t1, k)
        npol = self.rng.choice(np.array([-1, 1]), k)
        return (
            np.concatenate(v) for v in ((xs, idx % self.width), (ys, idx // self.width), (ts, nt), (ps, npol))
        )

    def _add_shot_noise(self, xs, ys, ts, ps, t0: float, t1: float):
        k = int(self.rng.poisson(self.config.shot_noise_rate * self.width * self.height * (t1 - t0)))
        if k == 0:
            return xs, ys, ts, ps
        nx = self.rng.integers(0, self.width, k)
        ny = self.rng.integers(0, self.height, k)
        nt = self.rng.uniform(t0, t1, k)
        npol = self.rng.choice(np.array([-1, 1]), k)
        return (np.concatenate(v) for v in ((xs, nx), (ys, ny), (ts, nt), (ps, npol)))


# --------------------------------------------------------------------------------------- apparent motion per sample


class MotionTooLargeError(EventCameraError):
    """The image moved by more than the allowed number of pixels between two samples."""


def check_motion(uv_a: np.ndarray, uv_b: np.ndarray, max_px: float = 1.0, *, where: str = "samples") -> float:
    """Largest displacement between corresponding image points (N x 2, NaN rows ignored); raises above max_px."""
    d = np.linalg.norm(np.asarray(uv_b, float) - np.asarray(uv_a, float), axis=-1)
    d = d[np.isfinite(d)]
    m = float(d.max()) if d.size else 0.0
    if m > max_px:
        raise MotionTooLargeError(
            f"{where}: the image moved by {m:.3f} px between two samples (at most {max_px} px allowed); sample denser"
        )
    return m


def plan_sample_times(
    t0: float,
    t1: float,
    displacement: Callable[[float, float], float],
    *,
    max_px: float = 1.0,
    dt_min: float = 1e-5,
    dt_max: float = 0.01,
    include: Sequence[float] = (),
) -> np.ndarray:
    """Sample times from t0 to t1 (both included) such that ``displacement(ta, tb) <= max_px`` between neighbours.

    ``displacement(ta, tb)`` returns the largest apparent motion in pixels between two times (from the known camera
    motion and scene depth). Every time of ``include`` inside [t0, t1] is made a sample time. ``dt_min`` bounds the
    step from below (then the motion limit may be exceeded)."""
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise EventCameraError(f"plan_sample_times: need finite t0 < t1, got t0={t0}, t1={t1}")
    if max_px <= 0 or dt_min <= 0 or dt_max < dt_min:
        raise EventCameraError(
            f"plan_sample_times: need max_px > 0 and 0 < dt_min <= dt_max, got {max_px}, {dt_min}, {dt_max}"
        )
    marks = sorted(float(v) for v in include if t0 < v < t1) + [float(t1)]
    times = [float(t0)]
    t, dt, k = float(t0), dt_max, 0
    while t < t1:
        while marks[k] <= t:
            k += 1
        dt = min(dt * 1.5, dt_max)
        step = min(dt, marks[k] - t)
        for _ in range(60):
            m = displacement(t, t + step)
            if m <= max_px or step <= dt_min:
                break
            step = max(dt_min, step * min(0.9 * max_px / m, 0.7))
        if step < marks[k] - t:
            dt = step
        t = marks[k] if marks[k] - t - step < 1e-12 else t + step
        times.append(t)
    return np.asarray(times)


__all__ = [
    "IDEAL",
    "EventCamera",
    "EventCameraConfig",
    "EventCameraError",
    "MotionTooLargeError",
    "check_motion",
    "plan_sample_times",
]
