import json

import numpy as np
from synthetic import moving_rects

from tracker.cli import main
from tracker.io import Calibration, write_dataset
from tracker.tracks import read_tracks, split_tracks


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


def test_preset_named_in_the_config_file_is_used_unless_given_on_the_command_line(tmp_path):
    ds = _dataset(tmp_path)
    cfg = tmp_path / "cfg.toml"
    cfg.write_text('preset = "paper"\n[binning]\nevents_per_bin = 1200\n')
    assert main([str(ds), "--out", str(tmp_path / "a"), "--quiet", "--config", str(cfg)]) == 0
    a = json.loads((tmp_path / "a" / "config.json").read_text())
    assert a["backend"] == "open3d" and a["binning"]["events_per_bin"] == 1200
    assert (
        main([str(ds), "--out", str(tmp_path / "b"), "--quiet", "--config", str(cfg), "--preset", "default"])
        == 0
    )
    b = json.loads((tmp_path / "b" / "config.json").read_text())
    assert b["backend"] == "fast" and b["binning"]["events_per_bin"] == 1200


def test_failed_run_leaves_the_earlier_result_untouched(tmp_path, capsys):
    ds = _dataset(tmp_path)
    out = tmp_path / "run"
    assert main([str(ds), "--out", str(out), "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    (ds / "events.txt").write_text("0.1 1 2 1\nnot an event\n")
    assert main([str(ds), "--out", str(out), "--quiet", "--binning.events-per-bin", "3000"]) == 2
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before


def test_unwritable_output_folder_is_a_clear_error(tmp_path, capsys):
    ds = _dataset(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main([str(ds), "--out", str(blocker / "run"), "--quiet"]) == 2
    assert "error:" in capsys.readouterr().err


def test_eval_border_ends_gt_tracks_near_the_edge(tmp_path):
    gt = tmp_path / "gt.txt"
    est = tmp_path / "est.txt"
    # one feature moving right from x=100 to x=235 on a 240 px wide sensor; the estimate follows it exactly
    t = np.linspace(0, 1, 101)
    rows = np.column_stack([np.zeros_like(t), t, 100 + 135 * t, np.full_like(t, 90.0)])
    np.savetxt(gt, rows, fmt="%.6f")
    est_rows = rows[rows[:, 2] <= 200]  # the tracker loses it 40 px from the edge
    np.savetxt(est, est_rows, fmt="%.6f")
    out0, out40 = tmp_path / "e0.json", tmp_path / "e40.json"
    assert main(["eval", str(est), "--gt", str(gt), "--out", str(out0)]) == 0
    assert (
        main(
            [
                "eval",
                str(est),
                "--gt",
                str(gt),
                "--out",
                str(out40),
                "--border",
                "40",
                "--sensor-size",
                "240",
                "180",
            ]
        )
        == 0
    )
    age0 = json.loads(out0.read_text())["age_5"]
    age40 = json.loads(out40.read_text())["age_5"]
    assert age0 < 0.8 and age40 > 0.95
    assert main(["eval", str(est), "--gt", str(gt), "--out", str(out40), "--border", "40"]) == 2


def test_eval_against_klt_started_at_the_tracks(tmp_path, capsys):
    """No ground truth: ``--klt`` scores the tracks against KLT on the recording's frames started at each track; the
    reference is written beside the JSON, with the tracks' ids. A recording with one frame is refused by name."""
    ds = _dataset(tmp_path)
    run = tmp_path / "run"
    assert main([str(ds), "--out", str(run), "--quiet"]) == 0
    tracks = read_tracks(run / "tracks.txt")
    out = tmp_path / "eval" / "klt.json"
    assert main(["eval", str(run / "tracks.txt"), "--klt", str(ds), "--out", str(out)]) == 0
    ref = read_tracks(tmp_path / "eval" / "klt_klt_reference.txt")
    assert set(np.unique(ref[:, 0])) <= set(np.unique(tracks[:, 0])) and len(np.unique(ref[:, 0])) >= 5
    m = json.loads(out.read_text())
    assert m["n_matched"] >= 5 and m["te_5"] < 1.0  # rectangles moving at 30 x 15 px/s: both follow them
    # against the exact shift of the scene, the reference moves as the rectangles do between its first two frames
    for _, r in split_tracks(ref).items():
        if len(r) > 1:
            np.testing.assert_allclose((r[1, 1:] - r[0, 1:]) / (r[1, 0] - r[0, 0]), [30.0, 15.0], atol=1.5)
    one = tmp_path / "one"
    one.mkdir()
    (one / "images.txt").write_text((ds / "images.txt").read_text().splitlines()[0] + "\n")
    (one / "images").symlink_to(ds / "images")
    assert main(["eval", str(run / "tracks.txt"), "--klt", str(one), "--out", str(tmp_path / "x.json")]) == 2
    assert "--klt" in capsys.readouterr().err and not (tmp_path / "x.json").exists()
