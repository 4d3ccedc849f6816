"""ArUco / AprilTag detection and pose on real photographs (../shared/data/aruco_real, answers in expected.json)."""

import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from perception.aruco import ArucoConfig, ArucoDetector, ArucoError, rotation_angle_deg
from perception.aruco.dictionaries import DICTIONARIES, get_dictionary
from perception.camera import load_camera

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "aruco_real"
pytestmark = pytest.mark.skipif(
    not (DATA / "expected.json").is_file(), reason="real-image data set not present"
)


def entry(name: str) -> dict:
    for e in json.loads((DATA / "expected.json").read_text())["images"]:
        if Path(e["file"]).name == name:
            return e
    raise KeyError(name)


def ids(name: str, **kw) -> list[int]:
    e = entry(name)
    img = cv2.imread(str(DATA / e["file"]))
    return sorted(d.id for d in ArucoDetector(ArucoConfig(**kw)).detect(img))


@pytest.mark.parametrize(
    "name",
    [
        "cct_grid_145143.jpg",
        "cct_charuco_ios_065617780.jpg",
        "cct_custom_charuco_2.jpg",
        "dt_multiple_09.png",
    ],
)
def test_id_sets_with_the_defaults_are_the_expected_ones(name):
    e = entry(name)
    assert Counter(ids(name, dictionary=e["dictionary"])) == Counter(e["expected_ids"])


def test_blurred_charuco_ids_lie_within_the_recorded_bounds():
    e = entry("ctrs_small3.png")
    got = set(ids("ctrs_small3.png", dictionary=e["dictionary"]))
    assert set(e["expected_ids_lower_bound"]) <= got <= set(e["expected_ids_upper_bound"])


@pytest.mark.parametrize("name", ["ctrs_mid_chessboard_negative.png", "cct_chessboard_negative_0.jpg"])
def test_negatives_give_nothing_in_any_dictionary(name):
    img = cv2.imread(str(DATA / entry(name)["file"]))
    found = {d: ids(name, dictionary=d) for d in DICTIONARIES}
    assert not {d: v for d, v in found.items() if v}
    assert img is not None


def test_custom_dictionary_from_opencv_yaml_reads_the_tutorial_board():
    e = entry("ocvc_gboriginal.jpg")
    assert ids("ocvc_gboriginal.jpg", dictionary=str(DATA / e["custom_dictionary"])) == list(range(35))


def test_custom_dictionary_with_the_source_detector_parameters_reads_the_diamonds():
    e = entry("ocvc_diamondmarkers.png")
    got = ids(
        "ocvc_diamondmarkers.png",
        dictionary=str(DATA / e["custom_dictionary"]),
        detector_params=str(DATA / e["detector_params_needed"]["from_file"]),
        refinement="apriltag",
    )
    assert Counter(got) == Counter(e["expected_ids"])


def test_a_bad_dictionary_file_is_named(tmp_path):
    bad = tmp_path / "dict.yml"
    bad.write_text('%YAML:1.0\nnmarkers: 2\nmarkersize: 4\nmarker_0: "0101"\n')
    with pytest.raises(ArucoError, match="dict.yml: marker_0"):
        ArucoConfig(dictionary=str(bad))


def test_apriltag_36h11_through_the_apriltag_library_finds_the_tag_opencv_misses():
    e = entry("dt_rotation_70.png")
    assert ids("dt_rotation_70.png", dictionary=e["dictionary"], backend="opencv") == []
    assert ids("dt_rotation_70.png", dictionary=e["dictionary"]) == e["expected_ids"]


def test_apriltag_corners_are_in_opencv_order():
    e = entry("jl_tagtest.jpg")
    gray = cv2.imread(str(DATA / e["file"]), cv2.IMREAD_GRAYSCALE)
    ours = dict(
        ArucoDetector(ArucoConfig(dictionary=e["dictionary"], edge_refinement=False)).find_quads(gray)
    )
    corners, cids, _ = cv2.aruco.ArucoDetector(get_dictionary(e["dictionary"])).detectMarkers(gray)
    assert sorted(ours) == sorted(int(i) for i in cids.ravel()) == e["expected_ids"]
    for c, i in zip(corners, cids.ravel()):
        assert np.max(np.abs(ours[int(i)] - c.reshape(4, 2))) < 2.5  # same corner order, within the quad fits


def test_two_bit_border_grid_needs_and_gets_marker_border_bits_2():
    e = entry("cct_aprilgrid_2.jpg")
    assert ids("cct_aprilgrid_2.jpg", dictionary=e["dictionary"], marker_border_bits=2) == e["expected_ids"]


