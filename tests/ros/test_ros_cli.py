"""eventbot-ros without the extra, argument errors, and where rclpy may be imported."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from behaviors.ros import cli

ROOT = Path(__file__).resolve().parents[2]


def test_without_the_extra_it_says_how_to_install(monkeypatch, capsys):
    monkeypatch.setattr(cli, "available", lambda: False)
    assert cli.main(["sim", "--max-sim-time", "1"]) == 1
    assert 'pip install -e ".[ros]"' in capsys.readouterr().err
    assert cli.main(["aruco"]) == 1


@pytest.mark.parametrize("argv", [["sim", "--camera-size", "0x3"], ["sim", "--camera-size", "big"], ["nope"]])
def test_bad_arguments(argv):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2


def test_bad_config_is_an_error(monkeypatch, capsys):
    monkeypatch.setattr(cli, "available", lambda: True)
    assert cli.main(["sim", "--rate", "-1"]) == 2
    assert "real_time_factor" in capsys.readouterr().err


def test_rclpy_only_inside_the_ros_adapters():
    pattern = re.compile(r"^\s*(import rclpy|from rclpy)", re.M)
    offenders = []
    for pkg in ("tracker", "sim", "perception", "behaviors"):
        for f in (ROOT / pkg).rglob("*.py"):
            if "ros" not in f.relative_to(ROOT).parts[1:-1] and pattern.search(f.read_text()):
                offenders.append(str(f.relative_to(ROOT)))
    assert offenders == []


def test_recording_and_the_sim_session_work_without_rclpy():
    code = (
        "import sys; sys.modules['rclpy'] = None\n"
        "import perception.messages, perception.ros, behaviors.ros.sim_bridge, behaviors.session\n"
        "assert perception.ros.available() is False\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


@pytest.mark.parametrize(
    "argv, said",
    [
        (["aruco", "--marker-size", "-1"], "marker_size must be positive"),
        (["aruco", "--marker-size", "0"], "marker_size must be positive"),
        (["aruco", "--dict", "DICT_NOPE"], "unknown ArUco dictionary 'DICT_NOPE'"),
    ],
)
def test_bad_aruco_parameters_are_usage_errors(monkeypatch, capsys, argv, said):
    monkeypatch.setattr(cli, "available", lambda: True)  # rejected before any ROS import or rclpy.init
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("eventbot-ros: error: ") and said in err
    assert "Traceback" not in err


@pytest.mark.parametrize("attempt", range(3))
def test_sigterm_ends_the_sim_node_cleanly(tmp_path, attempt):
    """SIGTERM (what ros2 launch and container runtimes send) while the node steps and publishes: status 0,
    no traceback, and its recording closed (readable)."""
    import os
    import signal
    import time

    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(20 + (os.getpid() + attempt) % 70),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )
    rec = tmp_path / "run.mcap"
    cmd = [sys.executable, "-m", "behaviors.ros.cli", "sim", "--rate", "0", "--camera-size", "160x120",
           "--record", str(rec)]  # fmt: skip
    proc = subprocess.Popen(
        cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        for line in proc.stdout:
            if line.startswith("eventbot-ros sim:"):  # stepping from now on
                break
        time.sleep(0.5 + 0.3 * attempt)
        proc.send_signal(signal.SIGTERM)
        out = proc.communicate(timeout=60)[0]
    finally:
        proc.kill()
    assert proc.returncode == 0, out
    assert "Traceback" not in out and "RCLError" not in out, out
    assert "terminated at t =" in out
    assert rec.stat().st_size > 0
