"""The random world families: seeded, solvable, with their defining features, distractors and a named target."""

import math

import numpy as np
import pytest

from sim.errors import SimError
from sim.world import FAMILIES, World, random_world_spec, spec_from_dict, spec_to_dict, world_spec_from_source
from sim.world_random import check_solvable, occupancy
from sim.world_spec import WorldFileError, marker_pose
from sim.worlds_random import family_of
from sim.worlds_random.common import GRID_BITS
from sim.worlds_random.hall import PILLAR_HEIGHT
from sim.worlds_random.maze import OPENING

SEEDS = range(6)
NEW = [f for f in FAMILIES if f != "apartment"]


def _markers(spec):
    return [(m.dictionary, m.id) for b in spec.marker_boxes for m in b.markers]


@pytest.mark.parametrize("family", NEW)
def test_each_family_is_seeded_solvable_and_names_its_target(family):
    specs = [random_world_spec(seed, family) for seed in SEEDS]
    assert random_world_spec(3, family) == specs[3]
    assert len({repr(spec_to_dict(s)["walls"]) for s in specs}) == len(specs)
    n_distractors = []
    for s in specs:
        report = check_solvable(s, max_cutoff=0.25)
        assert report.ok, (s.name, report.problems)
        markers = _markers(s)
        assert s.target is not None and markers.count(tuple(s.target)) == 1
        assert len(set(markers)) == len(markers)
        distractors = [m for m in markers if m != tuple(s.target)]
        n_distractors.append(len(distractors))
        for d, i in distractors:  # another id, or a dictionary of another bit grid
            assert (d == s.target[0] and i != s.target[1]) or GRID_BITS[d] != GRID_BITS[s.target[0]]
        assert spec_from_dict(spec_to_dict(s)) == s  # saved and loaded again, the target kept
    assert max(n_distractors) <= 3 and max(n_distractors) >= 1


def test_families_have_distractors_facing_the_early_path_and_the_target_not_always_first():
    facing, not_first = 0, 0
    for family in NEW:
        for seed in SEEDS:
            s = random_world_spec(seed, family)
            not_first += _markers(s)[0] != tuple(s.target)
            start = np.array(s.robot_start[:2])
            for b in s.marker_boxes:
                m = b.markers[0]
                if (m.dictionary, m.id) == tuple(s.target):
                    continue
                T = marker_pose(b, m)
                to_start = start - T[:2, 3]
                if np.dot(T[:2, 2], to_start) > math.cos(math.radians(55)) * np.linalg.norm(to_start):
                    facing += 1
    assert facing >= 4 and not_first >= 3


@pytest.mark.parametrize("seed", SEEDS)
def test_office_has_a_long_corridor_and_many_doors(seed):
    s = random_world_spec(seed, "office")
    [corridor] = [r for r in s.rooms if r.name == "corridor"]
    x0, y0, x1, y1 = corridor.rect
    assert x1 - x0 >= 12.0 and 1.6 <= y1 - y0 <= 2.2
    doors = [d for w in s.walls for d in w.doors]
    assert len(doors) >= 6 and all(0.9 <= d.width <= 1.0 for d in doors)
    assert len([r for r in s.rooms if r.name.startswith("office")]) >= 6
    x, y = s.robot_start[:2]
    assert y0 < y < y1 and min(x - x0, x1 - x) < 1.5  # at one end of the corridor


@pytest.mark.parametrize("seed", SEEDS)
def test_maze_has_parallel_corridors_narrow_openings_and_dead_ends(seed):
    s = random_world_spec(seed, "maze")
    corridors = sorted(s.rooms, key=lambda r: r.rect[1])
    assert len(corridors) >= 4
    for r in corridors:  # free width between wall faces
        assert 1.0 - 1e-6 <= r.rect[3] - r.rect[1] - 0.1 <= 1.3 + 1e-6
    inner = [w for w in s.walls if w.doors]
    assert len(inner) == len(corridors) - 1
    assert all(d.width == OPENING for w in inner for d in w.doors)
    # the openings are free of solid and exactly 0.8 m: solid at 0.45 m either side of the opening's centre
    solid, (ox, oy) = occupancy(s, 0.0, 0.02)
    for w in inner:
        row = int((w.start[1] - oy) / 0.02)
        for d in w.doors:
            cell = lambda x, row=row: solid[row, int((x - ox) / 0.02)]  # noqa: E731
            assert not cell(d.at) and not cell(d.at - 0.35) and not cell(d.at + 0.35)
            assert cell(d.at - 0.45) and cell(d.at + 0.45)
    # dead ends: stretches of corridor beyond its last opening, at least 1.5 m long
    L = corridors[0].rect[2]
    dead = 0
    for r in corridors:
        ats = [d.at for w in inner if w.start[1] in (r.rect[1], r.rect[3]) for d in w.doors]
        dead += (min(ats) - OPENING / 2 >= 1.5) + (L - max(ats) - OPENING / 2 >= 1.5)
    assert dead >= len(corridors) - 1