def _board_truth(e, board, cam, gray):
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    if isinstance(board, cv2.aruco.CharucoBoard):
        cc, ci, _, _ = cv2.aruco.CharucoDetector(board, detectorParams=params).detectBoard(gray)
        obj, img = board.matchImagePoints(cc, ci)
    else:
        c, i, _ = cv2.aruco.ArucoDetector(board.getDictionary(), params).detectMarkers(gray)
        obj, img = board.matchImagePoints(c, i)
    _, rvec, tvec = cv2.solvePnP(obj, img, cam.K, cam.dist)
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, cam.K, cam.dist, rvec, tvec)
    return cv2.Rodrigues(rvec)[0], tvec.reshape(3)


@pytest.mark.parametrize("name", ["cct_grid_145040.jpg", "cct_charuco_ios_065551594.jpg"])
def test_single_marker_poses_agree_with_the_board_pose(name):
    """One board of each type: every marker's own pose against its pose on the board (fitted to all corners)."""
    e = entry(name)
    b = e["board"]
    gray = cv2.imread(str(DATA / e["file"]), cv2.IMREAD_GRAYSCALE)
    cam = load_camera(DATA / e["calibration"])
    d = get_dictionary(e["dictionary"])
    if b["type"] == "CharucoBoard":
        board = cv2.aruco.CharucoBoard(tuple(b["size"]), b["square_length"], b["marker_length"], d)
    else:
        board = cv2.aruco.GridBoard(tuple(b["size"]), b["marker_length"], b["marker_separation"], d)
    R, t = _board_truth(e, board, cam, gray)
    recorded = cv2.Rodrigues(np.array(e["board_check"]["board_pose_rvec"]))[0]
    assert rotation_angle_deg(R, recorded) < 1.0  # the fit reproduces the recorded board pose
    truth = {}
    for mid, obj in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints()):
        c = np.asarray(obj, dtype=np.float64).reshape(4, 3)
        x, y = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0]), (c[0] - c[3]) / np.linalg.norm(c[0] - c[3])
        truth[int(mid)] = (R @ np.column_stack([x, y, np.cross(x, y)]), R @ c.mean(axis=0) + t)
    dets = ArucoDetector(ArucoConfig(dictionary=e["dictionary"], marker_size=b["marker_length"]), cam).detect(
        gray
    )
    assert len(dets) == len(e["expected_ids"])
    angles, pos = [], []
    for m in dets:
        Rg, tg = truth[m.id]
        angles.append(rotation_angle_deg(m.T_cam_marker[:3, :3], Rg))
        pos.append(100 * np.linalg.norm(m.tvec - tg) / np.linalg.norm(tg))
    assert max(angles) < 20.0  # no flip
    assert max(pos) < 1.0  # % of range
    assert np.mean(np.array(angles) <= 2.0) >= 0.9


