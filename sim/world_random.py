"""Seeded random apartment-like worlds (placeholder: the default world)."""

from __future__ import annotations


def random_world_spec(seed: int = 0):
    from sim.world_spec import load_world_spec

    return load_world_spec("default")
