"""The mission's root config: files and --set like the tracker's, unknown keys named, the resolved config replays."""

from __future__ import annotations

import json

import pytest

from behaviors.cli import mission_config, parse_args
from behaviors.config import MissionConfig, MissionError, load_mission_config
from eventbot.configs import to_dict


def test_set_and_flags_override_the_file_in_that_order(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("seed: 4\ntree:\n  standoff: 0.7\ncamera:\n  profile: real-robot\n  size: [320, 240]\n")
    cfg = mission_config(parse_args(["--config", str(f), "--set", "tree.standoff=0.6", "--seed", "9"]))
    assert (cfg.seed, cfg.tree.standoff, cfg.camera.profile, cfg.camera.size) == (
        9,
        0.6,
        "real-robot",
        (320, 240),
    )
    assert cfg.world.source == "default" and cfg.max_sim_time == 300.0  # untouched keys keep their defaults


@pytest.mark.parametrize(
    "overrides, said",
    [
        ({"tree.standof": "0.4"}, "'tree.standof'"),
        ({"wrld.source": "random"}, "'wrld'"),
        ({"seed": "-3"}, "seed must be >= 0"),
        ({"camera.size": "0x240"}, "camera.size"),
        ({"target.marker_size": "inf"}, "target.marker_size"),
        ({"max_sim_time": "nan"}, "max_sim_time"),
    ],
)
def test_bad_keys_and_values_are_errors_naming_them(overrides, said):
    with pytest.raises(MissionError, match=said.replace("(", r"\(")):
        load_mission_config(None, overrides)


def test_the_written_config_loads_back_to_the_same_config(tmp_path):
    cfg = MissionConfig(seed=3).with_overrides(
        {"world.source": "random", "camera.size": "160x120", "target.id": 5, "output.record": "r.mcap"}
    )
    f = tmp_path / "config.json"
    f.write_text(json.dumps(to_dict(cfg)))
    assert load_mission_config(f) == cfg


def test_a_task_needs_a_budget():
    with pytest.raises(MissionError, match="time budget"):
        MissionConfig(max_sim_time=None)
    assert MissionConfig(task=False, max_sim_time=None).max_sim_time is None


def test_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        parse_args(["--help"])
    out = capsys.readouterr().out
    assert "(default: 300.0)" in out and "(default: 0.5)" in out


def test_a_bad_value_found_while_building_is_a_usage_error(tmp_path, capsys):
    from behaviors.cli import main

    assert main(["--set", "camera.profile=nope", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("eventbot-mission: error:") and "unknown camera profile 'nope'" in err
    assert not (tmp_path / "x").exists()


def test_a_bad_value_in_a_file_names_the_file(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("seed: -2\n")
    with pytest.raises(MissionError, match=r"m\.yaml: seed must be >= 0"):
        load_mission_config(f)
