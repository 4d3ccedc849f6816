"""Names of the synthetic recordings of :mod:`sim.sequences` (kept apart so that the CLI need not import it)."""

from __future__ import annotations

# modelled on the RPG Event Camera Dataset (Mueggler et al., IJRR 2017); described in sim/sequences.py
PRESETS = ("shapes_translation", "shapes_rotation", "shapes_6dof", "boxes")

__all__ = ["PRESETS"]
