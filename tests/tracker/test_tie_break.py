"""The tie-break of model points on the pixel lattice (tracker.registration.tie_break), and what it is for: the
paper preset's two backends (open3d, fast) giving the same tracks row for row."""

from dataclasses import replace

import numpy as np
import pytest

from tracker import fast
from tracker.config import preset
from tracker.pipeline import ArrayFrame, ListFrameSource, track_events
from tracker.registration import (
    SINGULAR_DET,
    TIE_BREAK_PX,
    FeatureBank,
    register_bank_per_feature,
    register_open3d,
    tie_break,
)


def _lattice_patch(rng, n=40):
    """n distinct integer pixels of a 19 x 19 patch around (50, 60), shuffled."""
    xy = np.stack(np.meshgrid(np.arange(41, 60), np.arange(51, 70)), -1).reshape(-1, 2).astype(float)
    return xy[rng.permutation(len(xy))[:n]]


def test_lattice_points_get_a_small_fixed_offset_of_their_pixel_and_others_none():
    rng = np.random.default_rng(0)
    p = _lattice_patch(rng)
    q = tie_break(p)
    off = q - p
    assert np.all(np.abs(off) <= TIE_BREAK_PX) and np.all(np.abs(off).max(axis=1) > 0.01 * TIE_BREAK_PX)
    # the offset is the pixel's, wherever the point comes in the model and whatever model it is in
    perm = rng.permutation(len(p))
    np.testing.assert_array_equal(tie_break(p[perm]), q[perm])
    np.testing.assert_array_equal(tie_break(p[:5]), q[:5])
    assert len({tuple(o) for o in off}) == len(p)  # no two pixels share one
    sub = p + rng.uniform(0.1, 0.9, p.shape)  # sub-pixel points are left as they are
    np.testing.assert_array_equal(tie_break(sub), sub)
    np.testing.assert_array_equal(tie_break(np.zeros((0, 2))), np.zeros((0, 2)))


def test_no_event_pixel_is_as_far_from_two_offset_model_points():
    """Every pixel of the patch and around it against every pair of lattice model points at the same distance: the
    offset distances differ by far more than rounding (1e-13 px), so every nearest-neighbour search picks the same."""
    rng = np.random.default_rng(1)
    m = _lattice_patch(rng, 80)
    mo = tie_break(m)
    px = np.stack(np.meshgrid(np.arange(38, 63), np.arange(48, 73)), -1).reshape(-1, 2).astype(float)
    d0 = ((px[:, None, :] - m[None]) ** 2).sum(-1)  # exact integers
    d1 = ((px[:, None, :] - mo[None]) ** 2).sum(-1)
    near = d0 < 9.0
    ties = 0
    for i in range(len(px)):
        idx = np.flatnonzero(near[i])
        same = d0[i, idx][:, None] == d0[i, idx][None, :]
        a, b = np.nonzero(np.triu(same, 1))
        ties += len(a)
        if len(a):
            assert np.abs(d1[i, idx[a]] - d1[i, idx[b]]).min() > 1e-9
    assert ties > 500  # integer model points tie all the time


def test_matches_on_one_row_no_longer_have_a_singular_cross_covariance():
    """Model points on one pixel row (a horizontal Canny edge) matched by a two-pixel band of events: without the
    offsets the cross-covariance is exactly singular (open3d then returns a rotation or a reflection by rounding);
    with them its determinant is clear of rounding, and its sign decides the same in both backends."""
    q = np.column_stack([np.arange(40, 52), np.full(12, 60.0)])
    x = q + np.array([0.0, 1.0])  # the data points, one row below
    x[::2, 1] += 1.0
    for model, singular in ((q, True), (tie_break(q), False)):
        m = (model - model.mean(0)).T @ (x - x.mean(0))
        rel = abs(np.linalg.det(m)) / (m**2).sum()
        assert (rel < 1e-15) if singular else (rel > 10 * SINGULAR_DET)


def _bank(models, centers):
    bank = FeatureBank()
    bank.add(np.arange(len(models)), np.asarray(centers, float), models)
    return bank


