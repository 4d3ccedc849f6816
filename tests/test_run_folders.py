"""The run-folder contract (eventbot.run_folder) and the exit codes / SIGTERM handling of the CLIs (eventbot.cli,
eventbot.signals), with the regression cases of commands that left mixed or stale folders."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from eventbot.cli import run
from eventbot.errors import EventbotError
from eventbot.run_folder import MARKER, RunFolder, RunFolderError
from eventbot.signals import Terminated, handle_sigterm


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative path -> bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _write(folder: Path, **files: str) -> None:
    for name, text in files.items():
        (folder / name).write_text(text)


# --------------------------------------------------------------------------------------------------- the contract
def test_a_complete_run_replaces_the_earlier_one_whole(tmp_path):
    out = tmp_path / "out"
    with RunFolder(out, command="test") as r:
        _write(r.path, a="1", b="1")
    with RunFolder(out, command="test") as r:
        _write(r.path, a="2")  # b is not written this time: it must not survive from the earlier run
        assert snapshot(out)["a"] == b"1"  # nothing is visible at --out before the commit
    files = snapshot(out)
    assert set(files) == {"a", MARKER} and files["a"] == b"2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging folder left beside it


@pytest.mark.parametrize("exc", [ValueError("bad"), KeyboardInterrupt(), Terminated()])
def test_a_failed_or_interrupted_run_keeps_the_earlier_result(tmp_path, exc):
    out = tmp_path / "out"
    with RunFolder(out) as r:
        _write(r.path, a="1")
    before = snapshot(out)
    with pytest.raises(type(exc)), RunFolder(out) as r:
        _write(r.path, a="2", b="2")
        raise exc
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_failed_run_creates_no_folder_not_even_its_parents(tmp_path):
    with pytest.raises(ValueError), RunFolder(tmp_path / "new" / "deeper" / "out") as r:
        _write(r.path, a="1")
        raise ValueError
    assert list(tmp_path.iterdir()) == []


def test_commit_inside_the_block_keeps_a_stopped_run(tmp_path):
    """What a mission does on Ctrl-C / SIGTERM: write its summary with the reason, commit, then re-raise."""
    out = tmp_path / "out"
    with pytest.raises(Terminated), RunFolder(out, command="mission") as r:
        _write(r.path, summary='{"reason": "terminated"}')
        r.commit("terminated")
        raise Terminated()
    assert '"status": "terminated"' in (out / MARKER).read_text()
    assert (out / "summary").read_text() == '{"reason": "terminated"}'


@pytest.mark.parametrize("bad", ["", ".", ".."])
def test_the_current_folder_and_an_empty_path_are_refused(tmp_path, monkeypatch, bad):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RunFolderError, match="empty|current folder"):
        RunFolder(bad)


def test_a_folder_not_written_by_eventbot_is_refused_unless_overwrite(tmp_path):
    mine = tmp_path / "thesis"
    mine.mkdir()
    _write(mine, chapter1="precious")
    with pytest.raises(RunFolderError, match="not written by an eventbot command.*--overwrite"):
        RunFolder(mine)
    with RunFolder(mine, overwrite=True) as r:
        _write(r.path, a="1")
    assert set(snapshot(mine)) == {"a", MARKER}


def test_a_folder_holding_an_input_or_a_file_is_refused(tmp_path):
    (tmp_path / "ds").mkdir()
    with pytest.raises(RunFolderError, match="holds the input"):
        RunFolder(tmp_path, inputs=[tmp_path / "ds"], overwrite=True)
    with pytest.raises(RunFolderError, match="holds the input"):
        RunFolder(tmp_path / "ds", inputs=[tmp_path / "ds"], overwrite=True)
    (tmp_path / "f").write_text("x")
    with pytest.raises(RunFolderError, match="not a folder"):
        RunFolder(tmp_path / "f")


def test_staging_left_by_a_killed_run_is_removed_by_the_next(tmp_path):
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    stale = tmp_path / f".out.partial-{int(dead.stdout)}-deadbeef"
    stale.mkdir()
    _write(stale, half="written")
    with RunFolder(tmp_path / "out") as r:
        _write(r.path, a="1")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_an_earlier_result_moved_aside_by_a_killed_swap_is_put_back(tmp_path):
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    aside = tmp_path / f".out.old-{int(dead.stdout)}-deadbeef"
    aside.mkdir()
    _write(aside, **{"a": "earlier", MARKER: "{}"})
    with pytest.raises(ValueError), RunFolder(tmp_path / "out"):
        raise ValueError
    assert snapshot(tmp_path / "out")["a"] == b"earlier"


# ---------------------------------------------------------------------------------------- exit codes and SIGTERM
@pytest.mark.parametrize(
    "exc, status, text",
    [
        (EventbotError("x.yaml: bad"), 2, "error: x.yaml: bad"),
        (FileNotFoundError(2, "No such file", "y.txt"), 2, "error: y.txt"),
        (KeyboardInterrupt(), 130, "interrupted"),
        (Terminated(), 143, "terminated"),
    ],
)
def test_exit_codes(capsys, exc, status, text):
    def body():
        raise exc

    assert run("prog", body) == status
    assert text in capsys.readouterr().err


def test_an_interrupt_wrapped_by_a_c_extension_is_still_an_interrupt(capsys):
    def body():
        try:
            raise Terminated()
        except Terminated as exc:
            raise SystemError("<built-in method render> returned a result with an exception set") from exc

    assert run("prog", body) == 143
    assert "terminated" in capsys.readouterr().err


def test_a_bug_is_not_swallowed():
    def body():
        raise ZeroDivisionError

    with pytest.raises(ZeroDivisionError):
        run("prog", body)

    def system_error():
        raise SystemError("a bug in an extension")

    with pytest.raises(SystemError):
        run("prog", system_error)


def test_sigterm_raises_terminated_and_the_handler_is_restored():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated), handle_sigterm():
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(10**6):  # the handler runs between bytecodes
            pass
    assert signal.getsignal(signal.SIGTERM) is before


# --------------------------------------------------------------------------------- regressions: eventbot-events
def _sequence(out, *extra):
    from sim.events_cli import main

    return main(["sequence", "--preset", "shapes_translation", "--duration", "0.05", "--out", str(out), "--no-progress", *extra])  # fmt: skip


def test_interrupted_sequence_into_an_existing_dataset_keeps_it_whole(tmp_path, monkeypatch, capsys):
    out = tmp_path / "ds"
    assert _sequence(out, "--seed", "1") == 0
    before = snapshot(out)
    import sim.sequences

    def interrupted(*a, **k):  # after events.txt, images and calib.txt are written, before gt_tracks.txt
        raise Terminated()

    monkeypatch.setattr(sim.sequences, "write_tracks", interrupted)
    assert _sequence(out, "--seed", "2") == 143
    assert snapshot(out) == before
    assert "terminated" in capsys.readouterr().err


@pytest.mark.parametrize("out", ["", "."])
def test_sequence_refuses_an_empty_out(tmp_path, monkeypatch, capsys, out):
    monkeypatch.chdir(tmp_path)
    assert _sequence(out) == 2
    assert "error: --out" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------- regressions: eventbot-aruco
def _marker_image(path: Path, marker_id: int) -> None:
    from perception.aruco.synthetic import render_marker_view

    f = 240.0 / np.tan(np.radians(30.0))
    K = np.array([[f, 0.0, 319.5], [0.0, f, 239.5], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.0, 0.02, 0.8]
    cv2.imwrite(str(path), render_marker_view("DICT_ARUCO_ORIGINAL", marker_id, 0.15, K, T, 640, 480))


def test_aruco_detect_into_a_reused_out_keeps_no_stale_frames(tmp_path, capsys):
    from perception.cli import main

    a, b = tmp_path / "a.png", tmp_path / "b.png"
    _marker_image(a, 3)
    _marker_image(b, 5)
    out = tmp_path / "out"
    assert main(["detect", str(a), "--out", str(out)]) == 0
    assert main(["detect", str(b), "--out", str(out)]) == 0
    assert sorted(p.name for p in (out / "annotated").iterdir()) == ["b.png"]
    assert '"id": 5' in (out / "detections.jsonl").read_text()


@pytest.mark.parametrize(
    "option, value",
    [("--marker-size", "inf"), ("--marker-size", "nan"), ("--max-skew", "nan"), ("--min-side", "-5")],
)
def test_aruco_detect_refuses_loose_values(tmp_path, capsys, option, value):
    from perception.cli import main

    img = tmp_path / "a.png"
    _marker_image(img, 3)
    assert main(["detect", str(img), "--out", str(tmp_path / "out"), option, value]) == 2
    assert f"error: {option} {value}" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_aruco_detect_refuses_its_input_folder_as_out(tmp_path, capsys):
    from perception.cli import main

    _marker_image(tmp_path / "a.png", 3)
    assert main(["detect", str(tmp_path), "--out", str(tmp_path), "--overwrite"]) == 2
    assert "holds the input" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]


def test_a_folder_of_the_users_made_during_the_run_is_not_replaced(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(RunFolderError, match="not written by an eventbot command"), RunFolder(out) as r:
        _write(r.path, a="new")
        out.mkdir()
        _write(out, notes="the user's")
    assert snapshot(out) == {"notes": b"the user's"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
