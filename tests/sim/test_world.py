"""Worlds: YAML loading and its errors, the default world, random worlds, rendered ArUco markers."""

import dataclasses
import math

import cv2
import numpy as np
import pytest
import yaml

from sim import camera as cam
from sim.markers import aruco_dictionary
from sim.sensors import CameraConfig, CameraImage, LidarConfig
from sim.world import World, WorldFileError, load_world_spec, random_world_spec, spec_from_dict, spec_to_dict
from sim.world_random import check_solvable, occupancy
from sim.world_spec import FLOOR_TILE, MarkerBox, MarkerSpec, Wall, WorldSpec

QUIET_LIDAR = LidarConfig(beams=8, rate_hz=0.01)


def detect(rgb, dictionary):
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), params)
    corners, ids, _ = det.detectMarkers(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    return {} if ids is None else {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners)}


# ---------------------------------------------------------------------------------------------------- markers
@pytest.mark.parametrize(
    ("dictionary", "marker_id", "box_yaw_deg", "face", "renderer"),
    [
        ("DICT_ARUCO_ORIGINAL", 13, 180.0, "+x", "tiny"),
        ("DICT_4X4_50", 42, 30.0, "-y", "tiny"),
        ("DICT_4X4_50", 3, -90.0, "+y", "tiny"),
        ("DICT_ARUCO_ORIGINAL", 13, 180.0, "+x", "raster"),
        ("DICT_4X4_50", 42, 30.0, "-y", "raster"),
    ],
)
def test_rendered_marker_is_detected_with_its_id_and_corner_order(
    dictionary, marker_id, box_yaw_deg, face, renderer
):
    m = MarkerSpec(dictionary, marker_id, side=0.18, face=face, height=0.3, quiet_zone=0.03)
    box = MarkerBox(0.0, 0.0, math.radians(box_yaw_deg), (0.4, 0.4, 0.5), markers=(m,))
    spec = WorldSpec("marker", marker_boxes=(box,), robot_start=(-3.0, -3.0, 0.0))
    cfg = CameraConfig(width=320, height=240, renderer=renderer)
    with World(spec, camera=cfg, lidar=QUIET_LIDAR) as world:
        info = world.markers[0]
        assert (info.dictionary, info.id, info.size) == (dictionary, marker_id, 0.18)
        T_wm = info.T_world_marker
        assert np.allclose(T_wm[:3, 1], [0, 0, 1])  # marker y is up
        # view the face from 1.2 m, a little from the side and from above the marker centre
        eye = T_wm[:3, 3] + 1.2 * T_wm[:3, 2] + 0.3 * T_wm[:3, 0] + np.array([0, 0, 0.1])
        T_world_cam = cam.look_at(eye, T_wm[:3, 3])
        K = world.camera.K
        rgb, _ = world.camera.render(T_world_cam)
    found = detect(rgb, dictionary)
    assert list(found) == [marker_id]
    expected, _ = cam.project(K, T_world_cam, info.corners_world())  # TL, TR, BR, BL
    assert np.abs(found[marker_id] - expected).max() < 1.5


def test_marker_on_a_face_that_is_too_small_is_rejected():
    doc = _minimal()
    doc["marker_boxes"] = [
        {"pose": [1, 1], "size": [0.3, 0.3, 0.5], "markers": [{"id": 1, "side": 0.3, "face": "+x"}]}
    ]
    with pytest.raises(WorldFileError, match=r"marker_boxes\[0\]\.markers\[0\]\.side"):
        spec_from_dict(doc, "box.yaml")


