import cv2
import numpy as np
import pytest

from tracker.gt_estimate import (
    GtEstimateError,
    estimate_gt_tracks_klt,
    estimate_gt_tracks_paper,
    harris_dilated_corners,
    klt_tracks_from,
)
from tracker.tracks import split_tracks

W, H = 240, 180


def scene_texture(seed=0, size=(720, 540)):
    """Separate dark polygons (3 to 6 vertices) on white, antialiased and slightly blurred: a canvas to warp views from."""
    rng = np.random.default_rng(seed)
    img = np.full((size[1], size[0]), 220, np.uint8)
    for cx in range(45, size[0] - 30, 70):
        for cy in range(45, size[1] - 30, 70):
            n = int(rng.integers(3, 7))
            ang = rng.uniform(0, 2 * np.pi) + np.arange(n) * 2 * np.pi / n + rng.uniform(-0.3, 0.3, n)
            r = rng.uniform(15, 24, n)
            poly = np.array([cx, cy]) + np.column_stack([r * np.cos(ang), r * np.sin(ang)])
            cv2.fillPoly(img, [np.round(poly * 16).astype(np.int32)], 25, cv2.LINE_AA, 4)
    return cv2.GaussianBlur(img, (0, 0), 0.8)


def homography(k: int) -> np.ndarray:
    """View k: canvas -> image, a slow rotation, zoom and translation (a few px per frame)."""
    a, s = 0.01 * k, 1.0 + 0.004 * k
    c, si = np.cos(a) * s, np.sin(a) * s
    return np.array([[c, -si, -240 + 3.1 * k], [si, c, -180 + 1.7 * k], [0, 0, 1.0]])


def views(n=12):
    tex = scene_texture()
    Hs = [homography(k) for k in range(n)]
    frames = [
        (k / 22.0, cv2.warpPerspective(tex, Hk, (W, H), flags=cv2.INTER_LINEAR)) for k, Hk in enumerate(Hs)
    ]
    return frames, Hs


def errors_against_warps(tracks, Hs):
    """Distances between each track and its first point moved by the known homographies."""
    errs = []
    for _, tr in split_tracks(tracks).items():
        p0 = tr[0, 1:]
        k0 = int(round(tr[0, 0] * 22))
        canvas = cv2.perspectiveTransform(p0.reshape(1, 1, 2), np.linalg.inv(Hs[k0])).reshape(2)
        for t, x, y in tr[1:]:
            k = int(round(t * 22))
            exp = cv2.perspectiveTransform(canvas.reshape(1, 1, 2), Hs[k]).reshape(2)
            errs.append(np.hypot(*(exp - [x, y])))
    return np.array(errs)


def test_harris_dilated_corners_find_polygon_vertices():
    img = np.full((H, W), 220, np.uint8)
    square = np.array([[60, 50], [140, 50], [140, 120], [60, 120]])
    cv2.fillPoly(img, [square], 20)
    c = harris_dilated_corners(img)
    assert len(c) == 4
    d = np.linalg.norm(c[:, None, :] - square[None, :, :], axis=2).min(axis=1)
    assert d.max() < 2.5  # blob centroids of the dilated response, near the vertices


def test_paper_estimate_follows_known_homographies():
    frames, Hs = views()
    tr = estimate_gt_tracks_paper(frames)
    assert tr.shape[1] == 4 and len(split_tracks(tr)) >= 20
    assert np.unique(tr[:, 1]).size == len(frames)  # tracked through every frame
    e = errors_against_warps(tr, Hs)
    assert e.size > 200
    assert np.median(e) < 0.7 and e.max() < 2.5  # chained homographies of detected corners drift a little


def test_klt_estimate_follows_known_homographies():
    frames, Hs = views()
    tr = estimate_gt_tracks_klt(frames)
    assert len(split_tracks(tr)) >= 20
    e = errors_against_warps(tr, Hs)
    assert e.size > 200
    # frame-to-frame KLT drifts under rotation and zoom, and a few features slip (no outlier rejection)
    assert np.median(e) < 0.6 and np.percentile(e, 75) < 1.0