@pytest.mark.parametrize("seed", SEEDS)
def test_hall_is_large_with_pillars_and_few_walls(seed):
    s = random_world_spec(seed, "hall")
    xmin, ymin, xmax, ymax = s.rooms[0].rect
    assert 12.0 <= xmax - xmin <= 15.0 and 12.0 <= ymax - ymin <= 15.0
    pillars = [o for o in s.obstacles if o.size[2] >= PILLAR_HEIGHT]
    assert 4 <= len(pillars) <= 16
    assert len(s.walls) <= 6  # the four outer walls and at most two screens
    # few walls in lidar range: from the start, most directions see no outer wall within 8 m
    x, y = s.robot_start[:2]
    a = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    with np.errstate(divide="ignore"):
        tx = np.where(np.cos(a) > 0, (xmax - x) / np.cos(a), (xmin - x) / np.cos(a))
        ty = np.where(np.sin(a) > 0, (ymax - y) / np.sin(a), (ymin - y) / np.sin(a))
    assert (np.minimum(np.abs(tx), np.abs(ty)) <= 8.0).mean() < 0.85


def test_world_sources_name_the_families():
    assert family_of("random") == "apartment" and family_of("random:hall") == "hall"
    assert family_of("default") is None and family_of("my.yaml") is None
    assert world_spec_from_source("random", 4) == random_world_spec(4)  # random stays the apartments
    assert world_spec_from_source("random:maze", 2) == random_world_spec(2, "maze")
    with pytest.raises(SimError, match="unknown random world family 'castle'.*apartment, office, maze, hall"):
        world_spec_from_source("random:castle", 0)


def test_a_world_file_names_its_target_and_the_world_reports_it():
    spec = random_world_spec(1, "office")
    d = spec_to_dict(spec)
    d["target"] = {"dictionary": "DICT_4X4_50", "id": 99}
    with pytest.raises(
        WorldFileError, match="target.id: the target DICT_4X4_50 id 99 must be on exactly one"
    ):
        spec_from_dict(d, "o.yaml")
    with World(spec) as world:
        assert (world.target.dictionary, world.target.id) == tuple(spec.target)
        assert len(world.markers) == len(spec.marker_boxes)


def test_solvability_names_a_target_on_no_marker_and_a_region_cut_off():
    import dataclasses

    s = random_world_spec(0, "maze")
    report = check_solvable(dataclasses.replace(s, target=("DICT_6X6_50", 7)))
    assert not report.ok and any("target DICT_6X6_50 id 7 is on 0 markers" in p for p in report.problems)
    # close one opening in the middle of the maze: the corridors beyond are cut off
    walls = list(s.walls)
    k = next(i for i, w in enumerate(walls) if w.doors)
    walls[k] = dataclasses.replace(walls[k], doors=())
    report = check_solvable(dataclasses.replace(s, walls=tuple(walls)), max_cutoff=0.25)
    assert not report.ok
    assert any("not reachable" in p or "cut off" in p or "cannot reach" in p for p in report.problems)


def test_the_batch_takes_the_families():
    from behaviors.batch.plans import world_sources

    assert world_sources("apartment,office,maze,hall", None) == [
        "random",
        "random:office",
        "random:maze",
        "random:hall",
    ]


def test_the_commands_take_the_families(tmp_path):
    from behaviors.cli import mission_config, parse_args
    from sim.cli import main as sim_main
    from sim.world import load_world_spec

    assert mission_config(parse_args(["--world", "random:office"])).world.source == "random:office"
    out = tmp_path / "maze"
    args = ["--world", "random:maze", "--seed", "2", "--duration", "0.5", "--camera-size", "32x24"]
    assert sim_main([*args, "--out", str(out), "--quiet"]) == 0
    assert load_world_spec(out / "world.yaml") == random_world_spec(2, "maze")  # with its target
    assert sim_main(["--world", "random:castle", "--out", str(tmp_path / "c"), "--quiet"]) == 2
