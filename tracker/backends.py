"""The registration backends by name (``TrackerConfig.backend``): ``open3d`` (the paper's, §3.3.2), ``numpy`` and
``fast``.

Each backend is named here once, with what the tracker needs from it: the per-feature registration (a list of
:class:`~tracker.registration.Feature` in, a list of :class:`~tracker.registration.Registration` out), the
registration of a whole :class:`~tracker.registration.FeatureBank`, and the §3.4 discard rule (:mod:`tracker.discard`)
as it runs with that backend. ``fast`` is compiled with numba, which is imported only when that backend is chosen: the
reference path runs without numba installed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from eventbot.errors import quote
from tracker import binning, discard, events, registration
from tracker.config import ConfigError
from tracker.registration import BatchRegistration, FeatureBank


class Backend(NamedTuple):
    name: str
    register: Callable  # (event_image, features, half, tracking, icp) -> list[Registration]
    register_bank: Callable  # (event_image, bank, half, tracking, icp) -> BatchRegistration
    discard_arrays: Callable  # tracker.discard.move_and_discard_arrays, or its compiled twin
    # (event_image, bank, half, tracking, icp, sensor_size) -> tracker.discard.Discarded: registration and the
    # §3.4 rule of one event frame, applied to the bank (register_bank then discard.move_and_discard, or one call)
    register_and_discard: Callable
    # the binner's image fill (tracker.binning.fill_frames) for the frames registered one by one
    fill_frames: Callable = binning.fill_frames
    # consecutive event frames of one event block registered and discarded in one call, from the events
    # (tracker.fast.run_frames), or None: the tracker calls register_and_discard frame by frame
    run_frames: Callable | None = None
    # the quick test that a chunk of events is all valid (tracker.events.validate_events' all_valid)
    events_valid: Callable = events.all_valid_numpy


def _per_feature(name: str, register: Callable) -> Backend:
    def register_bank(event_image, bank: FeatureBank, half, tracking, icp) -> BatchRegistration:
        return registration.register_bank_per_feature(event_image, bank, half, tracking, icp, register)

    return Backend(
        name, register, register_bank, discard.move_and_discard_arrays, _then_discard(register_bank)
    )


def _then_discard(register_bank: Callable, arrays: Callable = discard.move_and_discard_arrays) -> Callable:
    def register_and_discard(event_image, bank: FeatureBank, half, tracking, icp, sensor_size):
        reg = register_bank(event_image, bank, half, tracking, icp)
        return discard.move_and_discard(reg, bank, tracking, half, sensor_size, arrays)

    return register_and_discard


def _open3d() -> Backend:
    return _per_feature("open3d", registration.register_open3d)


def _numpy() -> Backend:
    return _per_feature("numpy", registration.register_numpy)


def _fast() -> Backend:
    from tracker import fast  # imports numba: only when this backend is chosen

    return Backend(
        "fast",
        fast.register_fast,
        fast.register_fast_bank,
        fast.move_and_discard_compiled,
        fast.register_and_discard_fast,
        binning.fill_frames,
        fast.run_frames,
        fast.events_valid,
    )


LOADERS: dict[str, Callable[[], Backend]] = {"open3d": _open3d, "numpy": _numpy, "fast": _fast}
NAMES = tuple(LOADERS)


def load_backend(name: str) -> Backend:
    """The backend called ``name`` (one of :data:`NAMES`)."""
    if name not in LOADERS:
        raise ConfigError(f"unknown tracker backend {quote(name)}; expected one of {list(NAMES)}")
    return LOADERS[name]()


def get_backend(name: str) -> Callable:
    """The per-feature registration: register(event_image, features, half, tracking, icp) -> list[Registration]."""
    return load_backend(name).register


def get_bank_backend(name: str) -> Callable:
    """register(event_image, bank, half, tracking, icp) -> BatchRegistration for backend ``name``."""
    return load_backend(name).register_bank
