"""Tracking without intensity frames: frames built from events (known answers), the tracker initialised on them,
and eventbot-track on each recording format (the real DAVIS346 .aedat4, EVT 3.0, HDF5, a ROS 2 bag)."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from synthetic import RECTS

from tracker.cli import main
from tracker.config import ConfigError, InitConfig, build_config, preset
from tracker.errors import TrackerError
from tracker.event_frames import (
    EventBuiltFrame,
    accumulate_image,
    centre_line_points,
    event_frames,
    pixel_events,
    refine_corner_lines,
    time_surface_image,
)
from tracker.events import make_events
from tracker.formats import Recording, write_recording
from tracker.io import Dataset, load_events
from tracker.pipeline import track_dataset

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "events_real"
needs_real = pytest.mark.skipif(
    not (REAL / "expected.json").is_file(), reason="needs ../shared/data/events_real"
)


def test_accumulate_and_time_surface_images_have_known_values():
    ev = make_events([1, 1, 2, 3], [0, 0, 1, 2], [0.0, 0.1, 0.2, 0.3], [1, -1, 1, 1])
    acc = accumulate_image(ev, (4, 3))
    one = round(255 / np.percentile([2, 1, 1], 99))  # counts over the 99th percentile of the active pixels
    assert acc[0, 1] == 255 and acc[1, 2] == acc[2, 3] == one == 129 and acc[2, 0] == 0
    ts = time_surface_image(ev, (4, 3), t=0.3, tau=0.1)
    np.testing.assert_allclose(ts[[0, 1, 2], [1, 2, 3]], np.round(255 * np.exp(-np.array([2.0, 1.0, 0.0]))))
    assert ts[0, 0] == 0


def test_event_frames_are_causal_and_periodic():
    t = np.linspace(0, 1, 10_001)
    ev = make_events(np.zeros_like(t, int), np.zeros_like(t, int), t, np.ones_like(t))
    cfg = InitConfig(source="events", window_events=0, window=0.05, period=0.1)
    fr = event_frames(ev, (2, 2), cfg)
    np.testing.assert_allclose([f.t for f in fr], 0.05 + 0.1 * np.arange(10))
    w = fr[3].window()
    assert w["t"].max() < fr[3].t and w["t"].min() >= fr[3].t - 0.05
    cfg = replace(cfg, window_events=100)
    fr = event_frames(ev, (2, 2), cfg)
    assert fr[0].window().size == 100 and all(f.window().size == 100 for f in fr[1:])


def test_init_config_is_checked():
    with pytest.raises(ConfigError, match="init.source"):
        InitConfig(source="frames")
    with pytest.raises(ConfigError, match="init.window"):
        InitConfig(window=1e-9)
    with pytest.raises(ConfigError, match="init.corners"):
        InitConfig(corners="harris")
    with pytest.raises(ConfigError, match="init.corner_extrapolation"):
        InitConfig(corner_extrapolation=1.5)
    assert build_config(None, None, {"init.source": "events"}).init.source == "events"
    assert InitConfig().corners == "lines" and InitConfig().corner_extrapolation == 0.5
    assert InitConfig().model == "centre_line" and InitConfig().corner_candidates == 2
    with pytest.raises(ConfigError, match="init.corner_candidates"):
        InitConfig(corner_candidates=0)
    with pytest.raises(ConfigError, match="init.model"):
        InitConfig(model="thin")
    assert preset("default").init.source == "aps"  # unchanged default: the paper's APS initialisation


def _moving_corner(v=(60.0, 80.0), v0=(30.3, 20.6), duration=0.02, angle=70.0, rot=20.0):
    """Events of two straight arms from a vertex moving at ``v`` px/s: every 0.25 px of each arm fires its pixel on
    a fine time grid. Returns the events and the vertex as a function of time."""
    arms = [np.array([np.cos(a), np.sin(a)]) for a in np.deg2rad([rot, rot + angle])]
    xs, ys, ts = [], [], []
    for t in np.linspace(0.0, duration, 401):
        for d in arms:
            p = np.asarray(v0) + np.asarray(v) * t + np.arange(0.0, 12.0, 0.25)[:, None] * d
            xs += list(np.round(p[:, 0]).astype(int))
            ys += list(np.round(p[:, 1]).astype(int))
            ts += [t] * len(p)
    return make_events(xs, ys, ts, np.ones(len(ts)), sort=True), lambda t: np.asarray(v0) + np.asarray(v) * t


def test_a_corner_of_events_is_refined_to_where_its_two_arms_cross():
    ev, vertex = _moving_corner()
    pts, counts, times = pixel_events(ev, (64, 48))
    assert counts.sum() == ev.size and np.all((times >= 0) & (times <= 0.02))
    start = vertex(0.01) + [0.8, -0.6]  # a Shi-Tomasi corner off the vertex
    # the lines through the events cross where the vertex was at the events' mean time
    flat = refine_corner_lines(start, pts, counts, times, 0.02, extrapolation=0.0)
    assert np.hypot(*(flat - vertex(0.01))) < 0.15
    # moved on along their normals (half the fitted speed, which the window's ends inflate), at the frame time
    moved = refine_corner_lines(start, pts, counts, times, 0.02, extrapolation=0.5)
    assert np.hypot(*(moved - vertex(0.02))) < 0.15


def test_centre_line_model_points_lie_on_the_edges_at_the_frame_time():
    ev, vertex = _moving_corner()
    arms = [np.array([np.cos(a), np.sin(a)]) for a in np.deg2rad([20.0, 90.0])]

    def off_edges(points, t):  # px from the nearer arm of the corner at time t, 3..9 px along it
        rel = points - vertex(t)
        dist = np.array([np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) for d in arms])
        along = np.array([rel @ d for d in arms])
        k = dist.argmin(axis=0)
        sel = (along[k, np.arange(len(rel))] > 3) & (along[k, np.arange(len(rel))] < 9)
        return dist.min(axis=0)[sel]

    pixels = pixel_events(ev, (64, 48))[0]
    assert off_edges(pixels, 0.02).mean() > 0.6  # the band of fired pixels: jagged and behind the edges
    centre = centre_line_points(ev, (64, 48), 0.02, extrapolation=0.0)
    assert len(centre) == len(pixels) and off_edges(centre, 0.01).mean() < 0.1  # the centre line: mean time
    moved = centre_line_points(ev, (64, 48), 0.02, extrapolation=0.5)
    d = off_edges(moved, 0.02)
    assert len(d) > 20 and d.mean() < 0.2 and d.max() < 0.3
    where = np.zeros((48, 64), bool)
    where[:30, :40] = True
    part = centre_line_points(ev, (64, 48), 0.02, extrapolation=0.5, where=where)
    assert 0 < len(part) < len(moved) and np.all(np.isin(part, moved).all(axis=1))


def test_only_corners_with_two_arms_are_kept_and_sparse_ones_are_left_as_found():
    line = make_events(np.arange(10, 40), np.full(30, 20), np.linspace(0, 0.01, 30), np.ones(30))
    assert refine_corner_lines(np.array([25.0, 20.0]), *pixel_events(line, (64, 48)), 0.01) is None
    few = make_events([10, 11, 12], [10, 10, 11], [0.0, 0.001, 0.002], [1, 1, 1])
    c = np.array([11.2, 10.3])
    np.testing.assert_array_equal(refine_corner_lines(c, *pixel_events(few, (64, 48)), 0.01), c)


def test_line_corners_sit_nearer_the_true_corners_than_shi_tomasi(rects_40_20):
    ev, _, shift = rects_40_20
    t = 0.2
    true = np.array(
        [[x + shift(t)[0], y + shift(t)[1]] for x0, y0, x1, y1 in RECTS for x in (x0, x1) for y in (y0, y1)]
    )
    det = preset("default").detection
    err = {}
    for mode in ("shi_tomasi", "lines"):
        frame = EventBuiltFrame(t, ev, (240, 180), InitConfig(source="events", corners=mode))
        corners = frame.detect(frame.load(), det).corners
        d = np.hypot(*(corners[:, None, :] - true[None]).transpose(2, 0, 1)).min(axis=1)
        assert len(corners) >= 8 and np.all(d < 3)
        err[mode] = d.mean()
    assert err["lines"] < 0.35 and err["lines"] < err["shi_tomasi"] - 0.05


def test_more_shi_tomasi_candidates_stand_in_for_the_corners_without_two_arms(rects_40_20):
    ev, _, _ = rects_40_20
    det = replace(preset("default").detection, max_corners=8)
    found = {}
    for cand in (1, 2):
        frame = EventBuiltFrame(0.2, ev, (240, 180), InitConfig(source="events", corner_candidates=cand))
        found[cand] = len(frame.detect(frame.load(), det).corners)
    assert found[1] < 8 and found[2] == 8  # never more than detection.max_corners


def _frameless(rects):
    ev, frames, shift = rects
    return Dataset(Path("rects"), ev, [], None, (240, 180)), frames, shift


def test_the_tracker_runs_on_events_alone_and_follows_the_motion(rects_40_20):
    ds, _, shift = _frameless(rects_40_20)
    with pytest.raises(TrackerError, match="--init-from events"):
        track_dataset(ds, preset("default"))
    cfg = build_config(None, None, {"init.source": "events"})
    res = track_dataset(ds, cfg)
    assert res.stats["init_source"] == "events" and res.stats["features_total"] >= 4
    # each track moves with the rectangles: (40, 20) px/s
    errs = []
    for i in np.unique(res.tracks[:, 0]):
        tr = res.tracks[res.tracks[:, 0] == i]
        if tr[-1, 1] - tr[0, 1] < 0.1:
            continue
        moved = tr[-1, 2:] - tr[0, 2:]
        true = np.asarray(shift(tr[-1, 1])) - np.asarray(shift(tr[0, 1]))
        errs.append(np.hypot(*(moved - true)))
    assert len(errs) >= 3 and np.median(errs) < 1.0


def _run(args, capsys):
    rc = main([*args, "--quiet"])
    out = capsys.readouterr()
    return rc, (json.loads(out.out.strip().splitlines()[-1]) if rc == 0 else out.err)


@needs_real
def test_eventbot_track_on_the_davis346_aedat4_with_its_frames(tmp_path, capsys):
    rc, s = _run([str(REAL / "davis346_aestream" / "davis.aedat4"), "--out", str(tmp_path / "r")], capsys)
    assert rc == 0 and s["features"] > 10 and s["tracks"] > 10
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert (
        summary["format"] == "aedat4" and summary["events"] == 117667 and summary["sensor_size"] == [346, 260]
    )
    rc, s2 = _run(
        [str(REAL / "davis346_aestream"), "--out", str(tmp_path / "f"), "--filter", "hot-pixels,flicker"],
        capsys,
    )
    filt = json.loads((tmp_path / "f" / "summary.json").read_text())["stats"]["filters"]
    assert rc == 0 and filt["removed"]["flicker"] > 0.5 * 117667 and filt["flicker_hz"] == 100.0


@needs_real
@pytest.mark.parametrize("name", ["rec.raw", "rec.h5", "bag"])
def test_eventbot_track_on_prophesee_events_in_each_format(tmp_path, capsys, name):
    ev, _ = load_events(REAL / "prophesee_imx636_hd_ros_event_camera" / "events.txt", cache=False)
    ev = ev[ev["t"] < 0.4]
    rec = Recording(ev, (1280, 720))
    path = write_recording(tmp_path / name, rec, "rosbag" if name == "bag" else None)
    rc, err = _run([str(path), "--out", str(tmp_path / "no")], capsys)
    assert rc == 2 and "--init-from events" in err
    rc, s = _run([str(path), "--out", str(tmp_path / "r"), "--init-from", "events"], capsys)
    assert rc == 0 and s["features"] > 10 and s["mean_track_length_s"] > 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["events"] == ev.size and summary["sensor_size"] == [1280, 720]


def test_figures_of_a_run_without_intensity_frames(tmp_path, capsys, rects_40_20):
    ev, _, _ = rects_40_20
    path = write_recording(tmp_path / "rects.npz", Recording(ev, (240, 180)))
    rc, s = _run([str(path), "--out", str(tmp_path / "r"), "--init-from", "events", "--plots"], capsys)
    assert rc == 0 and s["tracks"] > 0
    figs = json.loads((tmp_path / "r" / "summary.json").read_text())["figures"]
    assert "fig05_corners.png" in figs and (tmp_path / "r" / "figures" / "fig13_trajectories.png").is_file()
