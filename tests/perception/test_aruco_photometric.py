"""Photometric pose refinement: the blurred-box step model, and poses from blurred, gamma-encoded, unevenly lit views."""

import math

import cv2
import numpy as np
import pytest

from perception.aruco import ArucoConfig, ArucoDetector, generate_marker, rotation_angle_deg
from perception.aruco.photometric import _box_phi, refine_pose_photometric, white_grid
from perception.camera import CameraModel

W, H, SIZE = 640, 480, 0.15


@pytest.mark.parametrize(("c", "a", "sigma"), [(0.3, 0.5, 0.4), (-0.2, 0.25, 1.1), (1.4, 0.5, 0.05)])
def test_box_phi_is_the_mean_of_the_blurred_step_over_the_box(c, a, sigma):
    """B(c) = mean over s in [-a, a] of Phi((c - s) / sigma), against a numerical integral; its derivatives against
    finite differences."""
    s = np.linspace(-a, a, 20001)
    phi = 0.5 * (1 + np.vectorize(math.erf)((c - s) / sigma / math.sqrt(2)))
    want = float(np.trapezoid(phi, s) / (2 * a))
    b, db_dc, db_ds = _box_phi(c, a, sigma)
    assert b == pytest.approx(want, abs=2e-6)

    def exact(c, sigma):  # the closed form with math.erf, differentiated by central differences below
        def F(z):
            return z * 0.5 * (1 + math.erf(z / math.sqrt(2))) + math.exp(-0.5 * z * z) / math.sqrt(
                2 * math.pi
            )

        return sigma * (F((c + a) / sigma) - F((c - a) / sigma)) / (2 * a)

    h = 1e-5
    assert exact(c, sigma) == pytest.approx(want, abs=2e-6)
    # Phi and phi are tabulated (1/256 steps): the derivatives agree with the exact ones to 2e-3
    assert db_dc == pytest.approx((exact(c + h, sigma) - exact(c - h, sigma)) / (2 * h), abs=2e-3)
    assert db_ds == pytest.approx((exact(c, sigma + h) - exact(c, sigma - h)) / (2 * h), abs=2e-3)


def _sim_view(dist, blur, gamma, seed):
    """The simulator's camera square-on to a marker at ``dist`` (line of sight along its normal), the frame blurred
    (Gaussian, px), encoded as I ~ L ** (1 / gamma), lit unevenly (a left-to-right ramp) and noisy (2 grey
    levels)."""
    from sim.camera import look_at
    from sim.sensors import CameraConfig
    from sim.world import World
    from sim.world_spec import MarkerBox, MarkerSpec, WorldSpec

    marker = MarkerSpec("DICT_ARUCO_ORIGINAL", 7, SIZE, face="-x", height=0.3, quiet_zone=0.03)
    spec = WorldSpec(
        name="photometric", marker_boxes=(MarkerBox(0.0, 0.0, markers=(marker,)),), robot_start=(6, 6, 0)
    )
    rng = np.random.default_rng(seed)
    with World(spec, camera=CameraConfig(width=W, height=H)) as world:
        T_wm = world.markers[0].T_world_marker
        off = rng.uniform(-1, 1, 2) * [0.6, 0.45] * dist / 3.0
        eye = T_wm[:3, 3] + dist * T_wm[:3, 2]
        T_wc = look_at(eye, T_wm[:3, 3] + off[0] * T_wm[:3, 0] + off[1] * T_wm[:3, 1])
        rgb, _ = world.camera.render(T_wc)
        K = world.camera.K
    g = rgb[:, :, 1].astype(np.float64) / 255.0
    g = cv2.GaussianBlur(g, (0, 0), blur) if blur > 0 else g
    g = g * np.linspace(0.8, 1.1, W)[None, :]
    g = 255.0 * np.clip(g, 0, 1) ** (1.0 / gamma)
    img = np.clip(np.rint(g + rng.normal(0.0, 2.0, g.shape)), 0, 255).astype(np.uint8)
    return img, CameraModel(K, width=W, height=H), np.linalg.inv(T_wc) @ T_wm