def test_cli_custom_dictionary_apriltag_and_a_missing_input(tmp_path, capsys):
    from perception.cli import main

    e = entry("ocvc_gboriginal.jpg")
    missing = tmp_path / "nowhere.png"
    args = ["detect", str(DATA / e["file"]), str(missing), "--dict", str(DATA / e["custom_dictionary"])]
    assert main([*args, "--out", str(tmp_path / "o1"), "--no-annotate"]) == 2  # one input failed
    out, err = capsys.readouterr()
    assert "nowhere.png: no such file or folder" in err and "1 of 2 inputs failed" in err
    assert "35 markers in 1 frames" in out  # the other input was processed
    t = entry("dt_rotation_70.png")
    args = ["detect", str(DATA / t["file"]), "--dict", "DICT_APRILTAG_36h11", "--marker-size", "0.065"]
    args += ["--calib", str(DATA / t["calibration"]), "--out", str(tmp_path / "o2"), "--no-annotate"]
    assert main(args) == 0
    assert "ids [76]; poses: yes" in capsys.readouterr().out


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("--marker-size", "inf", "--marker-size inf"),
        ("--max-skew", "nan", "--max-skew nan"),
        ("--min-side", "-5", "--min-side -5"),
    ],
)
def test_cli_refuses_non_finite_or_negative_settings(tmp_path, capsys, option, value, message):
    from perception.cli import main

    img = DATA / entry("jl_tagtest.jpg")["file"]
    assert main(["detect", str(img), option, value, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"eventbot-aruco: error: {message}" in err and "Traceback" not in err


def test_cli_version(capsys):
    from perception.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.startswith("eventbot-aruco ")


def test_a_calibration_full_of_nan_is_named(tmp_path):
    calib = tmp_path / "nan_camera.yml"
    fs = cv2.FileStorage(str(calib), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", np.full((3, 3), np.nan))
    fs.write("distortion_coefficients", np.full((1, 5), np.nan))
    fs.release()
    with pytest.raises(ValueError, match=r"nan_camera.yml: .*it holds NaN"):
        load_camera(calib)


def _board_file(tmp_path, e) -> Path:
    b = e["board"]
    lines = [f"dictionary: {e['dictionary']}", f"size: [{b['size'][0]}, {b['size'][1]}]"]
    lines.append(f"marker_length: {b['marker_length']}")
    if b["type"] == "CharucoBoard":
        lines += ["type: charuco", f"square_length: {b['square_length']}"]
        lines.append(f"legacy_pattern: {'true' if b.get('legacy_pattern') else 'false'}")
    else:
        lines += ["type: grid", f"marker_separation: {b['marker_separation']}"]
    path = tmp_path / f"{b['type']}.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("name", ["cct_grid_145118.jpg", "cct_charuco_ios_065617780.jpg"])
def test_cli_board_pose_is_the_recorded_one(tmp_path, name):
    from perception.cli import main

    e = entry(name)
    board = _board_file(tmp_path, e)
    out = tmp_path / "out"
    args = ["detect", str(DATA / e["file"]), "--board", str(board), "--calib", str(DATA / e["calibration"])]
    assert main([*args, "--out", str(out), "--no-annotate"]) == 0
    lines = [json.loads(x) for x in (out / "detections.jsonl").read_text().splitlines()]
    poses = [x["board"] for x in lines if "board" in x]
    markers = [x for x in lines if "id" in x]
    assert len(poses) == 1 and len(markers) == len(e["expected_ids"])
    T = np.array(poses[0]["T_cam_board"])
    rec = e["board_check"]
    assert rotation_angle_deg(T[:3, :3], cv2.Rodrigues(np.array(rec["board_pose_rvec"]))[0]) < 0.5
    assert np.linalg.norm(T[:3, 3] - rec["board_pose_tvec_m"]) < 0.005 * np.linalg.norm(
        rec["board_pose_tvec_m"]
    )


def test_cli_calibrate_on_the_charuco_photos(tmp_path, capsys):
    from perception.cli import main

    e = [entry("cct_charuco_ios_065551594.jpg"), entry("cct_charuco_ios_065617780.jpg")]
    board = _board_file(tmp_path, e[0])
    out = tmp_path / "camera.yaml"
    assert (
        main(["calibrate", *[str(DATA / x["file"]) for x in e], "--board", str(board), "--out", str(out)])
        == 0
    )
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    rms = fs.getNode("avg_reprojection_error").real()
    fs.release()
    rec = cv2.FileStorage(str(DATA / e[0]["calibration"]), cv2.FILE_STORAGE_READ)
    recorded = rec.getNode("avg_reprojection_error").real()
    rec.release()
    assert 0 < rms <= 2 * recorded
    cam = load_camera(out)  # what --calib reads
    assert cam.size == (1024, 768) and abs(cam.fx - 790.7) < 40
    assert "2 of 2 images" in capsys.readouterr().out


def test_a_bad_board_file_is_named(tmp_path):
    from perception.aruco.board import load_board

    bad = tmp_path / "board.yaml"
    bad.write_text("type: charuco\ndictionary: DICT_4X4_100\nsize: [9, 7]\nmarker_length: 0.02\n")
    with pytest.raises(ArucoError, match="board.yaml: square_length: missing"):
        load_board(bad)
    bad.write_text(
        "type: grid\ndictionary: DICT_4X4_50\nsize: [9, 7]\nmarker_length: 0.02\nmarker_separation: 0.01\n"
    )
    with pytest.raises(ArucoError, match="63 markers from id 0 do not fit in DICT_4X4_50"):
        load_board(bad)


@pytest.mark.parametrize("name", ["dt_rotation_70.png", "dt_test_image.png", "wpi_tag1_640_480.jpg"])
def test_apriltag_contrast_floor_keeps_the_library_s_tags_and_corners(name):
    """The default region contrast floor (apriltag_min_contrast) finds the tags and corners the library finds with
    its own 5 grey levels, on the faintest real frames (a shadowed tag turned 70 deg, low light, a dark frame)."""
    e = entry(name)
    gray = cv2.imread(str(DATA / e["file"]), cv2.IMREAD_GRAYSCALE)

    def quads(**kw):
        return dict(
            ArucoDetector(ArucoConfig(dictionary=e["dictionary"], edge_refinement=False, **kw)).find_quads(
                gray
            )
        )

    floor, library = quads(), quads(apriltag_min_contrast=0.0)
    assert sorted(floor) == sorted(library) == sorted(e["expected_ids"])
    for i, c in library.items():
        assert np.max(np.abs(floor[i] - c)) < 0.05
    with pytest.raises(ArucoError, match="apriltag_min_contrast"):
        ArucoConfig(dictionary=e["dictionary"], apriltag_min_contrast=1.5)
