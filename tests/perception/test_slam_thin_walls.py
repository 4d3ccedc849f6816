"""Scan matching round the end of a thin wall (seeded synthetic scans, no wall clock).

Two parallel corridors share a 10 cm wall. The robot drives along the lower one, turns round the wall's end and
drives back along the upper one. Its map holds the wall's lower face, seen first; the upper face comes into view
during the turn, 10 cm from it, which is within the ICP's final gate (8 cm) of the lower face's points after a
fraction of a degree at 4-6 m. Matched to the lower face, the upper face's first returns pull the heading; the
keyframes taken during the turn then put that heading into the map. Normals oriented to the side they were seen
from drop those matches (``SlamConfig.reject_back_faces``).
"""

import numpy as np
import pytest
from scan_fakes import raycast

from perception.slam import ScanMatchingSlam, SlamConfig, se2_compose, se2_inverse, wrap_angle

WALL = 0.1  # m, thickness of the shared wall (the generated worlds' interior walls)


def walls() -> np.ndarray:
    y0, y1 = 1.4 - WALL / 2, 1.4 + WALL / 2
    segs = [[-0.5, 0.0, 9.6, 0.0], [9.6, 0.0, 9.6, 2.8], [9.6, 2.8, -0.5, 2.8], [-0.5, 2.8, -0.5, 0.0]]
    segs += [[-0.5, y0, 8.2, y0], [8.2, y0, 8.2, y1], [8.2, y1, -0.5, y1]]  # the shared wall, its end face
    segs += [[2.0, 0.0, 2.0, 0.3], [5.0, 2.8, 5.0, 2.5], [6.5, 0.0, 6.5, 0.25]]  # jambs: the length is seen
    return np.array(segs, float)


def u_turn_path(step=0.05) -> np.ndarray:
    """East along the lower corridor, a half circle round the wall's end (radius 0.7 m), west along the upper."""
    out = [[x, 0.7, 0.0] for x in np.arange(0.5, 8.9, step)]
    c, r = np.array([8.9, 1.4]), 0.7
    for a in np.arange(-np.pi / 2, np.pi / 2, step / r):
        out.append([c[0] + r * np.cos(a), c[1] + r * np.sin(a), a + np.pi / 2])
    out += [[x, 2.1, np.pi] for x in np.arange(8.9, 1.0, -step)]
    return np.array(out)


def drive(cfg: SlamConfig, seed: int = 0, yaw_noise: float = np.radians(0.3)) -> np.ndarray:
    """SLAM along the U-turn with odometry whose every step has ``yaw_noise`` of heading noise; the heading
    error (deg) at each scan."""
    rng = np.random.default_rng(seed)
    segs, P = walls(), u_turn_path()
    slam = ScanMatchingSlam(cfg, initial_pose=tuple(P[0]))
    odom = P[0].copy()
    slam.add_odometry(0.0, odom)
    err = []
    for k in range(1, len(P)):
        step = se2_compose(se2_inverse(P[k - 1]), P[k]) + [0.0, 0.0, rng.normal(0.0, yaw_noise)]
        odom = se2_compose(odom, step)
        t = round(0.1 * k, 6)
        slam.add_odometry(t, odom)
        a, r = raycast(segs, P[k], rng)
        upd = slam.process_scan(t, a, r, 8.0, np.eye(4))
        err.append(np.degrees(float(wrap_angle(upd.pose[2] - P[k][2]))))
    return np.array(err)


def heading_picked_up_in_the_turn(err: np.ndarray) -> float:
    """Heading error (deg) after the turn (the first scan back west of x = 7.9 m) minus that before it."""
    P = u_turn_path()[1:]
    turn = np.flatnonzero(P[:, 0] > 7.9)
    return float(err[turn[-1] + 1] - err[turn[0] - 1])


@pytest.mark.parametrize("seed", [0, 1])
def test_heading_holds_round_the_end_of_a_thin_wall(seed):
    err = drive(SlamConfig(loop_closure=False), seed)
    assert abs(heading_picked_up_in_the_turn(err)) < 0.25  # measured 0.08 and -0.02 deg


def test_without_back_face_rejection_the_turn_picks_up_heading():
    err = drive(SlamConfig(loop_closure=False, reject_back_faces=False), 0)
    assert heading_picked_up_in_the_turn(err) > 0.4  # measured 0.69 deg