# ---------------------------------------------------------------------------------------------------- default
def test_default_world_is_an_apartment_with_one_hidden_marker():
    spec = load_world_spec("default")
    xmin, ymin, xmax, ymax = spec.bounds
    assert 6.0 <= xmax - xmin <= 8.5 and 6.0 <= ymax - ymin <= 8.5
    assert len(spec.rooms) >= 3
    assert check_solvable(spec).ok
    cfg = CameraConfig(width=320, height=240, rate_hz=10.0)
    with World(spec, camera=cfg, lidar=QUIET_LIDAR) as world:
        [m] = world.markers
        assert m.dictionary in ("DICT_ARUCO_ORIGINAL", "DICT_4X4_50")
        assert 0.15 <= m.size <= 0.2 and 0.2 <= m.T_world_marker[2, 3] <= 0.3
        world.robot.cmd_vel(0.0, 1.0)  # look all around from the start: the marker is out of sight
        seen = set()
        for _ in range(7):
            for img in (r for r in world.step(1.0) if isinstance(r, CameraImage)):
                seen |= set(detect(img.rgb, m.dictionary))
        assert world.time == pytest.approx(7.0)
    assert m.id not in seen


def test_marker_of_the_default_world_is_seen_from_its_room():
    spec = load_world_spec("default")
    [box] = spec.marker_boxes
    start = (box.x, box.y - 1.5, math.pi / 2)  # in the study, facing the marker
    spec = dataclasses.replace(spec, robot_start=start)
    cfg = CameraConfig(width=320, height=240, rate_hz=10.0)
    with World(spec, camera=cfg, lidar=QUIET_LIDAR) as world:
        img = next(r for r in world.step(0.1) if isinstance(r, CameraImage))
        m = world.markers[0]
    found = detect(img.rgb, m.dictionary)
    assert list(found) == [m.id]
    expected, _ = cam.project(img.K, img.T_world_cam, m.corners_world())
    assert np.abs(found[m.id] - expected).max() < 1.5


# ---------------------------------------------------------------------------------------------------- files
def _minimal():
    return {
        "name": "t",
        "robot": {"start": [1.0, 1.0], "yaw_deg": 90},
        "walls": [{"from": [0, 0], "to": [4, 0], "doors": [{"at": 2.0, "width": 0.9}]}],
        "obstacles": [{"shape": "cylinder", "pose": [3, 2], "radius": 0.2, "height": 0.5}],
    }


def test_world_file_round_trips(tmp_path):
    path = tmp_path / "w.yaml"
    path.write_text(yaml.safe_dump(_minimal()))
    spec = load_world_spec(path)
    assert spec.robot_start == pytest.approx((1.0, 1.0, math.pi / 2))
    assert spec.walls[0].solid_spans() == [(0.0, 1.55), (2.45, 4.0)]
    assert spec_from_dict(spec_to_dict(spec), "again") == spec
    default = load_world_spec("default")
    assert spec_from_dict(spec_to_dict(default)) == default


def test_start_clear_of_obstacles_walls_and_inside_a_room_is_accepted():
    doc = _minimal()
    doc["robot"] = {
        "start": [3.0, 1.55]
    }  # 0.25 m from the cylinder (radius 0.2 m at 3, 2) > the robot radius 0.178 m
    assert spec_from_dict(doc).robot_start[:2] == (3.0, 1.55)
    doc["robot"] = {"start": [2.0, 0.0]}  # in the doorway
    assert spec_from_dict(doc).robot_start[:2] == (2.0, 0.0)
    doc["robot"] = {"start": [6.0, 1.0]}  # beyond the walls and objects, but in a named room
    doc["rooms"] = [{"name": "porch", "rect": [4.5, 0.0, 7.0, 2.0]}]
    assert spec_from_dict(doc).robot_start[:2] == (6.0, 1.0)


