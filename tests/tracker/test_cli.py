import json

import numpy as np
from synthetic import moving_rects

from tracker.cli import main
from tracker.io import Calibration, write_dataset
from tracker.tracks import read_tracks


def _dataset(tmp_path):
    ev, frames, _ = moving_rects(velocity=(30.0, 15.0), duration=0.25)
    return write_dataset(tmp_path / "ds", ev, frames, Calibration(200, 200, 119.5, 89.5))


def test_cli_end_to_end_writes_tracks_summary_config_and_figures(tmp_path, capsys):
    ds = _dataset(tmp_path)
    out = tmp_path / "run"
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("binning:\n  events_per_bin: 1500\n")
    rc = main(
        [
            str(ds),
            "--out",
            str(out),
            "--plots",
            "--quiet",
            "--config",
            str(cfg),
            "--detection.patch-size",
            "21",
        ]
    )
    assert rc == 0
    tracks = read_tracks(out / "tracks.txt")
    assert np.unique(tracks[:, 0]).size >= 10
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["binning"]["events_per_bin"] == 1500
    assert summary["config"]["detection"]["patch_size"] == 21
    assert summary["tracks"] == np.unique(tracks[:, 0]).size
    assert summary["events_per_second"] > 0
    resolved = json.loads((out / "config.json").read_text())
    assert resolved["detection"]["patch_size"] == 21
    figs = {p.name for p in (out / "figures").iterdir()}
    assert {"fig04_bins.png", "fig05_corners.png", "fig13_trajectories.png"} <= figs


def test_cli_reports_bad_input_without_traceback(tmp_path, capsys):
    ds = _dataset(tmp_path)
    (ds / "events.txt").write_text("0.1 1 2 1\nnot an event\n")
    rc = main([str(ds), "--out", str(tmp_path / "run"), "--quiet", "--no-cache"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "events.txt: line 2" in err and "Traceback" not in err


def test_cli_rejects_unknown_config_keys(tmp_path, capsys):
    ds = _dataset(tmp_path)
    rc = main([str(ds), "--out", str(tmp_path / "run"), "--quiet", "--set", "binning.bogus=3"])
    assert rc == 2
    assert "unknown config key 'binning.bogus'" in capsys.readouterr().err
