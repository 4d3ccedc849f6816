"""A* on the inflated grid and the path follower."""

import numpy as np
import pytest

from behaviors.planning import (
    ControllerConfig,
    PathFollower,
    PlannerConfig,
    astar,
    cost_grid,
    navigable_mask,
    obstacle_ahead,
    plan_path,
)
from perception.mapping import OccupancyGrid


def known_room_with_wall(gap=True):
    """4 m x 3 m known-free room; a wall at x = 2 with (optionally) a 0.8 m gap at y in [2.0, 2.8]."""
    g = OccupancyGrid((0.0, 0.0), (60, 80))  # 0.05 m cells
    g.logodds[:] = -2.0
    g.logodds[0, :] = g.logodds[-1, :] = g.logodds[:, 0] = g.logodds[:, -1] = 3.0
    col = g.world_to_cell([[2.0, 0.0]])[0][1]
    g.logodds[:, col] = 3.0
    if gap:
        r0, r1 = g.world_to_cell([[0, 2.0], [0, 2.8]])[:, 0]
        g.logodds[r0:r1, col] = -2.0
    return g


def test_astar_straight_line_on_uniform_cost():
    cells, cost = astar(np.ones((20, 20)), (0, 0), (0, 10))
    assert len(cells) == 11 and cost == pytest.approx(10.0)
    cells, cost = astar(np.ones((20, 20)), (0, 0), (10, 10))
    assert cost == pytest.approx(10 * np.sqrt(2))


def test_astar_unreachable_returns_empty():
    c = np.ones((10, 10))
    c[:, 5] = np.inf
    cells, cost = astar(c, (0, 0), (0, 9))
    assert len(cells) == 0 and np.isinf(cost)
    with pytest.raises(ValueError, match="outside"):
        astar(c, (0, 0), (20, 0))


def test_plan_goes_through_the_gap_and_keeps_clear_of_walls():
    g = known_room_with_wall()
    p = plan_path(g, (1.0, 0.5), (3.0, 0.5))
    assert p is not None
    crossing = p.points[np.argmin(np.abs(p.points[:, 0] - 2.0))]
    assert 2.0 + 0.15 < crossing[1] < 2.8 - 0.15
    d = g.obstacle_distance()
    rc = g.world_to_cell(p.points[1:-1])
    assert d[rc[:, 0], rc[:, 1]].min() > PlannerConfig().robot_radius
    assert p.length > 4.0  # the detour up to the gap and back
    np.testing.assert_allclose(p.points[0], [1.0, 0.5])
    np.testing.assert_allclose(p.points[-1], [3.0, 0.5])


def test_no_path_without_gap_and_unknown_is_costly():
    assert plan_path(known_room_with_wall(gap=False), (1.0, 0.5), (3.0, 0.5)) is None
    g = OccupancyGrid((0.0, 0.0), (20, 20))
    c = cost_grid(g)
    assert np.all(c == pytest.approx(PlannerConfig().unknown_cost))


def unicycle(pose, v, w, dt=0.1):
    x, y, th = pose
    return np.array([x + v * dt * np.cos(th), y + v * dt * np.sin(th), th + w * dt])


def test_follower_reaches_goal_position_and_heading():
    path = np.stack([np.linspace(0, 2, 41), 0.5 * np.sin(np.linspace(0, np.pi, 41))], axis=1)
    f = PathFollower(path, goal_yaw=np.pi / 2)
    pose = np.array([0.0, 0.0, 0.0])
    for _ in range(400):
        cmd = f.command(pose)
        if cmd.done:
            break
        assert abs(cmd.v) <= f.config.max_v + 1e-9 and abs(cmd.w) <= f.config.max_w + 1e-9
        pose = unicycle(pose, cmd.v, cmd.w)
    assert cmd.done
    assert np.hypot(pose[0] - 2, pose[1]) <= 2.5 * f.config.goal_tolerance
    assert abs(pose[2] - np.pi / 2) <= f.config.heading_tolerance


def test_obstacle_ahead_stops_forward_motion():
    cfg = ControllerConfig()
    ahead = np.array([[0.25, 0.0]])
    side = np.array([[0.25, 0.5]])
    behind = np.array([[-0.25, 0.0]])
    assert obstacle_ahead(ahead, cfg) and not obstacle_ahead(side, cfg) and not obstacle_ahead(behind, cfg)
    assert obstacle_ahead(behind, cfg, direction=-1.0)
    f = PathFollower(np.array([[0.0, 0.0], [2.0, 0.0]]))
    cmd = f.command((0.0, 0.0, 0.0), ahead)
    assert cmd.blocked and cmd.v == 0.0
    assert f.command((0.0, 0.0, 0.0), side).v > 0.0
    # a gap 0.38 m wide: wider than the robot, narrower than its safety corridor
    beside = np.array([[0.25, 0.19], [0.25, -0.19]])
    assert obstacle_ahead(beside, cfg)
    cmd = f.command((0.0, 0.0, 0.0), beside)
    assert not cmd.blocked and 0.0 < cmd.v <= cfg.creep_v


def test_bad_path_raises():
    with pytest.raises(ValueError, match="N x 2"):
        PathFollower(np.zeros((3, 3)))


def test_navigable_keeps_a_noisy_doorway_open():
    g = known_room_with_wall()  # 0.8 m gap at x = 2
    col = g.world_to_cell([[2.0, 0.0]])[0][1]
    r_mid = g.world_to_cell([[0.0, 2.4]])[0][0]
    nav = navigable_mask(g)
    assert nav[r_mid, col]  # the middle of the doorway
    assert not nav[r_mid + 8, col]  # 0.4 m up: inside the wall
    d = g.obstacle_distance()
    assert np.all(d[nav] > PlannerConfig().robot_radius)
