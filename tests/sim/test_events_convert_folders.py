"""eventbot-events convert writes OUT whole or not at all (the run-folder contract), folders and files alike."""

from __future__ import annotations

import numpy as np
import pytest

from sim.events_cli import main
from tracker.events import EVENT_DTYPE
from tracker.formats import Recording, read_recording, write_recording


@pytest.fixture
def source(tmp_path):
    rng = np.random.default_rng(0)
    ev = np.empty(2000, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, 100_000, ev.size)) * 1e-6
    ev["x"], ev["y"] = rng.integers(0, 64, ev.size), rng.integers(0, 48, ev.size)
    ev["p"] = rng.choice([-1, 1], ev.size)
    return write_recording(tmp_path / "in.npz", Recording(ev, (64, 48)))


def test_a_folder_of_the_users_is_refused_unless_overwrite(tmp_path, source, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    assert main(["convert", str(source), str(mine)]) == 2
    assert "--overwrite" in capsys.readouterr().err and (mine / "notes.txt").read_text() == "keep me"
    assert main(["convert", str(source), str(mine), "--overwrite"]) == 0
    assert not (mine / "notes.txt").exists() and read_recording(mine).events.size == 2000


def test_a_failed_conversion_leaves_the_earlier_result(tmp_path, source, monkeypatch):
    out = tmp_path / "rpg"
    assert main(["convert", str(source), str(out)]) == 0
    before = (out / "events.txt").read_text()
    import tracker.formats.rpg as rpg

    def broken(path, events):  # the disk fills up half way
        (path).write_text("0.1 1 1 1\n")
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(rpg, "write_events_txt", broken)
    assert main(["convert", str(source), str(out)]) == 2
    assert (out / "events.txt").read_text() == before  # the earlier complete folder, untouched
    assert [p.name for p in tmp_path.iterdir() if ".partial-" in p.name] == []


def test_a_file_output_is_replaced_whole(tmp_path, source, monkeypatch):
    out = tmp_path / "out.h5"
    assert main(["convert", str(source), str(out)]) == 0
    size = out.stat().st_size
    import tracker.formats.hdf5 as hdf5

    def broken(path, rec):
        path.write_bytes(b"half")
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(hdf5, "write_hdf5", broken)
    assert main(["convert", str(source), str(out)]) == 2
    assert out.stat().st_size == size and read_recording(out).events.size == 2000
    assert [p.name for p in tmp_path.iterdir() if ".partial-" in p.name] == []
