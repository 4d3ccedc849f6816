"""Event-based feature tracking with the Iterative Closest Point algorithm.

The paper's pipeline (binning, Shi-Tomasi corners, Canny edges, model-point patches, data points, point-to-point ICP,
feature discard and reinitialisation) and its evaluation. Depends on numpy, SciPy, OpenCV and open3d (the paper's
reference backend); numba for the ``fast`` backend, imported when that backend is chosen (:mod:`tracker.backends`), and
for the ``events.txt`` parser (:mod:`tracker.io`), so the tracker with the reference backend runs without numba on events
held in memory; matplotlib for the figures. Of the project's packages it imports only the core, :mod:`eventbot`.
"""

from tracker.events import EVENT_DTYPE, make_events, validate_events

__all__ = ["EVENT_DTYPE", "make_events", "validate_events"]
