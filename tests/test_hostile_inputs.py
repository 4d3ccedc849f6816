"""Every file loader, fed arbitrary bytes: a result or the project's error (EventbotError) with a bounded message.

Loaders covered: events.txt and .npy, images.txt, calib.txt, groundtruth.txt, recordings (EVT 3.0/2.0 .raw, .dat,
.aedat4, HDF5, .npz), tracker configs (YAML, JSON), world YAML, camera calibrations (ROS camera_info, OpenCV, RPG),
ArUco board, dictionary and detector-parameter files. (No loader reads detections.jsonl back.)

Property-based (hypothesis), derandomized and small so the suite stays fast and deterministic; the ``deadline``
catches a loader whose cost explodes on some input (it fails the test, it is not a timing figure). Plus the
regression cases of hostile YAML: an alias bomb, a huge file, duplicate keys, values too large to quote whole.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import cv2
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eventbot.errors import EventbotError, quote
from eventbot.yaml_loading import MAX_BYTES, load_yaml
from perception.aruco.board import load_board
from perception.aruco.detector import read_detector_parameters
from perception.aruco.dictionaries import read_dictionary_file
from perception.camera import load_camera
from sim.world_spec import load_world_spec, spec_from_dict
from tracker.config import build_config
from tracker.errors import TrackerError
from tracker.formats import aedat4, hdf5, numpy_io, prophesee, read_recording  # noqa: F401 (imported here)
from tracker.io import load_events, read_calib, read_groundtruth, read_images_txt

MAX_MESSAGE = 1000  # characters: what a one-line CLI error may be at most
# the loaders are imported above, at collection: the first example must not pay for imports in its deadline
FUZZ = settings(
    max_examples=40,
    deadline=10_000,  # ms per example: far above any loader's cost on these sizes, far below a hang
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def _outcome(loader, data: bytes, name: str):
    """Write ``data`` to a file called ``name`` in a fresh folder and load it; return the result or the error."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / name
        path.write_bytes(data)
        try:
            return loader(path)
        except EventbotError as exc:
            msg = str(exc)
            assert len(msg) < MAX_MESSAGE, msg[:300]
            assert name in msg, msg  # the message names the file
            return exc


# ------------------------------------------------------------------------------------------- text formats of tracker
def _events(path):

    return load_events(path, cache=False)


def _images(path):

    return read_images_txt(path, check_files=False)


def _calib(path):

    return read_calib(path)


def _groundtruth(path):

    return read_groundtruth(path)


