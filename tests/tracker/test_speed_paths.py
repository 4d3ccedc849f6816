"""The faster paths give what the plain ones give: the binner's one-pass frames (numpy and compiled fill) against
:func:`tracker.binning.event_image` of each frame's events, the fused compiled registration + discard against the two
calls it replaces, and the reduction-first event validation against the indexed checks (same errors)."""

from dataclasses import replace

import numpy as np
import pytest

from tracker.backends import _then_discard, load_backend
from tracker.binning import Binner, event_image, fill_frames
from tracker.config import BinningConfig, preset
from tracker.events import EVENT_DTYPE, EventFormatError, all_valid_numpy, validate_events
from tracker.pipeline import ArrayFrame, ListFrameSource, Tracker, track_events

SIZE = (24, 18)


def _events(rng, n=5000):
    ev = np.zeros(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.uniform(0, 1, n))
    ev["t"][100:400] += 0.2  # a gap
    ev["t"][400:] += 0.2
    ev["x"] = rng.integers(0, SIZE[0], n)
    ev["y"] = rng.integers(0, SIZE[1], n)
    ev["p"] = rng.choice([-1, 1], n)
    return ev


def _reference_frames(ev, cfg):
    """The frames as the per-frame binner built them: (events, t_start, t_end) of each complete bin."""
    out = []
    if cfg.mode == "count":
        n = cfg.events_per_bin
        for i in range(ev.size // n):
            e = ev[i * n : (i + 1) * n]
            out.append((e, e["t"][0], e["t"][-1]))
        return out
    start, d, i0 = ev["t"][0], cfg.duration, 0
    while ev["t"][-1] >= start + d:
        if ev["t"][i0] >= start + d:
            start += np.floor((ev["t"][i0] - start) / d) * d
            continue
        i1 = int(np.searchsorted(ev["t"], start + d, side="left"))
        out.append((ev[i0:i1], start, start + d))
        start, i0 = start + d, i1
    return out


@pytest.mark.parametrize("fill", [fill_frames, None], ids=["filled", "on demand"])
@pytest.mark.parametrize(
    "cfg",
    [BinningConfig(events_per_bin=300), BinningConfig(mode="duration", duration=0.013, timestamp="end")],
    ids=["count", "duration"],
)
def test_the_binner_builds_each_frame_as_event_image_of_its_events(fill, cfg):
    rng = np.random.default_rng(3)
    ev = _events(rng)
    binner = Binner(cfg, SIZE, fill)
    frames, i = [], 0
    while i < ev.size:  # chunks of any size, as online
        n = int(rng.integers(1, 900))
        frames += binner.push(ev[i : i + n])
        i += n
    ref = _reference_frames(ev, cfg)
    assert len(frames) == len(ref) > 10
    for k, (f, (e, t0, t1)) in enumerate(zip(frames, ref)):
        np.testing.assert_array_equal(f.image, event_image(e, SIZE))
        np.testing.assert_array_equal(f.events, e)
        assert (f.t_start, f.t_end, f.n_events, f.index) == (t0, t1, e.size, k)
        assert f.t == (0.5 * (t0 + t1) if cfg.timestamp == "mid" else t1)
    frames[0].image[:] = 7  # frames of one push may share one array, but not their pixels
    np.testing.assert_array_equal(frames[1].image, event_image(ref[1][0], SIZE))


@pytest.mark.parametrize("name", ["default", "paper"])
@pytest.mark.parametrize("chunk", [20000, 777])
def test_frames_run_in_one_call_equal_the_fused_and_the_two_calls_per_frame(rects_40_20, name, chunk):
    """The fast backend's three paths, bit for bit: runs of event frames registered from the events in one compiled
    call (tracker.fast.run_frames, the default), the fused registration + discard of each frame's event image, and
    the registration and the discard as two calls."""
    ev, frames, _ = rects_40_20
    cfg = replace(preset(name), backend="fast")

    def run(backend=None, in_runs=True):
        tracker = Tracker(cfg, (240, 180), ListFrameSource([ArrayFrame(t, i) for t, i in frames]))
        if backend is not None:
            tracker.backend = backend
        if not in_runs:
            tracker._run_frames = None
        for i in range(0, ev.size, chunk):
            tracker.step(ev[i : i + chunk])
        tracker.flush()
        return tracker

    runs = run()
    fused = run(in_runs=False)
    b = load_backend("fast")
    two_calls = run(b._replace(register_and_discard=_then_discard(b.register_bank, b.discard_arrays)), False)
    assert len(runs.tracks) > 500
    for other in (fused, two_calls):
        np.testing.assert_array_equal(runs.tracks, other.tracks)
        np.testing.assert_array_equal(runs.live, other.live)
        timeless = {"seconds": 0, "events_per_second": 0}
        assert runs.stats.to_dict() | timeless == other.stats.to_dict() | timeless
    # the paper preset drops features here and reinitialises often: runs stop for each and go on after it
    assert name == "default" or (sum(runs.stats.dropped.values()) > 0 and runs.stats.initialisations > 10)


def test_the_fast_and_reference_registration_paths_give_the_same_tracks_end_to_end(rects_40_20):
    """track_events with the fast backend (compiled fill, fused kernel) and the numpy backend (numpy fill, two calls)
    on the default preset: the same rows, positions to 1e-9 px."""
    ev, frames, _ = rects_40_20
    src = [ArrayFrame(t, i) for t, i in frames]
    a = track_events(ev, ListFrameSource(src), (240, 180), preset("default")).tracks
    b = track_events(ev, ListFrameSource(src), (240, 180), replace(preset("default"), backend="numpy")).tracks
    assert a.shape == b.shape and len(a) > 500
    np.testing.assert_array_equal(a[:, :2], b[:, :2])
    assert np.abs(a[:, 2:] - b[:, 2:]).max() < 1e-9


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda ev: ev["t"].__setitem__(5, np.nan), r"event 5 has a non-finite timestamp"),
        (lambda ev: ev["t"].__setitem__(0, -np.inf), r"event 0 has a non-finite timestamp"),
        (lambda ev: ev["t"].__setitem__(-1, np.inf), r"event 99 has a non-finite timestamp"),
        (lambda ev: ev["t"].__setitem__(7, 0.0), r"timestamps go backwards at event 7"),
        (lambda ev: ev["p"].__setitem__(9, 0), r"event 9 has polarity 0"),
        (lambda ev: ev["p"].__setitem__(9, 2), r"event 9 has polarity 2"),
        (
            lambda ev: ev["x"].__setitem__(11, SIZE[0]),
            r"event 11 at \(x=24, y=\d+\) is outside the 24x18 sensor",
        ),
        (lambda ev: ev["y"].__setitem__(12, SIZE[1]), r"event 12 at \(x=\d+, y=18\) is outside"),
    ],
)
@pytest.mark.parametrize("quick", ["numpy", "compiled"])
def test_event_validation_names_the_first_offending_event(edit, message, quick):
    """The same errors whichever quick test runs first: numpy's reductions, or the fast backend's compiled pass."""
    all_valid = all_valid_numpy if quick == "numpy" else load_backend("fast").events_valid
    ev = _events(np.random.default_rng(4), 100)
    assert all_valid(ev, SIZE) and validate_events(ev, SIZE, all_valid=all_valid) is ev
    edit(ev)
    assert not all_valid(ev, SIZE)
    with pytest.raises(EventFormatError, match=message):
        validate_events(ev, SIZE, all_valid=all_valid)
