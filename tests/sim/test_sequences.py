import cv2
import numpy as np
import pytest

from sim.camera import project, render
from sim.events_cli import main as events_main
from sim.sequences import (
    SequenceConfig,
    SequenceError,
    build_scene,
    generate_sequence,
    intrinsics,
    visible_points,
)
from tracker.io import read_dataset
from tracker.tracks import read_tracks, split_tracks

CFG = SequenceConfig()


@pytest.fixture(scope="module")
def shapes_6dof(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq") / "shapes_6dof"
    info = generate_sequence("shapes_6dof", 0.2, seed=3, out=out, progress=False)
    return out, info


def test_generated_sequence_is_a_readable_rpg_dataset(shapes_6dof):
    out, info = shapes_6dof
    ds = read_dataset(out)
    assert ds.sensor_size == (240, 180)
    assert ds.events.size == info.n_events > 1000
    assert ds.events["t"][0] >= 0 and ds.events["t"][-1] <= 0.2
    assert len(ds.frames) == info.n_frames == 5  # 22 Hz over 0.2 s: t = 0, 1/22, ... 4/22
    np.testing.assert_allclose(ds.frame_times, np.arange(5) / 22.0, atol=1e-9)
    assert ds.calib.fx == pytest.approx(CFG.fx)
    assert ds.groundtruth.shape[1] == 8
    np.testing.assert_allclose(np.linalg.norm(ds.groundtruth[:, 4:], axis=1), 1.0, atol=1e-6)
    assert info.max_motion_px <= CFG.max_px
    assert {"p"} <= set(ds.events.dtype.names) and set(np.unique(ds.events["p"])) == {-1, 1}


def test_gt_tracks_are_projections_of_the_scene_corners(shapes_6dof):
    out, info = shapes_6dof
    tracks = read_tracks(out / "gt_tracks.txt")
    assert len(split_tracks(tracks)) == info.n_gt_tracks > 10
    scene = build_scene("shapes_6dof", np.random.default_rng(3), CFG)
    try:
        K = intrinsics(CFG)
        gt = read_dataset(out).groundtruth
        for tid, tr in split_tracks(tracks).items():
            # each track follows one corner: the same corner is nearest at its first and last sample
            uv0, _ = project(K, scene.pose(tr[0, 0]), scene.corners)
            j = int(np.argmin(np.linalg.norm(uv0 - tr[0, 1:], axis=1)))
            for t, x, y in tr[:: max(1, len(tr) // 5)]:
                uv, z = project(K, scene.pose(t), scene.corners[j : j + 1])
                assert np.hypot(*(uv[0] - [x, y])) < 1e-3, tid
                assert z[0] > 0 and 0 <= x <= 239 and 0 <= y <= 179
        # groundtruth.txt holds the same camera poses
        T = scene.pose(gt[7, 0])
        np.testing.assert_allclose(gt[7, 1:4], T[:3, 3], atol=1e-8)
    finally:
        scene.close()


def test_rendered_shapes_sit_where_the_geometry_projects():
    """The dark blobs of the rendered first frame have the centroids of the projected shapes."""
    scene = build_scene("shapes_6dof", np.random.default_rng(5), CFG)
    try:
        K = intrinsics(CFG)
        T = scene.pose(0.0)
        gray = cv2.cvtColor(render(scene.client, T, K, CFG.width, CFG.height).rgb, cv2.COLOR_RGB2GRAY)
        n, labels = cv2.connectedComponents((gray < 120).astype(np.uint8))
        background = float(np.percentile(gray, 90))
        checked = 0
        for poly in scene.polygons:
            uv, _ = project(K, T, poly)
            if uv.min() < 3 or uv[:, 0].max() > CFG.width - 4 or uv[:, 1].max() > CFG.height - 4:
                continue
            x, y = uv[:, 0], uv[:, 1]
            x1, y1 = np.roll(x, -1), np.roll(y, -1)
            cross = x * y1 - x1 * y
            centroid = np.array([((x + x1) * cross).sum(), ((y + y1) * cross).sum()]) / (3 * cross.sum())
            lab = labels[int(round(centroid[1])), int(round(centroid[0]))]
            assert lab != 0
            by, bx = np.nonzero(labels == lab)
            wgt = np.clip(background - gray[by, bx], 0, None)
            blob = np.array([np.sum(bx * wgt), np.sum(by * wgt)]) / wgt.sum()
            assert np.hypot(*(blob - centroid)) < 0.25
            checked += 1
        assert checked >= 3
    finally:
        scene.close()


def test_boxes_hide_the_points_behind_them():
    scene = build_scene("boxes", np.random.default_rng(0), CFG)
    try:
        K = intrinsics(CFG)
        T = scene.pose(0.0)
        cam = T[:3, 3]
        uv, vis = visible_points(K, T, scene.corners, CFG, scene.client)
        assert vis.sum() > 20
        # box centres (inside the boxes) and points 30 cm behind them along the viewing ray are hidden
        c = scene.solid_centres
        assert len(c) >= 3
        ray = (c - cam) / np.linalg.norm(c - cam, axis=1, keepdims=True)
        for pts in (c, c + 0.3 * ray):
            uvp, visp = visible_points(K, T, pts, CFG, scene.client)
            inside = (uvp[:, 0] >= 0) & (uvp[:, 0] <= 239) & (uvp[:, 1] >= 0) & (uvp[:, 1] <= 179)
            assert inside.sum() >= 2 and not visp.any()
        # points half-way from the camera to visible corners are in front of everything
        idx = np.flatnonzero(vis)
        front = cam + 0.5 * (scene.corners[idx] - cam)
        assert visible_points(K, T, front, CFG, scene.client)[1].all()
    finally:
        scene.close()


def test_same_seed_same_events_and_cli(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert events_main(["sequence", "--preset", "shapes_translation", "--duration", "0.05", "--seed", "1",
                        "--out", str(a), "--no-progress"]) == 0  # fmt: skip
    generate_sequence("shapes_translation", 0.05, seed=1, out=b, progress=False)
    assert (a / "events.txt").read_bytes() == (b / "events.txt").read_bytes()
    assert (a / "gt_tracks.txt").read_bytes() == (b / "gt_tracks.txt").read_bytes()


def test_bad_parameters_raise(tmp_path):
    with pytest.raises(SequenceError, match="unknown preset"):
        generate_sequence("nope", 1.0, out=None, progress=False)
    with pytest.raises(SequenceError, match="duration"):
        generate_sequence("shapes_6dof", -1.0, out=None, progress=False)
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SequenceError, match="not a folder"):
        generate_sequence("shapes_6dof", 0.1, out=f, progress=False)
    with pytest.raises(SystemExit):
        events_main(["sequence", "--preset", "nope", "--out", str(tmp_path)])


def test_cli_lists_the_library_presets():
    from sim import events_cli, sequence_presets, sequences

    assert events_cli.PRESETS is sequences.PRESETS is sequence_presets.PRESETS


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def test_events_lie_on_the_projected_shape_outlines(shapes_6dof):
    out, _ = shapes_6dof
    ev = read_dataset(out).events
    scene = build_scene("shapes_6dof", np.random.default_rng(3), CFG)
    try:
        K = intrinsics(CFG)
        for tq in (0.08, 0.18):
            e = ev[(ev["t"] > tq) & (ev["t"] < tq + 0.002)]
            p = np.column_stack([e["x"], e["y"]]).astype(float)
            d = np.full(len(p), np.inf)
            for poly in scene.polygons:
                uv, _ = project(K, scene.pose(tq + 0.001), poly)
                for i in range(len(uv)):
                    d = np.minimum(d, _segment_distance(p, uv[i], uv[(i + 1) % len(uv)]))
            near = d[d < 4]
            assert len(e) > 50
            assert near.size > 0.8 * d.size  # the rest belong to the ellipses (no outline here)
            assert np.median(near) < 0.6
    finally:
        scene.close()
