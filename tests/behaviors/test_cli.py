"""eventbot-mission argument checks: bad numbers are refused with a message naming the option."""

import pytest

from behaviors.cli import parse_args


@pytest.mark.parametrize("option", ["--max-sim-time", "--standoff", "--camera-rate", "--marker-size"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "0", "-1.5", "abc"])
def test_non_positive_or_non_finite_numbers_are_refused(option, value, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args([option, value] if not value.startswith("-") else [f"{option}={value}"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert option in err and value in err


@pytest.mark.parametrize("value", ["-1", "1.5", "x"])
def test_seed_must_be_a_non_negative_integer(value, capsys):
    with pytest.raises(SystemExit):
        parse_args([f"--seed={value}"])
    err = capsys.readouterr().err
    assert "--seed" in err and value in err


def test_good_values_pass():
    a = parse_args(
        [
            "--max-sim-time",
            "12.5",
            "--standoff",
            "0.4",
            "--camera-rate",
            "2",
            "--marker-size",
            "0.1",
            "--seed",
            "0",
        ]
    )
    assert (a.max_sim_time, a.standoff, a.camera_rate, a.marker_size, a.seed) == (12.5, 0.4, 2.0, 0.1, 0)
    assert parse_args([]).camera_rate is None and parse_args([]).marker_size is None
