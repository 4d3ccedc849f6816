"""The console scripts of the tracker: --version, help showing the default preset, and the error contract (the
project's errors exit 2 with one line; anything else is a bug and propagates with its traceback)."""

import numpy as np
import pytest

from eventbot import __version__
from tracker import cli, eval_cli
from tracker.config import preset
from tracker.errors import TrackerError


def _flag_help() -> dict[str, str]:
    return {a.dest[4:]: a.help for a in cli.build_parser()._actions if a.dest.startswith("cfg:")}


def _flat(cfg, prefix=""):
    out = {}
    for key, value in cfg.to_dict().items() if prefix == "" else cfg.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_help_shows_the_values_of_the_default_preset():
    helps, default, paper = _flag_help(), _flat(preset("default")), _flat(preset("paper"))
    assert set(helps) == set(default)
    assert all(helps[k] == f"(default preset: {v})" for k, v in default.items())
    differ = {k for k in default if default[k] != paper[k]}
    assert {"backend", "tracking.max_step", "icp.transform"} <= differ
    assert "(default preset: fast)" in cli.build_parser().format_help()


@pytest.mark.parametrize(
    ("argv", "prog"), [(["--version"], "eventbot-track"), (["eval", "--version"], "eventbot-track eval")]
)
def test_version(argv, prog, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"{prog} {__version__}"


def _boom(exc):
    def f(*args, **kwargs):
        raise exc

    return f


@pytest.mark.parametrize(
    "bug", [RuntimeError("a bug"), ValueError("operands could not be broadcast together")]
)
def test_a_bug_in_tracking_propagates_instead_of_exit_2(tmp_path, monkeypatch, bug):
    monkeypatch.setattr("tracker.run.run_tracking", _boom(bug))
    with pytest.raises(type(bug), match=str(bug)):
        cli.main([str(tmp_path), "--out", str(tmp_path / "run"), "--quiet"])


def test_a_project_error_in_tracking_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("tracker.run.run_tracking", _boom(TrackerError("events.txt: line 3: bad")))
    assert cli.main([str(tmp_path), "--out", str(tmp_path / "run"), "--quiet"]) == 2
    assert capsys.readouterr().err == "eventbot-track: error: events.txt: line 3: bad\n"


def _tracks(tmp_path):
    rows = np.column_stack([np.zeros(5), np.linspace(0, 1, 5), np.full(5, 10.0), np.full(5, 20.0)])
    for name in ("est.txt", "gt.txt"):
        np.savetxt(tmp_path / name, rows, fmt="%.6f")
    return [str(tmp_path / "est.txt"), "--gt", str(tmp_path / "gt.txt"), "--out", str(tmp_path / "m.json")]


def test_a_bug_in_evaluation_propagates_instead_of_exit_2(tmp_path, monkeypatch):
    args = _tracks(tmp_path)
    assert eval_cli.main(args) == 0  # the files are good: what follows is the bug alone
    monkeypatch.setattr("tracker.metrics.evaluate_tracks", _boom(ValueError("a bug inside numpy")))
    with pytest.raises(ValueError, match="a bug inside numpy"):
        eval_cli.main(args)


def test_an_unreadable_tracks_file_is_exit_2(tmp_path, capsys):
    args = _tracks(tmp_path)
    (tmp_path / "est.txt").write_text("0 0.1 nope 3\n")
    assert eval_cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("eventbot-track eval: error: ") and "est.txt" in err and "Traceback" not in err
