"""Fixtures of the bridge and recording tests."""

from __future__ import annotations

import pytest
from ros_world import WORLD


@pytest.fixture(scope="session")
def world_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("ros_world") / "facing.yaml"
    p.write_text(WORLD)
    return p
