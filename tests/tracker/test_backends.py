"""The backend registry: names, the reference path without numba, the fast backend loaded only when chosen."""

import json
import subprocess
import sys
import typing
from pathlib import Path

import numpy as np
import pytest
from synthetic import moving_rects

from tracker import discard, registration
from tracker.backends import NAMES, get_backend, get_bank_backend, load_backend
from tracker.config import ConfigError, TrackerConfig, preset
from tracker.pipeline import ArrayFrame, ListFrameSource, track_events

ROOT = Path(__file__).resolve().parents[2]

# Run in a fresh interpreter where importing numba fails, as on a machine without it: the paper preset on the open3d
# backend over seeded synthetic rectangles (tests/tracker/synthetic.py), then the fast backend, which must fail.
# The same run in this process (numba importable) must give the same tracks, bit for bit.
NO_NUMBA = """
import importlib.abc, json, sys

class NoNumba(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "numba" or name.startswith("numba."):
            raise ImportError(f"No module named {name!r} (blocked)")
        return None

sys.meta_path.insert(0, NoNumba())
sys.path[:0] = [ROOT, ROOT + "/tests/tracker"]
from dataclasses import replace

from synthetic import moving_rects
from tracker.config import preset
from tracker.pipeline import ArrayFrame, ListFrameSource, track_events

ev, frames, _ = moving_rects(velocity=(30.0, 15.0), duration=0.25, seed=3)
source = ListFrameSource([ArrayFrame(t, im) for t, im in frames])
cfg = preset("paper")
result = track_events(ev, source, (240, 180), cfg)
out = {"backend": cfg.backend, "tracks": result.tracks.tolist(),
       "numba_loaded": "numba" in sys.modules, "fast_loaded": "tracker.fast" in sys.modules}
try:
    track_events(ev, ListFrameSource([ArrayFrame(t, im) for t, im in frames]), (240, 180), replace(cfg, backend="fast"))
    out["fast"] = "ran"
except ImportError as exc:
    out["fast"] = str(exc)
print(json.dumps(out))
"""


def test_the_paper_preset_tracks_with_open3d_where_numba_cannot_be_imported():
    code = NO_NUMBA.replace("ROOT", repr(str(ROOT)), 2)
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["backend"] == "open3d"
    tracks = np.array(out["tracks"])
    ids, rows = np.unique(tracks[:, 0], return_counts=True)
    assert len(ids) >= 10 and rows.max() >= 3  # features detected and followed over event frames
    ev, frames, _ = moving_rects(velocity=(30.0, 15.0), duration=0.25, seed=3)
    here = track_events(
        ev, ListFrameSource([ArrayFrame(t, im) for t, im in frames]), (240, 180), preset("paper")
    )
    np.testing.assert_array_equal(tracks, here.tracks)
    assert not out["numba_loaded"] and not out["fast_loaded"]
    assert "numba" in out["fast"] and "blocked" in out["fast"]  # the blocker was in force


def test_every_configurable_backend_is_registered_with_the_discard_rule():
    assert set(NAMES) == set(typing.get_args(typing.get_type_hints(TrackerConfig)["backend"]))
    for name in ("open3d", "numpy"):
        b = load_backend(name)
        assert b.name == name and b.discard_arrays is discard.move_and_discard_arrays
    assert get_backend("open3d") is registration.register_open3d
    assert get_backend("numpy") is registration.register_numpy
    assert callable(get_bank_backend("numpy"))


def test_an_unknown_backend_is_a_config_error_naming_it():
    with pytest.raises(ConfigError, match=r"unknown tracker backend 'o3d'.*'open3d'"):
        load_backend("o3d")
