"""Families of seeded random worlds, each always solvable (:func:`check_solvable`), chosen by a world source:

``random`` or ``random:apartment`` (rooms of an apartment, :mod:`.apartment`; the first generator, the same worlds
per seed as ever), ``random:office`` (a long corridor and many doors, :mod:`.office`), ``random:maze`` (parallel
corridors, 0.8 m openings, dead ends, :mod:`.maze`), ``random:hall`` (12-15 m, pillars, :mod:`.hall`). The
families other than apartment carry 0-3 distractor markers and name their target (``WorldSpec.target``).
"""

from __future__ import annotations

from sim.errors import SimError
from sim.world_spec import WorldSpec
from sim.worlds_random.solvable import Solvability, check_solvable, occupancy

FAMILIES = ("apartment", "office", "maze", "hall")

__all__ = ["FAMILIES", "Solvability", "check_solvable", "family_of", "occupancy", "random_world_spec"]


def family_of(source: str) -> str | None:
    """The family a world source names (``random`` -> ``apartment``, ``random:maze`` -> ``maze``), or None when
    it names no random world (a shipped world or a file); an unknown family is an error naming the known ones."""
    src = str(source)
    if src == "random":
        return "apartment"
    if not src.startswith("random:"):
        return None
    family = src.partition(":")[2]
    if family not in FAMILIES:
        raise SimError(
            f"world {src!r}: unknown random world family {family!r}; expected one of {', '.join(FAMILIES)}"
        )
    return family


def random_world_spec(seed: int = 0, family: str = "apartment") -> WorldSpec:
    """A random world of ``family``; the same seed gives the same world, and it is always solvable."""
    if family == "apartment":
        from sim.worlds_random.apartment import random_world_spec as make
    elif family == "office":
        from sim.worlds_random.office import office_world_spec as make
    elif family == "maze":
        from sim.worlds_random.maze import maze_world_spec as make
    elif family == "hall":
        from sim.worlds_random.hall import hall_world_spec as make
    else:
        raise SimError(f"unknown random world family {family!r}; expected one of {', '.join(FAMILIES)}")
    return make(seed)