def test_photometric_fit_recovers_blur_and_gamma_and_the_tilt():
    """Blur 0.8 px, gamma-encoded (I ~ W ** (1 / 1.5)), uneven light, noise, 2.5 m square-on: the fit finds the blur
    and the exponent it was given; its tilt errors are under 4 degrees and, on the median, under half the edge
    points' (whose profiles the blur and the encoding bias)."""
    grid = white_grid(generate_marker("DICT_ARUCO_ORIGINAL", 7, 7) < 128)
    errs = {"edges": [], "photometric": []}
    for seed in range(4):
        img, cam, T = _sim_view(2.5, 0.8, 1.5, seed)
        (d,) = ArucoDetector(ArucoConfig(marker_size=SIZE, photometric=False), cam).detect(img)
        errs["edges"].append(rotation_angle_deg(d.T_cam_marker[:3, :3], T[:3, :3]))
        fit = refine_pose_photometric(img, cam, grid, SIZE, d.rvec, d.tvec)
        assert fit is not None and fit.rms < fit.rms_start and fit.pixels >= 200
        assert fit.blur_px == pytest.approx(0.8, abs=0.1)
        assert fit.gamma == pytest.approx(1 / 1.5, abs=0.08)
        assert fit.rms < 3.5  # noise of 2 grey levels plus what the model leaves
        errs["photometric"].append(rotation_angle_deg(cv2.Rodrigues(fit.rvec)[0], T[:3, :3]))
        assert np.linalg.norm(fit.tvec - T[:3, 3]) <= 0.01 * 2.5
    assert max(errs["photometric"]) <= 4.0, errs
    assert np.median(errs["photometric"]) < 0.5 * np.median(errs["edges"]), errs


def test_the_detector_uses_it_for_small_cells_only_and_can_turn_it_off():
    """At 2.5 m (cells ~3.5 px) the default detector's pose is the photometric one; at 0.6 m (cells ~15 px) it is
    the edge points' (photometric_max_cell_px); photometric=False never uses it."""
    img, cam, T = _sim_view(2.5, 0.8, 1.0, 7)
    on = ArucoDetector(ArucoConfig(marker_size=SIZE), cam).detect(img)[0]
    off = ArucoDetector(ArucoConfig(marker_size=SIZE, photometric=False), cam).detect(img)[0]
    assert not np.allclose(on.rvec, off.rvec)
    assert rotation_angle_deg(on.T_cam_marker[:3, :3], T[:3, :3]) <= 4.0
    near, cam, _ = _sim_view(0.6, 0.0, 1.0, 7)
    on = ArucoDetector(ArucoConfig(marker_size=SIZE), cam).detect(near)[0]
    off = ArucoDetector(ArucoConfig(marker_size=SIZE, photometric=False), cam).detect(near)[0]
    np.testing.assert_array_equal(on.rvec, off.rvec)


def test_bits_of_blurred_gamma_encoded_small_markers_are_read():
    """Blur 0.8 px and an encoding of 1/2.2 at 2-3 m (cells of 3-4 px): reading each cell's middle at 10 px per cell
    (the defaults) finds the marker in most views; OpenCV's own bit reading (4 px per cell, 13 % margins) misreads."""
    views = [_sim_view(d, 0.8, 2.2, s) for d in (2.0, 2.5, 3.0) for s in range(4)]

    def found(**kw):
        return sum(
            any(d.id == 7 for d in ArucoDetector(ArucoConfig(marker_size=SIZE, **kw), cam).detect(img))
            for img, cam, _ in views
        )

    assert found() >= 8
    assert found(bit_pixels_per_cell=4, bit_cell_margin=0.13) <= 5


@pytest.mark.parametrize(
    ("key", "value"), [("bit_pixels_per_cell", 0), ("bit_cell_margin", 0.5), ("bit_cell_margin", -0.1)]
)
def test_bit_reading_settings_are_checked(key, value):
    from perception.aruco import ArucoError

    with pytest.raises(ArucoError, match=key):
        ArucoConfig(**{key: value})