@pytest.mark.parametrize(
    ("edit", "key", "what"),
    [
        (lambda d: d["robot"].pop("start"), "robot.start", "missing"),
        (lambda d: d["walls"][0].update(thickness=-0.1), r"walls\[0\]\.thickness", "positive"),
        (lambda d: d["walls"][0].update(hight=2.0), r"walls\[0\]\.hight", "unknown key"),
        (lambda d: d["walls"][0]["doors"][0].update(at=3.9), r"walls\[0\]\.doors\[0\]\.at", "does not fit"),
        (lambda d: d["obstacles"][0].update(shape="cone"), r"obstacles\[0\]\.shape", "box"),
        (lambda d: d["obstacles"][0].update(pose=[1]), r"obstacles\[0\]\.pose", "2 numbers"),
        (lambda d: d.update(walls={"from": 1}), "walls", "list"),
        (
            lambda d: d.update(
                marker_boxes=[{"pose": [2, 2], "markers": [{"id": 3, "dictionary": "DICT_9X9"}]}]
            ),
            r"marker_boxes\[0\]\.markers\[0\]\.dictionary",
            "unknown ArUco dictionary",
        ),
        (
            lambda d: d.update(marker_boxes=[{"pose": [2, 2], "markers": [{"id": 50}]}]),
            r"marker_boxes\[0\]\.markers\[0\]\.id",
            "outside DICT_4X4_50",
        ),
        (
            lambda d: d.update(bounds=[0, 0, 4, 4], robot={"start": [5.0, 1.0]}),
            r"robot\.start",
            "outside the world bounds",
        ),
        (lambda d: d.update(robot={"start": [50.0, 50.0]}), r"robot\.start", "outside the extent"),
        (lambda d: d.update(robot={"start": [3.1, 2.0]}), r"robot\.start", r"overlaps obstacles\[0\]"),
        (lambda d: d.update(robot={"start": [3.0, 1.65]}), r"robot\.start", r"overlaps obstacles\[0\]"),
        (lambda d: d.update(robot={"start": [1.0, 0.2]}), r"robot\.start", r"overlaps walls\[0\]"),
        (
            lambda d: d.update(
                robot={"start": [2.0, 1.5]}, marker_boxes=[{"pose": [2.2, 1.5], "markers": [{"id": 3}]}]
            ),
            r"robot\.start",
            r"overlaps marker_boxes\[0\]",
        ),
        (lambda d: d.update(bounds=[0, 0, -4, 4]), "bounds", "xmin < xmax"),
    ],
)
def test_malformed_world_file_names_the_file_and_key(tmp_path, edit, key, what):
    doc = _minimal()
    edit(doc)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(WorldFileError, match=rf"bad\.yaml: {key}: .*{what}"):
        load_world_spec(path)


