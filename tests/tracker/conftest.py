import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from synthetic import moving_rects  # noqa: E402


@pytest.fixture(scope="session")
def rects_40_20():
    """Rectangles moving at (40, 20) px/s for 0.4 s: events, frames, true shift."""
    return moving_rects(velocity=(40.0, 20.0), duration=0.4)
