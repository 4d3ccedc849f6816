import numpy as np
import pytest

from tracker.events import EventFormatError, make_events, validate_events
from tracker.io import (
    Calibration,
    DatasetError,
    load_events,
    parse_events_txt,
    read_calib,
    read_dataset,
    read_groundtruth,
    read_images_txt,
    write_dataset,
    write_events_txt,
)
from tracker.tracks import read_tracks, write_tracks


def _events(n=5000, seed=0):
    rng = np.random.default_rng(seed)
    return make_events(
        rng.integers(0, 240, n), rng.integers(0, 180, n), np.sort(rng.uniform(0, 2, n)), rng.integers(0, 2, n)
    )


def test_events_text_round_trip(tmp_path):
    ev = _events()
    write_events_txt(tmp_path / "events.txt", ev)
    back, repaired = parse_events_txt(tmp_path / "events.txt", (240, 180))
    assert repaired == 0
    np.testing.assert_array_equal(back["x"], ev["x"])
    np.testing.assert_array_equal(back["y"], ev["y"])
    np.testing.assert_array_equal(back["p"], ev["p"])
    np.testing.assert_allclose(back["t"], ev["t"], atol=1e-9)


def test_parser_reads_lines_split_across_chunks(tmp_path, monkeypatch):
    import tracker.io as tio

    ev = _events(3000)
    write_events_txt(tmp_path / "events.txt", ev)
    monkeypatch.setattr(tio, "CHUNK_BYTES", 257)  # lines straddle every chunk boundary
    back, _ = tio.parse_events_txt(tmp_path / "events.txt")
    np.testing.assert_array_equal(back["x"], ev["x"])
    np.testing.assert_allclose(back["t"], ev["t"], atol=1e-9)


def test_binary_cache_is_written_used_and_invalidated(tmp_path):
    ev = _events()
    txt = tmp_path / "events.txt"
    write_events_txt(txt, ev)
    first, _ = load_events(txt)
    assert (tmp_path / "events.txt.cache.npy").is_file()
    cached, _ = load_events(txt)
    np.testing.assert_array_equal(first, cached)
    # a changed text file is parsed again, not served from the stale cache
    write_events_txt(txt, ev[:100])
    again, _ = load_events(txt)
    assert again.size == 100


def test_dataset_round_trip(tmp_path):
    ev = _events()
    frames = [(0.0, np.full((180, 240), 10, np.uint8)), (0.05, np.full((180, 240), 20, np.uint8))]
    calib = Calibration(199.1, 198.7, 120.2, 90.3, (-0.3, 0.1, 0.001, -0.002, 0.0))
    gt = np.array([[0.0, 1, 2, 3, 0, 0, 0, 1], [0.1, 1.1, 2, 3, 0, 0, 0, 1]])
    write_dataset(tmp_path, ev, frames, calib, gt)
    ds = read_dataset(tmp_path)
    assert ds.sensor_size == (240, 180)
    assert ds.events.size == ev.size
    assert [f.t for f in ds.frames] == [0.0, 0.05]
    assert ds.frames[1].load()[0, 0] == 20
    np.testing.assert_allclose(ds.calib.K, calib.K)
    np.testing.assert_allclose(ds.calib.D, calib.D)
    np.testing.assert_allclose(ds.groundtruth, gt)


def test_tracks_round_trip(tmp_path):
    tr = np.array([[3, 0.2, 10.5, 20.25], [1, 0.1, 1.0, 2.0], [1, 0.0, 0.5, 1.5]])
    write_tracks(tmp_path / "tracks.txt", tr)
    back = read_tracks(tmp_path / "tracks.txt")
    np.testing.assert_allclose(back, tr[[2, 1, 0]])


@pytest.mark.parametrize(
    "text,line,what",
    [
        ("0.1 1 2 1\n0.2 3 4\n", 2, "expected 4 columns"),
        ("0.1 1 2 1\n0.2 3 x 1\n", 2, "not a number"),
        ("-0.1 1 2 1\n", 1, "negative"),
        ("0.2 1 2 1\n0.1 3 4 0\n", 2, "backwards"),
        ("0.1 1 2 1\n0.2 300 4 0\n", 2, "outside the 240x180 sensor"),
        ("0.1 1 2 1\n0.2 3 4 7\n", 2, "polarity"),
        ("0.1 1.5 2 1\n", 1, "x or y"),
        ("0.1 1 2 1 9\n", 1, "expected 4 columns"),
    ],
)
def test_malformed_event_lines_name_file_and_line(tmp_path, text, line, what):
    p = tmp_path / "events.txt"
    p.write_text(text)
    with pytest.raises(DatasetError) as exc:
        parse_events_txt(p, (240, 180))
    msg = str(exc.value)
    assert str(p) in msg and f"line {line}:" in msg and what in msg


def test_out_of_order_events_are_sorted_and_counted_on_request(tmp_path):
    p = tmp_path / "events.txt"
    p.write_text("0.1 1 2 1\n0.3 2 2 1\n0.2 3 2 0\n0.4 4 2 1\n")
    ev, repaired = parse_events_txt(p, sort=True)
    assert repaired == 1
    assert list(ev["x"]) == [1, 3, 2, 4]


def test_empty_and_missing_files(tmp_path):
    (tmp_path / "events.txt").write_text("")
    with pytest.raises(DatasetError, match="empty"):
        parse_events_txt(tmp_path / "events.txt")
    (tmp_path / "events.txt").write_text("\n\n")
    with pytest.raises(DatasetError, match="no events"):
        parse_events_txt(tmp_path / "events.txt")
    with pytest.raises(DatasetError, match="calibration file not found"):
        read_calib(tmp_path / "calib.txt")
    (tmp_path / "calib.txt").write_text("200 200 120\n")
    with pytest.raises(DatasetError, match="line 1: expected 4"):
        read_calib(tmp_path / "calib.txt")


def test_missing_image_and_missing_calib_in_a_dataset(tmp_path):
    write_dataset(tmp_path, _events(100), [(0.0, np.zeros((180, 240), np.uint8))])
    (tmp_path / "images" / "frame_00000000.png").unlink()
    with pytest.raises(DatasetError, match=r"images.txt: line 1: the image file .* is missing"):
        read_images_txt(tmp_path / "images.txt")
    write_dataset(tmp_path, _events(100), [(0.0, np.zeros((180, 240), np.uint8))])
    with pytest.raises(DatasetError, match="calib.txt: calibration file not found"):
        read_dataset(tmp_path)


def test_groundtruth_with_wrong_columns(tmp_path):
    (tmp_path / "groundtruth.txt").write_text("0 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 1\n")
    with pytest.raises(DatasetError, match="line 2: expected 8 columns"):
        read_groundtruth(tmp_path / "groundtruth.txt")


def test_validate_events_rejects_wrong_dtype_and_unsorted():
    with pytest.raises(EventFormatError, match="dtype"):
        validate_events(np.zeros(3))
    ev = make_events([0, 1], [0, 0], [0.2, 0.1], [1, 1])
    with pytest.raises(EventFormatError, match="backwards at event 1"):
        validate_events(ev)