def test_the_backends_agree_on_features_full_of_ties():
    """Lattice models and an event frame whose pixels are equidistant from many model pairs: open3d and fast
    register every feature alike (the same success, transforms to 1e-9)."""
    rng = np.random.default_rng(2)
    image = np.zeros((180, 240), np.uint8)
    models, centers = [], []
    for k, (cx, cy) in enumerate([(40, 40), (100, 50), (160, 60), (60, 120), (130, 130), (190, 120)]):
        arm = np.arange(-7, 8)
        if k % 2:
            m = np.concatenate(
                [
                    np.column_stack([cx + arm, np.full(15, cy)]),
                    np.column_stack([np.full(14, cx), cy + arm[1:]]),
                ]
            )
        else:
            m = np.column_stack([cx + arm, np.full(15, cy)])  # a straight edge: singular without the offsets
        models.append(m.astype(float))
        centers.append((cx, cy))
        shift = rng.integers(-1, 2, 2)
        pts = (m + shift).astype(int)
        image[pts[:, 1], pts[:, 0]] = 255
        image[pts[::3, 1] + 1, pts[::3, 0]] = 255
    cfg = preset("paper")
    args = (image, _bank(models, centers), cfg.detection.half, cfg.tracking, cfg.icp)
    a = register_bank_per_feature(*args, register_open3d)
    b = fast.register_fast_bank(*args)
    np.testing.assert_array_equal(a.ok, b.ok)
    np.testing.assert_array_equal(a.n_data, b.n_data)
    assert a.ok.sum() >= 3
    assert np.abs(a.T - b.T).max() < 1e-9


@pytest.fixture(scope="module")
def shapes_6dof_short(tmp_path_factory):
    """0.6 s of the simulated shapes_6dof (seed 3): 6-DOF motion, 125k events."""
    from sim.sequences import generate_sequence
    from tracker.io import read_dataset

    root = tmp_path_factory.mktemp("s6") / "shapes_6dof"
    generate_sequence("shapes_6dof", 0.6, 3, root, progress=False)
    ds = read_dataset(root)
    return ds.events, [(f.t, f.load()) for f in ds.frames], ds.sensor_size


def test_the_paper_preset_gives_the_same_tracks_on_both_backends(shapes_6dof_short):
    """Row for row: the same ids at the same times, positions to 1e-9 px (before the tie-break, a 1 px difference on
    this sequence, and different rows on longer ones)."""
    ev, frames, size = shapes_6dof_short
    runs = [
        track_events(
            ev,
            ListFrameSource([ArrayFrame(t, i) for t, i in frames]),
            size,
            replace(preset("paper"), backend=b),
        )
        for b in ("open3d", "fast")
    ]
    a, b = (r.tracks for r in runs)
    assert len(a) > 2000 and a.shape == b.shape
    np.testing.assert_array_equal(a[:, :2], b[:, :2])
    assert np.abs(a[:, 2:] - b[:, 2:]).max() < 1e-9
    assert runs[0].stats["dropped"] == runs[1].stats["dropped"]


LATTICE_MODEL = [(20.0, 20.0), (20.0, 26.0), (26.0, 20.0), (14.0, 14.0)]
SUBPIXEL_MODEL = [(18.5, 18.5), (22.5, 22.5), (20.7, 20.4), (26.0, 18.0)]


@pytest.mark.parametrize(
    "model, pixels, extra",
    [
        # (20, 19) and (20, 21) -> model point 0, (21, 26) -> 1: two model points
        (LATTICE_MODEL, [(20, 19), (20, 21), (21, 26)], (25, 20)),
        # three model points, but a parallelogram of pixels whose middle two share one
        (SUBPIXEL_MODEL, [(19, 19), (21, 20), (20, 21), (22, 22)], (25, 18)),
    ],
)
def test_a_singular_start_fails_a_rigid_registration_in_every_backend(model, pixels, extra):
    """Data points whose first cross-covariance is singular (the cases open3d answered with a rotation or a
    reflection by rounding): a failed rigid registration in open3d, numpy and fast; a translation still registers;
    one more data point on another model point and the start is regular."""
    from tracker.config import IcpConfig, TrackingConfig
    from tracker.registration import register_numpy, singular_start

    model = np.array(model)
    tr, rigid = TrackingConfig(), IcpConfig()
    for px, singular in ((pixels, True), (pixels + [extra], False)):
        data = np.array(px, float)
        img = np.zeros((40, 40), np.uint8)
        img[data[:, 1].astype(int), data[:, 0].astype(int)] = 255
        assert singular_start(data, tie_break(model), 3.0) == singular
        args = (img, _bank([model], [(20.0, 20.0)]), 9, tr)
        for reg in (register_open3d, register_numpy):
            r = register_bank_per_feature(*args, rigid, reg)
            assert r.n_data[0] == len(data) and r.ok[0] != singular
        r = fast.register_fast_bank(*args, rigid)
        assert r.n_data[0] == len(data) and r.ok[0] != singular
        assert fast.register_fast_bank(*args, IcpConfig(transform="translation")).ok[0]
