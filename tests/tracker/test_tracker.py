from dataclasses import replace

import numpy as np
import pytest

from tracker.binning import Binner, event_image
from tracker.config import BinningConfig, preset
from tracker.detection import detect_features
from tracker.events import make_events
from tracker.pipeline import ArrayFrame, ListFrameSource, Tracker, track_events
from tracker.tracks import split_tracks


def _frames(frames):
    return ListFrameSource([ArrayFrame(t, img) for t, img in frames])


def _errors(tracks, shift):
    errs = []
    for tr in split_tracks(tracks).values():
        d = tr[:, 1:] - tr[0, 1:]
        true = np.array([shift(t) - shift(tr[0, 0]) for t in tr[:, 0]])
        errs.append(d - true)
    return np.concatenate(errs)


def test_event_image_marks_every_event_pixel_regardless_of_polarity():
    ev = make_events([1, 2, 2], [0, 1, 1], [0.0, 0.1, 0.2], [1, 0, 1])
    img = event_image(ev, (4, 3))
    assert img.dtype == np.uint8
    assert img[0, 1] == 255 and img[1, 2] == 255
    assert int((img > 0).sum()) == 2


def test_binner_by_count_and_duration_split_as_configured():
    t = np.linspace(0, 1, 1000, endpoint=False)
    ev = make_events(np.zeros(1000), np.zeros(1000), t, np.ones(1000))
    frames = Binner(BinningConfig(events_per_bin=300), (4, 4)).push(ev)
    assert [f.n_events for f in frames] == [300, 300, 300]
    b = Binner(BinningConfig(mode="duration", duration=0.25), (4, 4))
    got = b.push(ev[:600]) + b.push(ev[600:]) + b.flush()
    assert [f.n_events for f in got] == [250, 250, 250, 250]
    assert got[1].t_start == pytest.approx(0.25)


def test_detection_drops_corners_with_too_few_model_points(rects_40_20):
    _, frames, _ = rects_40_20
    cfg = preset("paper").detection
    det = detect_features(frames[0][1], cfg)
    assert len(det.corners) == 16  # four rectangles, four corners each
    assert all(len(m) >= cfg.min_model_points for m in det.models)
    strict = detect_features(frames[0][1], replace(cfg, min_model_points=1000))
    assert len(strict.corners) == 0 and len(strict.all_corners) == 16
    half = cfg.half
    for c, m in zip(det.corners, det.models, strict=True):
        assert np.all(np.abs(m - np.round(c)) <= half + 1e-9)


@pytest.mark.parametrize("name", ["default", "paper"])
def test_tracks_follow_a_known_translation(rects_40_20, name):
    ev, frames, shift = rects_40_20
    res = track_events(ev, _frames(frames), (240, 180), preset(name))
    assert len(res.tracks) > 100
    err = _errors(res.tracks, shift)
    rms = float(np.sqrt((err**2).sum(axis=1).mean()))
    assert rms < 0.5, f"{name}: rms displacement error {rms:.3f} px"


def test_default_preset_keeps_features_through_the_motion(rects_40_20):
    ev, frames, shift = rects_40_20
    res = track_events(ev, _frames(frames), (240, 180), preset("default"))
    tracks = split_tracks(res.tracks)
    long = [tr for tr in tracks.values() if tr[-1, 0] - tr[0, 0] > 0.3]
    assert len(long) >= 12
    # the displacement over the whole recording matches the true offset
    fin = [np.hypot(*((tr[-1, 1:] - tr[0, 1:]) - (shift(tr[-1, 0]) - shift(tr[0, 0])))) for tr in long]
    assert np.mean(fin) < 0.75


def test_reinitialisation_when_features_fall_below_the_fraction(rects_40_20):
    ev, frames, _ = rects_40_20
    cfg = preset("paper")
    res = track_events(ev, _frames(frames), (240, 180), cfg)
    assert res.stats["reinitialisations"] >= 1
    assert len(res.stats["features_detected"]) == res.stats["initialisations"]


def test_frames_with_too_few_features_are_skipped(rects_40_20):
    ev, frames, _ = rects_40_20
    blank = [(t, np.full_like(img, 200)) for t, img in frames[:3]]
    cfg = preset("paper")
    res = track_events(ev, _frames(blank + frames[3:]), (240, 180), cfg)
    assert res.stats["intensity_frames_skipped"] >= 3
    assert res.tracks[:, 1].min() >= frames[3][0] - 0.01  # within the event frame that reaches it


def test_duration_bins_skip_a_gap_in_the_recording():
    t = np.concatenate(
        [np.linspace(0, 0.1, 100, endpoint=False), np.linspace(50.0, 50.1, 100, endpoint=False)]
    )
    ev = make_events(np.zeros(200), np.zeros(200), t, np.ones(200))
    frames = Binner(BinningConfig(mode="duration", duration=0.01), (4, 4)).push(ev)
    assert len(frames) <= 20  # not one frame per 10 ms of the 50 s gap
    assert all(f.n_events > 0 for f in frames)
    assert sum(f.n_events for f in frames) == 190  # the last, incomplete bin waits for flush


def test_no_track_has_a_row_before_its_detection(rects_40_20):
    ev, frames, _ = rects_40_20
    for name in ("default", "paper"):
        res = track_events(ev, _frames(frames), (240, 180), preset(name))
        rows = res.tracks
        for i in np.unique(rows[:, 0]):
            t = rows[rows[:, 0] == i, 1]  # rows in the order they were written
            assert np.all(np.diff(t) > 0), f"{name}: track {int(i)} goes back in time"


def test_events_outside_the_sensor_or_out_of_order_chunks_are_rejected(rects_40_20):
    from tracker.events import EventFormatError

    ev, frames, _ = rects_40_20
    tracker = Tracker(preset("default"), (200, 150), _frames(frames))
    with pytest.raises(EventFormatError, match="outside the 200x150 sensor"):
        tracker.step(ev[:5000])
    tracker = Tracker(preset("default"), (240, 180), _frames(frames))
    tracker.step(ev[1000:2000])
    with pytest.raises(EventFormatError, match="before the end of the previous one"):
        tracker.step(ev[:1000])


def test_intensity_frames_of_the_wrong_size_are_an_error(rects_40_20):
    ev, frames, _ = rects_40_20
    small = [(t, img[:100, :100]) for t, img in frames]
    with pytest.raises(ValueError, match="is 100x100, expected the sensor's 240x180"):
        track_events(ev, _frames(small), (240, 180), preset("default"))
