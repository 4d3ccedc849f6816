"""Readers of event-camera formats, checked against the real recordings and expected.json of ../shared/data."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from tracker.errors import TrackerError
from tracker.events import EVENT_DTYPE
from tracker.formats import FormatError, Recording, detect_format, read_recording, write_recording
from tracker.io import CacheWarning, DatasetError, load_events, read_dataset

REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "events_real"
needs_real = pytest.mark.skipif(
    not (REAL / "expected.json").is_file(), reason="needs ../shared/data/events_real"
)


def _expected(folder):
    return next(
        d for d in json.loads((REAL / "expected.json").read_text())["datasets"] if d["folder"] == folder
    )


def _sums(ev):
    return {
        "num_events": int(ev.size),
        "num_on": int((ev["p"] > 0).sum()),
        "num_off": int((ev["p"] < 0).sum()),
        "sum_x": int(ev["x"].astype(np.int64).sum()),
        "sum_y": int(ev["y"].astype(np.int64).sum()),
    }


def _small(n=3000, seed=0, size=(64, 48)):
    rng = np.random.default_rng(seed)
    ev = np.empty(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, 200_000, n)) * 1e-6
    ev["x"], ev["y"] = rng.integers(0, size[0], n), rng.integers(0, size[1], n)
    ev["p"] = rng.choice([-1, 1], n)
    return Recording(ev, size, t0_us=1234)


def _same_events(a, b):
    for k in "xyp":
        np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_allclose(a["t"] - a["t"][0], b["t"] - b["t"][0], atol=1e-9)


@needs_real
def test_aedat4_of_the_davis346_matches_expected_json_and_its_rpg_conversion():
    folder = REAL / "davis346_aestream"
    exp = _expected("davis346_aestream")
    rec = read_recording(folder / "davis.aedat4")
    assert rec.format == "aedat4" and rec.sensor_size == (346, 260) and rec.t0_us == exp["t0_us"]
    got = _sums(rec.events)
    assert got == {k: exp["counts"][k] for k in got}
    txt, _ = load_events(folder / "events.txt", cache=False)
    _same_events(rec.events, txt)
    # the 3 APS frames and 130 IMU samples come along, on the events' clock
    ds = read_dataset(folder, require_calib=False, cache=False)
    assert len(rec.frames) == exp["frames"] == len(ds.frames)
    for (t, img), f in zip(rec.frames, ds.frames, strict=True):
        assert abs(t - f.t) < 1e-6
        np.testing.assert_array_equal(img, f.load())
    assert rec.imu.shape == (exp["imu_samples"], 7)
    np.testing.assert_allclose(rec.imu, ds.imu, atol=2e-6)


@needs_real
@pytest.mark.parametrize(
    "folder", ["prophesee_gen3_vga_ros_event_camera", "prophesee_imx636_hd_ros_event_camera"]
)
def test_evt3_raw_written_from_the_real_prophesee_events_reads_back_to_expected_json(tmp_path, folder):
    exp = _expected(folder)
    ev, _ = load_events(REAL / folder / "events.txt", cache=False)
    raw = write_recording(tmp_path / "rec.raw", Recording(ev, tuple(exp["resolution_wh"])))
    assert detect_format(raw) == "evt3"
    rec = read_recording(raw, cache=False)
    assert rec.sensor_size == tuple(exp["resolution_wh"])
    got = _sums(rec.events)
    assert got == {k: exp["counts"][k] for k in got}
    np.testing.assert_allclose(rec.events["t"] - rec.events["t"][0], ev["t"] - ev["t"][0], atol=5e-7)


def test_evt3_vector_words_carry_runs_of_events_on_one_row():
    from tracker.formats.prophesee import decode_evt3, encode_evt3

    t = np.array([5000, 5000, 5000, 5000, 9000])
    x = np.array([10, 11, 13, 21, 3])
    y = np.array([7, 7, 7, 7, 8])
    on = np.array([1, 1, 1, 1, 0])
    words = np.frombuffer(encode_evt3(t, x, y, on), "<u2")
    assert np.count_nonzero(words >> 12 == 0x4) == 1  # one VECT_12 for x = 10, 11, 13, 21
    tt, xx, yy, pp = decode_evt3(words.tobytes(), (32, 16), "test")
    np.testing.assert_array_equal(tt, t)
    np.testing.assert_array_equal(xx, x)
    np.testing.assert_array_equal(yy, y)
    np.testing.assert_array_equal(pp, on)


@pytest.mark.parametrize("name", ["r.raw", "r.dat", "r.h5", "r.npz", "r.npy", "evt2.raw"])
def test_each_writable_format_round_trips(tmp_path, name):
    rec = _small()
    fmt = "evt2" if name.startswith("evt2") else None
    write_recording(tmp_path / name, rec, fmt)
    back = read_recording(tmp_path / name, cache=False)
    assert back.format == (fmt or detect_format(tmp_path / name))
    _same_events(back.events, rec.events)
    if not name.endswith(".npy"):
        assert back.sensor_size == rec.sensor_size


def test_hdf5_as_dsec_writes_it_with_t_offset_and_float_seconds(tmp_path):
    import h5py

    with h5py.File(tmp_path / "dsec.h5", "w") as f:
        f.create_dataset("events/t", data=np.array([0, 10, 25], np.uint32))
        f.create_dataset("events/x", data=np.array([1, 2, 3], np.uint16))
        f.create_dataset("events/y", data=np.array([4, 5, 6], np.uint16))
        f.create_dataset("events/p", data=np.array([1, 0, 1], np.uint8))
        f.create_dataset("t_offset", data=np.int64(5_000_000))
    rec = read_recording(tmp_path / "dsec.h5", cache=False)
    assert rec.t0_us == 5_000_000
    np.testing.assert_allclose(rec.events["t"], [0, 10e-6, 25e-6])
    np.testing.assert_array_equal(rec.events["p"], [1, -1, 1])
    with h5py.File(tmp_path / "sec.hdf5", "w") as f:
        for k, v in {"t": [0.5, 0.25], "x": [1, 2], "y": [1, 2], "p": [1, -1]}.items():
            f.create_dataset(f"events/{k}", data=np.array(v))
    with pytest.raises(DatasetError, match=r"sec.hdf5: event 1 goes back in time"):
        read_recording(tmp_path / "sec.hdf5", cache=False)
    assert read_recording(tmp_path / "sec.hdf5", sort=True, cache=False).repaired == 1


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bag_of_event_packets_round_trips(tmp_path, storage):
    from tracker.formats.rosbag import write_rosbag

    rec = _small(5000)
    write_rosbag(tmp_path / "bag", rec, events_per_packet=700, storage=storage)
    assert detect_format(tmp_path / "bag") == "rosbag"
    back = read_recording(tmp_path / "bag", cache=False)
    _same_events(back.events, rec.events)
    assert back.sensor_size == rec.sensor_size
    single = next((tmp_path / "bag").glob("*.db3" if storage == "sqlite3" else "*.mcap"))
    assert read_recording(single, cache=False).events.size == 5000  # the file itself, with its metadata.yaml
    alone = tmp_path / f"alone{single.suffix}"  # and without it (an .mcap written by other tools)
    alone.write_bytes(single.read_bytes())
    _same_events(read_recording(alone, cache=False).events, rec.events)


def test_ros2_bag_of_dvs_event_arrays_brings_frames_and_imu(tmp_path):
    from rosbags.rosbag2 import Writer

    from tracker.formats.rosbag import EVENT_ARRAY, typestore

    st = typestore()
    T, H, Ev, Arr = (
        st.types[n]
        for n in ("builtin_interfaces/msg/Time", "std_msgs/msg/Header", "dvs_msgs/msg/Event", EVENT_ARRAY)
    )
    Img, Imu, V3, Q = (
        st.types[n]
        for n in (
            "sensor_msgs/msg/Image",
            "sensor_msgs/msg/Imu",
            "geometry_msgs/msg/Vector3",
            "geometry_msgs/msg/Quaternion",
        )
    )
    with Writer(tmp_path / "dvs", version=9) as w:
        ce = w.add_connection("/dvs/events", EVENT_ARRAY, typestore=st)
        ci = w.add_connection("/dvs/image_raw", "sensor_msgs/msg/Image", typestore=st)
        cu = w.add_connection("/dvs/imu", "sensor_msgs/msg/Imu", typestore=st)
        evs = [Ev(x=i, y=2 * i, ts=T(sec=10, nanosec=1000 * i), polarity=bool(i % 2)) for i in range(5)]
        w.write(
            ce,
            1,
            st.serialize_cdr(
                Arr(header=H(stamp=T(sec=10, nanosec=0), frame_id="c"), height=20, width=30, events=evs),
                EVENT_ARRAY,
            ),
        )
        img = Img(
            header=H(stamp=T(sec=10, nanosec=3000), frame_id="c"),
            height=20,
            width=30,
            encoding="mono8",
            is_bigendian=0,
            step=30,
            data=np.arange(600, dtype=np.uint8),
        )
        w.write(ci, 2, st.serialize_cdr(img, "sensor_msgs/msg/Image"))
        z9 = np.zeros(9)
        imu = Imu(
            header=H(stamp=T(sec=10, nanosec=2000), frame_id="c"),
            orientation=Q(x=0, y=0, z=0, w=1),
            orientation_covariance=z9,
            angular_velocity=V3(x=0.1, y=0.2, z=0.3),
            angular_velocity_covariance=z9,
            linear_acceleration=V3(x=0, y=0, z=9.8),
            linear_acceleration_covariance=z9,
        )
        w.write(cu, 3, st.serialize_cdr(imu, "sensor_msgs/msg/Imu"))
    rec = read_recording(tmp_path / "dvs", cache=False)
    assert rec.sensor_size == (30, 20) and rec.t0_us == 10_000_000
    np.testing.assert_array_equal(rec.events["x"], np.arange(5))
    np.testing.assert_array_equal(rec.events["p"], [-1, 1, -1, 1, -1])
    np.testing.assert_allclose(rec.events["t"], np.arange(5) * 1e-6)
    assert len(rec.frames) == 1 and abs(rec.frames[0][0] - 3e-6) < 1e-9 and rec.frames[0][1][1, 0] == 30
    np.testing.assert_allclose(rec.imu, [[2e-6, 0, 0, 9.8, 0.1, 0.2, 0.3]])


def test_a_bag_without_an_event_topic_names_its_topics(tmp_path):
    from rosbags.rosbag2 import Writer

    from tracker.formats.rosbag import typestore

    st = typestore()
    with Writer(tmp_path / "b", version=9) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=st)
        w.write(c, 1, st.serialize_cdr(st.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
    with pytest.raises(FormatError, match=r"no event_camera_msgs/msg/EventPacket .*/chatter"):
        read_recording(tmp_path / "b")


def test_bad_files_get_errors_naming_them(tmp_path):
    (tmp_path / "a.xyz").write_bytes(b"1")
    with pytest.raises(FormatError, match=r"a.xyz: unknown recording extension"):
        read_recording(tmp_path / "a.xyz")
    (tmp_path / "nohead.raw").write_bytes(b"\x00\x80" * 10)
    with pytest.raises(FormatError, match=r"nohead.raw: the .raw header names no EVT encoding"):
        read_recording(tmp_path / "nohead.raw")
    (tmp_path / "odd.raw").write_bytes(b"% evt 2.0\n% end\n" + b"\x00" * 7)
    with pytest.raises(FormatError, match=r"odd.raw: EVT 2.0 data is 7 bytes"):
        read_recording(tmp_path / "odd.raw")
    (tmp_path / "bad.dat").write_bytes(b"% Version 2\n" + bytes([0x0C, 8]) + b"\x00" * 5)
    with pytest.raises(FormatError, match=r"bad.dat: the .dat events are 5 bytes"):
        read_recording(tmp_path / "bad.dat")
    (tmp_path / "bad.h5").write_bytes(b"not hdf5")
    with pytest.raises(FormatError, match=r"bad.h5: not a readable HDF5 file"):
        read_recording(tmp_path / "bad.h5")
    (tmp_path / "bad.aedat4").write_bytes(b"not aedat")
    with pytest.raises(FormatError, match=r"bad.aedat4: not a readable AEDAT 4 file"):
        read_recording(tmp_path / "bad.aedat4")
    np.save(tmp_path / "plain.npy", np.zeros(3))
    with pytest.raises(FormatError, match=r"plain.npy: expected a structured array"):
        read_recording(tmp_path / "plain.npy")
    write_recording(tmp_path / "small.h5", _small())
    with pytest.raises(TrackerError, match=r"small.h5: event \d+ at .* outside the 10x10 sensor"):
        read_recording(tmp_path / "small.h5", sensor_size=(10, 10), cache=False)


def test_decoded_events_are_cached_and_a_corrupt_cache_is_rebuilt(tmp_path):
    rec = _small()
    raw = write_recording(tmp_path / "r.raw", rec)
    first = read_recording(raw)
    npy = tmp_path / "r.raw.cache.npy"
    assert npy.is_file()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_recording(raw).sensor_size == rec.sensor_size
    npy.write_bytes(npy.read_bytes()[:50])
    with pytest.warns(CacheWarning, match="r.raw.cache.npy"):
        again = read_recording(raw)
    np.testing.assert_array_equal(again.events, first.events)


def test_load_dataset_takes_a_recording_file(tmp_path):
    from tracker.formats import load_dataset

    write_recording(tmp_path / "r.h5", _small())
    ds = load_dataset(tmp_path / "r.h5", cache=False)
    assert ds.format == "hdf5" and ds.sensor_size == (64, 48) and ds.events.size == 3000 and not ds.frames


@needs_real
def test_convert_cli_aedat4_to_rpg_and_back_to_evt3(tmp_path, capsys):
    from sim.events_cli import main

    assert main(["convert", str(REAL / "davis346_aestream" / "davis.aedat4"), str(tmp_path / "rpg")]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (summary["events"], summary["frames"], summary["imu_samples"]) == (117667, 3, 130)
    ds = read_dataset(tmp_path / "rpg", require_calib=False, cache=False)
    assert ds.events.size == 117667 and len(ds.frames) == 3 and ds.imu.shape == (130, 7)
    assert ds.t0_us == 1633953690975950
    assert main(["convert", str(tmp_path / "rpg"), str(tmp_path / "d.raw")]) == 0
    rec = read_recording(tmp_path / "d.raw", cache=False)
    _same_events(rec.events, ds.events)


def test_convert_cli_errors_are_one_line_with_status_2(tmp_path, capsys):
    from sim.events_cli import main

    (tmp_path / "x.h5").write_bytes(b"junk")
    assert main(["convert", str(tmp_path / "x.h5"), str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("eventbot-events: error: ") and "x.h5" in err and len(err.splitlines()) == 1
    write_recording(tmp_path / "ok.npz", _small())
    assert main(["convert", str(tmp_path / "ok.npz"), str(tmp_path / "o.aedat4")]) == 2
    assert "AEDAT 4 is read only" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.startswith("eventbot-events ")
