"""What a batch worker's fork server does once, at its start, so that the runs forked from it need not
(:mod:`behaviors.batch.isolation`): import the mission's and the tracker's code and run one short mission.

Importing this module is the warm-up: the fork server of :mod:`multiprocessing` preloads the modules it is given
by importing them, and it has no other hook. The mission (1 s of simulated time in a random apartment, written to
a temporary folder that is then removed) pays the costs a first run pays in a process beyond its imports: numba
loading its compiled kernels, matplotlib's first figure, OpenCV's and pybullet's first calls. A warm-up that fails
is skipped (a run then pays those costs itself, and reports its own errors).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import behaviors.mission  # noqa: F401 -- the mission's code
import tracker.run  # noqa: F401 -- a tracking run's code


def warm_up() -> bool:
    """Run the warm-up mission (module doc); whether it ran."""
    from behaviors.config import MissionConfig
    from behaviors.mission import run_mission

    tmp = Path(tempfile.mkdtemp(prefix="eventbot-warm-up-"))
    try:
        cfg = MissionConfig().with_overrides({"world.source": "random", "max_sim_time": 1.0})
        run_mission(cfg, tmp / "run")
        return True
    except Exception:  # noqa: BLE001 -- best effort (module doc)
        return False
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


WARMED = warm_up()