NUMBER = st.one_of(
    st.integers(-(10**6), 10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-0", "1e999", "0x10", "1,5", "", "#"]),
)
NUMERIC_LINE = st.lists(NUMBER, min_size=0, max_size=9).map(lambda xs: " ".join(xs))
NUMERIC_TEXT = st.lists(st.one_of(NUMERIC_LINE, st.text(max_size=40)), max_size=30).map(
    lambda ls: "\n".join(ls).encode("utf-8", "surrogatepass")
)
BYTES = st.one_of(st.binary(max_size=3000), NUMERIC_TEXT)


@FUZZ
@given(BYTES)
def test_events_txt_gives_events_or_a_bounded_error(data):
    _outcome(_events, data, "events.txt")


@FUZZ
@given(BYTES)
def test_images_txt_gives_frames_or_a_bounded_error(data):
    _outcome(_images, data, "images.txt")


@FUZZ
@given(BYTES)
def test_calib_txt_gives_a_calibration_or_a_bounded_error(data):
    _outcome(_calib, data, "calib.txt")


@FUZZ
@given(BYTES)
def test_groundtruth_txt_gives_poses_or_a_bounded_error(data):
    _outcome(_groundtruth, data, "groundtruth.txt")


@FUZZ
@given(st.binary(max_size=3000))
def test_npy_events_give_events_or_a_bounded_error(data):

    _outcome(lambda p: load_events(p, cache=False), b"\x93NUMPY" + data, "events.npy")


@pytest.mark.parametrize("name", ["calib.txt", "groundtruth.txt", "images.txt", "events.txt"])
def test_binary_text_files_name_the_file_not_the_codec(tmp_path, name):

    loader = {
        "calib.txt": _calib,
        "groundtruth.txt": _groundtruth,
        "images.txt": _images,
        "events.txt": _events,
    }
    path = tmp_path / name
    path.write_bytes(b"1.0 2.0\n\xff\xfe\x00\x89PNG binary\n")
    with pytest.raises(TrackerError, match=rf"{name}: line \d+"):
        loader[name](path)


RECORDING_HEADERS = {
    "evt3.raw": b"% evt 3.0\n% geometry 640x480\n% end\n",
    "evt2.raw": b"% evt 2.0\n% geometry 640x480\n% end\n",
    "cd.dat": b"% Data file containing CD events.\n% Version 2\n% Width 640\n% Height 480\n% end\n\x0c\x08",
    "rec.aedat4": b"#!AER-DAT4.0\r\n",
    "rec.h5": b"\x89HDF\r\n\x1a\n",
    "rec.npz": b"PK\x03\x04",
}


@pytest.mark.parametrize("name", sorted(RECORDING_HEADERS))
@FUZZ
@given(data=st.binary(max_size=2000), with_header=st.booleans())
def test_event_recordings_give_a_recording_or_a_bounded_error(name, data, with_header):

    head = RECORDING_HEADERS[name] if with_header else b""
    _outcome(lambda p: read_recording(p, cache=False), head + data, name)


def test_a_huge_line_of_images_txt_is_quoted_short(tmp_path):
    path = tmp_path / "images.txt"
    path.write_text("0.0 " + "x" * 10**6 + " extra\n")
    with pytest.raises(EventbotError, match="images.txt: line 1") as info:
        _images(path)
    assert len(str(info.value)) < 1000


# ------------------------------------------------------------------------------------------------------ YAML files
SCALAR = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(),
    st.text(max_size=30),
    st.sampled_from(["box", "+x", "1e3"]),
)
TREE = st.recursive(
    SCALAR,
    lambda kids: st.one_of(
        st.lists(kids, max_size=6), st.dictionaries(st.text(max_size=12), kids, max_size=6)
    ),
    max_leaves=40,
)
YAML_TEXT = st.one_of(
    TREE.map(lambda t: yaml.safe_dump(t).encode()),
    st.text(alphabet="&*[]{}:-,!? \n\tab1.#|>'\"%<", max_size=300).map(str.encode),
    st.binary(max_size=2000),
)


def _world(path):

    return load_world_spec(path)


def _tracker_config(path):

    return build_config(None, path)


def _camera(path):

    return load_camera(path)


def _mutations_of_a_real_file(path: Path):
    """A shipped file's text with one key's value replaced by any tree: exercises deep validation, not just parsing."""
    doc = yaml.safe_load(path.read_text())
    keys = sorted(doc) if isinstance(doc, dict) else []
    return st.tuples(st.sampled_from(keys), TREE).map(
        lambda kv: yaml.safe_dump({**doc, kv[0]: kv[1]}).encode()
    )


WORLD_FILE = Path(__file__).resolve().parents[1] / "sim" / "worlds" / "default.yaml"


@FUZZ
@given(st.one_of(YAML_TEXT, _mutations_of_a_real_file(WORLD_FILE)))
def test_world_yaml_gives_a_world_or_a_bounded_error(data):
    _outcome(_world, data, "world.yaml")


TRACKER_YAML = {"binning": {"events_per_bin": 1000, "mode": "count"}, "icp": {"transform": "rigid"}}


@FUZZ
@given(
    st.one_of(
        YAML_TEXT,
        st.tuples(st.sampled_from(["binning", "icp", "preset", "backend"]), TREE).map(
            lambda kv: yaml.safe_dump({**TRACKER_YAML, kv[0]: kv[1]}).encode()
        ),
    )
)
def test_tracker_config_gives_a_config_or_a_bounded_error(data):
    _outcome(_tracker_config, data, "tracker.yaml")


