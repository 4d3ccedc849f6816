"""eventbot-sim: --version and the error contract (project errors exit 2 with one line; bugs propagate)."""

import pytest

from eventbot import __version__
from sim.cli import main
from sim.errors import SimError


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"eventbot-sim {__version__}"


def _boom(exc):
    def f(*args, **kwargs):
        raise exc

    return f


@pytest.mark.parametrize("bug", [RuntimeError("a bug"), ValueError("a bug inside numpy")])
def test_a_bug_propagates_instead_of_exit_2(tmp_path, monkeypatch, bug):
    monkeypatch.setattr("sim.world.random_world_spec", _boom(bug))
    with pytest.raises(type(bug), match=str(bug)):
        main(["--world", "random", "--out", str(tmp_path / "o"), "--quiet"])


def test_a_project_error_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("sim.world.random_world_spec", _boom(SimError("world: no room for the robot")))
    assert main(["--world", "random", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert capsys.readouterr().err == "eventbot-sim: error: world: no room for the robot\n"
