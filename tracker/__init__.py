"""Event-based feature tracking with the Iterative Closest Point algorithm.

The paper's pipeline (binning, Shi-Tomasi corners, Canny edges, model-point patches, data points, point-to-point ICP,
feature discard and reinitialisation) and its evaluation. Depends on numpy, OpenCV and open3d only.
"""

from tracker.events import EVENT_DTYPE, make_events, validate_events

__all__ = ["EVENT_DTYPE", "make_events", "validate_events"]
