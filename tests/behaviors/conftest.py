import py_trees
import pytest

from behaviors.nodes import init_blackboard


@pytest.fixture(autouse=True)
def clean_blackboard():
    """py_trees' blackboard is global: start every test from the mission's initial values."""
    init_blackboard()
    yield
    py_trees.blackboard.Blackboard.clear()
