"""eventbot-mission --video: an H.264 MP4 of the run, one frame per ``speedup / fps`` s of sim time."""

import math

import cv2
import numpy as np
import pytest

from behaviors.config import MissionConfig, MissionError
from behaviors.mission import run_mission
from behaviors.video import HEIGHT, WIDTH
from behaviors.watch import MapFrame, frontier_cells
from perception.mapping import GridConfig, OccupancyGrid


def _decode(path):
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), path
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode().lower()
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    cap.release()
    return fourcc, frames


def test_the_video_has_a_frame_per_period_of_sim_time_and_shows_the_run_changing(tmp_path):
    cfg = MissionConfig(seed=0, max_sim_time=3.0).with_overrides(
        {
            "camera.size": "160x120",
            "output.video": "run.mp4",
            "output.video_speedup": 2.0,
            "output.video_fps": 10.0,
        }
    )
    summary = run_mission(cfg, tmp_path)
    v = summary["video"]
    assert v["file"] == "run.mp4" and v["codec"] == "h264"
    fourcc, frames = _decode(tmp_path / "run.mp4")
    assert fourcc in ("h264", "avc1")
    assert len(frames) == v["frames"]
    period = 2.0 / 10.0  # s of sim time per frame
    # frames at 0, 0.2, ... up to the last tick, and one more for the state the run ended in
    n = math.floor(summary["sim_time_s"] / period + 1e-6) + 1
    assert n <= len(frames) <= n + 1
    assert all(f.shape == (HEIGHT, WIDTH, 3) for f in frames)
    # the map grows and the robot moves: the first and last frames differ, and most frames differ from the last
    diff = [float(np.abs(a.astype(np.int16) - b).mean()) for a, b in zip(frames[:-1], frames[1:])]
    assert np.abs(frames[0].astype(np.int16) - frames[-1]).mean() > 2.0
    assert sum(d > 0.05 for d in diff) >= len(diff) // 2
    # the camera panel (top right) is the camera's image, not the empty background
    assert frames[-1][:420, 720:].std() > 10


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("output.video", "run.avi", "output.video"),
        ("output.video", "sub/run.mp4", "output.video"),
        ("output.video_speedup", "0", "output.video_speedup"),
        ("output.video_fps", "nan", "output.video_fps"),
        ("output.view_port", "70000", "output.view_port"),
        ("output.rrd", "run.mcap", "output.rrd"),
    ],
)
def test_bad_video_and_view_settings_are_named(key, value, match):
    with pytest.raises(MissionError, match=match):
        MissionConfig().with_overrides({"output.video": "run.mp4", key: value})


def test_map_pixels_put_the_origin_cell_bottom_left_and_frontiers_border_the_unknown():
    grid = OccupancyGrid((-1.0, -2.0), (40, 20), GridConfig(resolution=0.1))  # 40 rows (y), 20 columns (x)
    m = MapFrame(grid, scale=2.0)
    assert np.allclose(m.pixels([-1.0, -2.0]), [[0.0, 80.0]])  # the origin: left, bottom row
    assert np.allclose(m.pixels([1.0, 2.0]), [[40.0, 0.0]])  # the far corner: right, top
    free = np.zeros((5, 5), bool)
    free[:, :3] = True
    unknown = ~free
    assert np.array_equal(np.flatnonzero(frontier_cells(free, unknown).any(axis=0)), [2])