def test_unreadable_world_files(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("walls: [\n")
    with pytest.raises(WorldFileError, match="broken.yaml: not valid YAML"):
        load_world_spec(bad)
    with pytest.raises(WorldFileError, match="no world named 'nowhere'"):
        load_world_spec("nowhere")
    with pytest.raises(WorldFileError, match="top level: expected a mapping"):
        spec_from_dict([1, 2], "list.yaml")


# ---------------------------------------------------------------------------------------------------- random
def test_random_worlds_are_seeded_and_solvable():
    specs = [random_world_spec(seed) for seed in range(40)]
    assert random_world_spec(5) == specs[5]
    assert len({spec_to_dict(s)["walls"].__repr__() for s in specs}) == len(specs)
    for s in specs:
        assert check_solvable(s).ok, s.name
        assert len(s.rooms) >= 3
        assert all(d.width >= 0.8 for w in s.walls for d in w.doors)
        # no later wall ends inside a doorway: the whole opening is free
        solid, (x0, y0) = occupancy(s, 0.0, 0.05)
        for w in s.walls:
            u = (np.asarray(w.end) - w.start) / w.length
            for d in w.doors:
                for along in np.linspace(d.at - d.width / 2 + 0.1, d.at + d.width / 2 - 0.1, 7):
                    x, y = np.asarray(w.start) + u * along
                    assert not solid[int((y - y0) / 0.05), int((x - x0) / 0.05)], (s.name, x, y)
        [box] = s.marker_boxes
        [m] = box.markers
        assert m.dictionary in ("DICT_ARUCO_ORIGINAL", "DICT_4X4_50")
        assert 0.15 <= m.side <= 0.2 and 0.2 <= m.height <= 0.3


def test_solvability_check_finds_a_closed_room():
    spec = random_world_spec(0)
    closed = tuple(dataclasses.replace(w, doors=()) for w in spec.walls)
    report = check_solvable(dataclasses.replace(spec, walls=closed))
    assert not report.ok
    assert any("not reachable" in p or "cannot reach" in p for p in report.problems)


def test_random_world_builds_and_its_lidar_sees_walls():
    spec = random_world_spec(2)
    with World(spec, camera=CameraConfig(width=32, height=24, rate_hz=0.01)) as world:
        scan = next(r for r in world.step(0.2) if hasattr(r, "ranges"))
        assert len(world.markers) == 1
        assert world.bounds == spec.bounds
    assert np.isfinite(scan.ranges).mean() > 0.9  # closed apartment: almost every beam hits a wall


def test_step_keeps_time_without_drift_and_rejects_bad_dt():
    spec = WorldSpec("empty", walls=(Wall((2, -1), (2, 1)),), robot_start=(0, 0, 0))
    with World(spec, camera=CameraConfig(width=16, height=12, rate_hz=0.01), lidar=QUIET_LIDAR) as world:
        for _ in range(30):
            world.step(1 / 30)
        assert world.time == pytest.approx(1.0, abs=1e-12)
        with pytest.raises(ValueError, match="dt"):
            world.step(-0.1)


@pytest.mark.parametrize("name", ["default", "corridor"])
def test_shipped_worlds_load_and_are_solvable(name):
    spec = load_world_spec(name)
    assert spec.name == name
    assert spec.marker_boxes
    assert check_solvable(spec).ok


# ---------------------------------------------------------------------------------------------------- cli
def test_cli_writes_frames_figures_and_summary(tmp_path):
    import json

    from sim.cli import main

    out = tmp_path / "run"
    args = ["--world", "random", "--seed", "4", "--out", str(out), "--duration", "2", "--quiet"]
    assert main([*args, "--camera-size", "160x120", "--camera-rate", "5", "--frames-every", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["world"] == "random-4" and summary["seed"] == 4
    assert summary["sim_time_s"] == pytest.approx(2.0)
    assert summary["readings"]["lidar"] == 21 and summary["readings"]["camera"] == 11
    assert len(summary["frames_written"]) == 2
    for name in ("topdown.png", "lidar.png", "world.yaml", *summary["frames_written"]):
        assert (out / name).stat().st_size > 0
    assert load_world_spec(out / "world.yaml") == random_world_spec(4)  # the run folder reproduces the world


def test_cli_reports_a_bad_world_file(tmp_path, capsys):
    from sim.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: {start: [0, 0]}\nwalls: [{from: [0, 0]}]\n")
    assert main(["--world", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "walls[0].to: required key is missing" in capsys.readouterr().err


def _bodies_without_collision(world) -> int:
    import pybullet as pb

    n = pb.getNumBodies(physicsClientId=world.client)
    return sum(pb.getCollisionShapeData(b, -1, physicsClientId=world.client) == () for b in range(n))


def test_the_floor_tiles_are_pybullet_bodies_only_for_pybullet_pictures():
    """With the rasteriser (the default) the floor's tiles are drawn from the spec and are no pybullet bodies (each
    body costs physics time); TinyRenderer and the GUI need them, and a DAVIS on TinyRenderer adds them, once."""
    from sim.davis import DavisConfig, DavisRig

    spec = random_world_spec(1, "office")
    with World(spec, seed=0) as raster_world:
        base = _bodies_without_collision(raster_world)
        DavisRig(raster_world, DavisConfig(renderer="tiny"))
        tiled = _bodies_without_collision(raster_world)
        raster_world.add_floor_tiles()
        assert _bodies_without_collision(raster_world) == tiled
    with World(spec, seed=0, camera=CameraConfig(renderer="tiny")) as tiny_world:
        assert _bodies_without_collision(tiny_world) == tiled
    x0, y0, x1, y1 = spec.bounds
    nx = math.ceil((math.ceil(x1) - math.floor(x0) + 2) / FLOOR_TILE)
    ny = math.ceil((math.ceil(y1) - math.floor(y0) + 2) / FLOOR_TILE)
    assert tiled - base == nx * ny > 100
