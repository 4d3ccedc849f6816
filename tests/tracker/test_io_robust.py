"""Robustness of the events cache and of timestamps on real streams: each test failed before its fix."""

import os
import shutil
import warnings

import numpy as np
import pytest

from tracker.config import ConfigError, build_config
from tracker.events import make_events
from tracker.io import DatasetError, load_events, read_calib, read_images_txt, write_events_txt


def _events(n=2000, seed=1):
    rng = np.random.default_rng(seed)
    return make_events(
        rng.integers(0, 240, n), rng.integers(0, 180, n), np.sort(rng.uniform(0, 1, n)), rng.integers(0, 2, n)
    )


def _cached(tmp_path):
    ev = _events()
    txt = tmp_path / "events.txt"
    write_events_txt(txt, ev)
    load_events(txt)
    npy = tmp_path / "events.txt.cache.npy"
    assert npy.is_file()
    return ev, txt, npy


@pytest.mark.parametrize("damage", ["empty", "truncated", "random"])
def test_a_corrupt_cache_is_named_discarded_and_rebuilt(tmp_path, damage):
    ev, txt, npy = _cached(tmp_path)
    data = npy.read_bytes()
    if damage == "empty":
        npy.write_bytes(b"")
    elif damage == "truncated":
        npy.write_bytes(data[: len(data) // 2])
    else:
        npy.write_bytes(np.random.default_rng(0).bytes(len(data)))
    with pytest.warns(UserWarning, match="events.txt.cache.npy"):
        back, _ = load_events(txt)
    np.testing.assert_array_equal(back["x"], ev["x"])
    np.testing.assert_allclose(back["t"], ev["t"], atol=1e-9)
    # rebuilt: the next load reads a good cache without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again, _ = load_events(txt)
    np.testing.assert_array_equal(again, back)


def test_no_cache_never_reads_the_cache(tmp_path):
    ev, txt, npy = _cached(tmp_path)
    npy.write_bytes(b"garbage")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back, _ = load_events(txt, cache=False)
    assert back.size == ev.size


def test_an_edit_that_keeps_size_and_mtime_is_not_read_stale(tmp_path):
    ev, txt, _ = _cached(tmp_path)
    st = txt.stat()
    text = bytearray(txt.read_bytes())
    i = text.index(b" 1\n", len(text) // 2)  # one polarity in the middle of the file: ON -> OFF
    text[i + 1 : i + 2] = b"0"
    txt.write_bytes(bytes(text))
    os.utime(txt, ns=(st.st_atime_ns, st.st_mtime_ns))  # as cp -p / rsync -a keep it
    assert txt.stat().st_size == st.st_size and txt.stat().st_mtime_ns == st.st_mtime_ns
    back, _ = load_events(txt)
    fresh, _ = load_events(txt, cache=False)
    np.testing.assert_array_equal(back, fresh)
    assert int((back["p"] != ev["p"]).sum()) == 1


def test_a_cp_p_copy_over_the_file_is_not_read_stale(tmp_path):
    ev, txt, _ = _cached(tmp_path)
    edited = tmp_path / "edited"
    edited.mkdir()
    e2 = ev.copy()
    e2["p"] = -e2["p"]  # same line lengths: "0" <-> "1"
    write_events_txt(edited / "events.txt", e2)
    st = txt.stat()
    os.utime(edited / "events.txt", ns=(st.st_atime_ns, st.st_mtime_ns))
    shutil.copy2(edited / "events.txt", txt)
    assert txt.stat().st_size == st.st_size and txt.stat().st_mtime_ns == st.st_mtime_ns
    back, _ = load_events(txt)
    np.testing.assert_array_equal(back["p"], e2["p"])


@pytest.mark.parametrize("bad", ["1e400", "nan", "NaN", "inf", "-1e400"])
def test_a_non_finite_event_timestamp_names_file_and_line(tmp_path, bad):
    p = tmp_path / "events.txt"
    p.write_text(f"0.1 1 2 1\n{bad} 3 4 0\n0.3 5 6 1\n")
    with pytest.raises(DatasetError, match=r"events.txt: line 2"):
        load_events(p, cache=False)


@pytest.mark.parametrize("bad", ["1e400", "nan", "inf"])
def test_a_non_finite_frame_timestamp_names_file_and_line(tmp_path, bad):
    (tmp_path / "a.png").write_bytes(b"")
    p = tmp_path / "images.txt"
    p.write_text(f"0.0 a.png\n{bad} a.png\n")
    with pytest.raises(DatasetError, match=r"images.txt: line 2: .*finite"):
        read_images_txt(p)


def test_a_non_finite_calibration_value_names_file_and_line(tmp_path):
    p = tmp_path / "calib.txt"
    p.write_text("200 nan 120 90\n")
    with pytest.raises(DatasetError, match=r"calib.txt: line 1: .*finite"):
        read_calib(p)


@pytest.mark.parametrize("d", ["1e-12", "1e-9", "0"])
def test_a_bin_duration_below_the_timestamp_resolution_is_refused(d):
    with pytest.raises(ConfigError, match="binning.duration"):
        build_config(None, None, {"binning.mode": "duration", "binning.duration": d})


def test_a_bin_duration_of_one_microsecond_is_accepted():
    assert build_config(None, None, {"binning.duration": "1e-6"}).binning.duration == 1e-6
