"""Seeded random worlds (the ``apartment`` family, ``random``) and the solvability check: kept here for the
callers of the first generator; the families live in :mod:`sim.worlds_random`."""

from sim.worlds_random.apartment import RandomWorldConfig, random_world_spec
from sim.worlds_random.solvable import Solvability, check_solvable, occupancy

__all__ = ["RandomWorldConfig", "Solvability", "check_solvable", "occupancy", "random_world_spec"]
