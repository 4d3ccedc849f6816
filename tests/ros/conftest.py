"""Fixtures of the bridge and recording tests, and the switch that makes their skips failures.

The modules here skip themselves (``pytest.importorskip``) when the [ros] extra is not installed. With
``EVENTBOT_REQUIRE_ROS=1`` in the environment (``make test``) a skip in this directory, at collection or at run
time, is reported as a failure instead: a broken extra must not pass silently.
"""

from __future__ import annotations

import os

import pytest
from ros_world import WORLD

REQUIRE_ROS = os.environ.get("EVENTBOT_REQUIRE_ROS", "") == "1"


def _as_failure(report) -> None:
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    report.outcome = "failed"
    report.longrepr = f"skipped, but EVENTBOT_REQUIRE_ROS=1 requires the ROS tests to run: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    report = outcome.get_result()
    if REQUIRE_ROS and report.skipped:
        _as_failure(report)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if REQUIRE_ROS and report.skipped and not hasattr(report, "wasxfail"):
        _as_failure(report)


@pytest.fixture(scope="session")
def world_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("ros_world") / "facing.yaml"
    p.write_text(WORLD)
    return p