def test_given_initial_points_are_tracked_with_their_index_as_id():
    frames, Hs = views(4)
    init = np.array([[100.0, 80.0], [10.0, 10.0], [500.0, 10.0]])  # the last is outside the image
    for fn in (estimate_gt_tracks_klt, estimate_gt_tracks_paper):
        tr = fn(frames, initial=init)
        assert set(np.unique(tr[:, 0]).astype(int)) <= {0, 1}
        np.testing.assert_allclose(tr[(tr[:, 0] == 0) & (tr[:, 1] == 0.0), 2:], [[100.0, 80.0]])


def test_bad_frames_raise():
    img = np.zeros((H, W), np.uint8)
    with pytest.raises(GtEstimateError, match="at least one"):
        estimate_gt_tracks_paper([])
    with pytest.raises(GtEstimateError, match="not after"):
        estimate_gt_tracks_klt([(0.1, img), (0.1, img)])
    with pytest.raises(GtEstimateError, match="differs"):
        estimate_gt_tracks_klt([(0.0, img), (0.1, img[:-1])])
    with pytest.raises(GtEstimateError, match="uint8"):
        estimate_gt_tracks_paper([(0.0, img.astype(float))])


def test_klt_is_exact_under_translation():
    tex = scene_texture()
    shift = [np.array([[1, 0, -240 + 3.1 * k], [0, 1, -180 + 1.7 * k], [0, 0, 1.0]]) for k in range(8)]
    frames = [(k / 22.0, cv2.warpPerspective(tex, S, (W, H))) for k, S in enumerate(shift)]
    e = errors_against_warps(estimate_gt_tracks_klt(frames), shift)
    assert np.median(e) < 0.05


def test_klt_from_tracks_starts_at_each_track_and_keeps_its_id():
    """KLT started where given tracks are at the first frame at or after their start (rpg_feature_tracking_analysis's
    protocol): ids kept, the start interpolated along the track, followed with the scene; a track that ends before
    any frame, and one on a blank patch, which KLT loses at once, get no reference."""
    tex = scene_texture()
    shift = [np.array([[1, 0, -240 + 3.1 * k], [0, 1, -180 + 1.7 * k], [0, 0, 1.0]]) for k in range(8)]
    frames = [(k / 22.0, cv2.warpPerspective(tex, S, (W, H))) for k, S in enumerate(shift)]
    v = np.array([3.1, 1.7])  # px a frame: the scene's motion in the image
    img2, t2, t3 = frames[2][1], frames[2][0], frames[3][0]
    corners = cv2.goodFeaturesToTrack(img2, 6, 0.01, 10).reshape(-1, 2).astype(np.float64)
    rows = []
    for i, c in enumerate(corners):  # each starts 0.01 s before frame 2, on its way to the corner
        rows += [[10 + i, t2 - 0.01, *(c - 0.22 * v)], [10 + i, t3, *(c + v)]]
    rows += [[50, 0.001, 100.0, 80.0], [50, 0.002, 100.0, 80.0]]  # ends before frame 1
    flat = next(
        (x, y)
        for y in range(12, H - 12, 3)
        for x in range(12, W - 12, 3)
        if img2[y - 12 : y + 13, x - 12 : x + 13].std() == 0
    )
    rows += [[60, t2, *flat], [60, t3, *flat]]
    got = split_tracks(klt_tracks_from(frames, np.array(rows, dtype=np.float64), fb_max=0.3))
    assert set(got) == {10 + i for i in range(len(corners))}  # not 50 (no frame), not 60 (flat)
    for i, c in enumerate(corners):
        tr = got[10 + i]
        assert tr[0, 0] == t2 and len(tr) == 6  # from frame 2 to the last
        np.testing.assert_allclose(tr[0, 1:], c, atol=1e-9)  # interpolated along the track at frame 2's time
        np.testing.assert_allclose(tr[1:, 1:] - tr[:-1, 1:], np.tile(v, (5, 1)), atol=0.05)