@FUZZ
@given(st.one_of(YAML_TEXT, st.binary(max_size=500).map(lambda b: b'{"binning": ' + b + b"}")))
def test_tracker_json_config_gives_a_config_or_a_bounded_error(data):
    _outcome(_tracker_config, data, "tracker.json")


ROS_CAMERA = {
    "image_width": 640,
    "image_height": 480,
    "camera_matrix": {"rows": 3, "cols": 3, "data": [500.0, 0, 320, 0, 500, 240, 0, 0, 1]},
    "distortion_model": "plumb_bob",
    "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5},
}


@FUZZ
@given(
    st.one_of(
        YAML_TEXT,
        st.tuples(st.sampled_from(sorted(ROS_CAMERA)), TREE).map(
            lambda kv: yaml.safe_dump({**ROS_CAMERA, kv[0]: kv[1]}).encode()
        ),
    )
)
def test_ros_camera_info_gives_a_camera_or_a_bounded_error(data):
    _outcome(_camera, data, "camera.yaml")


OPENCV_CAMERA = b"""%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
"""


@FUZZ
@given(st.tuples(st.integers(0, len(OPENCV_CAMERA)), st.binary(max_size=60)))
def test_opencv_calibration_gives_a_camera_or_a_bounded_error(cut_and_junk):
    cut, junk = cut_and_junk
    _outcome(_camera, OPENCV_CAMERA[:cut] + junk + OPENCV_CAMERA[cut:], "camera.yml")


@FUZZ
@given(BYTES)
def test_rpg_calibration_as_camera_gives_a_camera_or_a_bounded_error(data):
    _outcome(_camera, data, "calib.txt")


def _detector_parameters(path):

    return read_detector_parameters(str(path), cv2.aruco.DetectorParameters())


@pytest.mark.parametrize("name", ["board.yaml", "dictionary.yml", "dictionary.json", "detector_params.yml"])
@FUZZ
@given(data=YAML_TEXT)
def test_aruco_board_dictionary_and_parameter_files_give_a_result_or_a_bounded_error(name, data):

    loader = {"board": load_board, "dictionary": read_dictionary_file, "detector": _detector_parameters}
    _outcome(loader[name.split("_")[0].split(".")[0]], data, name)


# ------------------------------------------------------------------------------------------- hostile YAML regressions
def _alias_bomb(levels: int = 9) -> str:
    """The "billion laughs" shape: each level a list of 9 aliases of the one before (9**levels values)."""
    text = 'l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    for i in range(1, levels + 1):
        text += f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]\n"
    return text


ROBOT = "robot: {start: [0, 0]}\n"


@pytest.mark.parametrize(
    "loader, name", [(_world, "bomb.yaml"), (_tracker_config, "bomb.yaml"), (_camera, "bomb.yaml")]
)
def test_an_alias_bomb_is_refused_at_once_with_a_short_message(tmp_path, loader, name):
    """A 2.5 KB file whose aliases expand to 9**9 values: refused before any value is built (it used to run for
    minutes, take gigabytes and print a 2 GB message). The clock only guards against a hang: the limit is loose."""
    path = tmp_path / name
    path.write_text(_alias_bomb() + ROBOT)
    t0 = time.perf_counter()
    with pytest.raises(EventbotError, match="alias") as info:
        loader(path)
    assert time.perf_counter() - t0 < 10
    assert len(str(info.value)) < 1000


def test_alias_bomb_used_as_a_value_is_quoted_short(tmp_path):
    """Aliases inside the limits still make large shared values: a message quoting one stays short."""
    path = tmp_path / "w.yaml"
    path.write_text(_alias_bomb(4) + ROBOT + "name: *l4\n")
    with pytest.raises(EventbotError, match="name: expected a string") as info:
        _world(path)
    assert len(str(info.value)) < 1000


