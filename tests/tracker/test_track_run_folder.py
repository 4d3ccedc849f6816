"""eventbot-track and the run-folder contract: an interrupted or failed run never leaves a mixed folder."""

import os
import signal

import pytest
from synthetic import moving_rects

from eventbot.run_folder import MARKER
from tracker.cli import main
from tracker.io import Calibration, write_dataset


def _dataset(tmp_path):
    ev, frames, _ = moving_rects(velocity=(30.0, 15.0), duration=0.25)
    return write_dataset(tmp_path / "ds", ev, frames, Calibration(200, 200, 119.5, 89.5))


def snapshot(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _sigterm_self(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGTERM)  # a real signal, delivered to the handler eventbot.cli.run installed
    for _ in range(10**7):
        pass
    raise AssertionError("SIGTERM was not handled")


@pytest.mark.parametrize("stop, status", [(KeyboardInterrupt, 130), (_sigterm_self, 143)])
def test_a_plots_run_stopped_while_drawing_keeps_the_earlier_result(
    tmp_path, monkeypatch, capsys, stop, status
):
    """tracks.txt and config.json used to be written before the figures: stopping there mixed the two runs."""
    ds = _dataset(tmp_path)
    out = tmp_path / "run"
    assert main([str(ds), "--out", str(out), "--quiet"]) == 0
    before = snapshot(out)
    assert MARKER in before
    import tracker.plots

    if stop is KeyboardInterrupt:

        def stop(*a, **k):
            raise KeyboardInterrupt

    monkeypatch.setattr(tracker.plots, "write_figures", stop)

    def unhandled(signum, frame):  # what runs if the CLI did not install its own handler (instead of dying)
        raise AssertionError("SIGTERM reached the handler outside the CLI")

    previous = signal.signal(signal.SIGTERM, unhandled)
    try:
        status_seen = main(
            [str(ds), "--out", str(out), "--quiet", "--plots", "--binning.events-per-bin", "700"]
        )
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert status_seen == status
    assert (
        main([str(ds), "--out", str(out), "--quiet", "--plots", "--binning.events-per-bin", "700"]) == status
    )
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "run"]
    assert ("terminated" if status == 143 else "interrupted") in capsys.readouterr().err


def test_a_failed_run_creates_no_out_folder(tmp_path, capsys):
    ds = _dataset(tmp_path)
    (ds / "events.txt").write_text("0.1 1 2 1\nnot an event\n")
    assert main([str(ds), "--out", str(tmp_path / "new" / "run"), "--quiet"]) == 2
    assert not (tmp_path / "new").exists()


def test_out_empty_or_the_dataset_itself_is_refused(tmp_path, monkeypatch, capsys):
    ds = _dataset(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main([str(ds), "--out", "", "--quiet"]) == 2
    assert "current folder" in capsys.readouterr().err
    assert main([str(ds), "--out", str(ds), "--quiet", "--overwrite"]) == 2
    assert "holds the input" in capsys.readouterr().err
    assert (ds / "events.txt").is_file()


def test_an_existing_folder_of_other_files_needs_overwrite(tmp_path, capsys):
    ds = _dataset(tmp_path)
    out = tmp_path / "results"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main([str(ds), "--out", str(out), "--quiet"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main([str(ds), "--out", str(out), "--quiet", "--overwrite"]) == 0
    assert not (out / "notes.txt").exists() and (out / "tracks.txt").is_file()
