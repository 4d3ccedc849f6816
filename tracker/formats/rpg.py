"""Writing a :class:`~tracker.formats.Recording` in the RPG text layout (events.txt, images/, imu.txt, t0_us.txt)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tracker.formats import Recording
from tracker.io import write_events_txt, write_images


def write_rpg(root: Path, rec: Recording) -> Path:
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    write_events_txt(root / "events.txt", rec.events)
    if rec.frames:
        write_images(root, rec.frames)
    if rec.imu is not None and len(rec.imu):
        np.savetxt(root / "imu.txt", rec.imu, fmt="%.9f")
    (root / "t0_us.txt").write_text(f"{rec.t0_us}\n")
    return root