def test_a_huge_world_is_refused_by_its_size_before_reading(tmp_path):
    path = tmp_path / "big.yaml"
    line = b"  - {shape: box, pose: [1.5, 2.5], size: [0.3, 0.3, 0.5]}\n"
    with open(path, "wb") as f:
        f.write(b"name: big\n" + ROBOT.encode() + b"obstacles:\n")
        f.write(line * (MAX_BYTES // len(line) + 10))
    with pytest.raises(
        EventbotError, match=r"big\.yaml: the world file is [\d,]+ bytes, more than the limit"
    ):
        _world(path)


def test_wide_aliases_under_the_size_limit_are_refused_by_count(tmp_path):
    path = tmp_path / "many.yaml"
    path.write_text("a: &a [" + ", ".join(["1"] * 1000) + "]\nb: [" + ", ".join(["*a"] * 300) + "]\n")
    with pytest.raises(EventbotError, match="more than 200,000 values"):
        _world(path)


@pytest.mark.parametrize(
    "text, line",
    [
        ("name: a\nrobot: {start: [0, 0]}\nname: b\n", 3),
        ("robot: {start: [0, 0], start: [1, 1]}\n", 1),
        ("robot:\n  start: [0, 0]\n  yaw_deg: 0\n  yaw_deg: 90\n", 4),
    ],
)
def test_a_duplicate_key_is_an_error_naming_the_key_and_line(tmp_path, text, line):
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(EventbotError, match=rf"dup\.yaml: line {line}: duplicate key '\w+'"):
        _world(path)


def test_duplicate_keys_in_tracker_and_camera_files(tmp_path):
    cfg = tmp_path / "t.yaml"
    cfg.write_text("binning:\n  events_per_bin: 100\nbinning:\n  events_per_bin: 200\n")
    with pytest.raises(EventbotError, match="line 3: duplicate key 'binning' \\(first given on line 1\\)"):
        _tracker_config(cfg)
    cam = tmp_path / "c.yaml"
    cam.write_text(yaml.safe_dump(ROS_CAMERA) + "image_width: 320\n")
    with pytest.raises(EventbotError, match="duplicate key 'image_width'"):
        _camera(cam)


def test_merge_keys_may_be_overridden(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("base: &b {x: 1, y: 2}\nthing:\n  <<: *b\n  x: 3\n")
    assert load_yaml(path) == {"base": {"x": 1, "y": 2}, "thing": {"x": 3, "y": 2}}


@pytest.mark.parametrize(
    "text, what",
    [
        ("a: &a [*a]\n", "refers to the value that contains it"),
        ("[" * 80 + "]" * 80, "nested more than 64 levels"),
        ("a: !!python/object/apply:os.system [echo]\n", "could not determine a constructor"),
        ("--- 1\n--- 2\n", "single document"),
    ],
)
def test_other_hostile_yaml_is_refused(tmp_path, text, what):
    path = tmp_path / "h.yaml"
    path.write_text(text)
    with pytest.raises(EventbotError, match=what):
        load_yaml(path)


@pytest.mark.parametrize(
    "doc, key",
    [
        ({"name": ["x" * 10**6] * 5}, "name"),
        ({"obstacles": [{"shape": "s" * 10**6, "pose": [0, 0]}]}, "shape"),
        ({"robot": {"start": list(range(10**6))}}, "start"),
    ],
)
def test_world_messages_quote_huge_values_cut_short(doc, key):

    with pytest.raises(EventbotError, match=key) as info:
        spec_from_dict({"robot": {"start": [0, 0]}, **doc})
    assert len(str(info.value)) < 1000


def test_quote_is_bounded_and_cheap_for_shared_structures():
    v: list = ["lol"] * 9
    for _ in range(9):
        v = [v] * 9  # 9**10 strings reachable, a few hundred objects
    t0 = time.perf_counter()
    text = quote(v)
    assert (
        time.perf_counter() - t0 < 5
    )  # building the whole repr takes hours; a generous guard against a hang
    assert len(text) < 300 and text.endswith("(list, 9 items)")
    assert quote("x" * 10**7).endswith("... (str, 10000000 characters)")
    assert quote([1, 2]) == "[1, 2]" and quote("abc") == "'abc'"
