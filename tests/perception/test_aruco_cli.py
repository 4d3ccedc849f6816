"""eventbot-aruco end to end: generate printable markers, detect in images, folders and videos, and bad inputs."""

import json
import re

import cv2
import numpy as np
import pytest
from PIL import Image

from perception.aruco import rotation_angle_deg, square_object_points
from perception.aruco.synthetic import render_marker_view
from perception.camera import CameraModel
from perception.cli import main

W, H = 640, 480
F = 240.0 / np.tan(np.radians(30.0))
K = np.array([[F, 0.0, (W - 1) / 2], [0.0, F, (H - 1) / 2], [0.0, 0.0, 1.0]])
SIZE = 0.15
FACING = np.diag([1.0, -1.0, -1.0])


def pose(dist, yaw_deg, x=0.0):
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.array([0.0, np.radians(yaw_deg), 0.0]))[0] @ FACING
    T[:3, 3] = [x, 0.02, dist]
    return T


def write_calib(path):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", W)
    fs.write("image_height", H)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.zeros((5, 1)))
    fs.release()


def read_jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


@pytest.fixture
def frames(tmp_path):
    """A folder of three views of markers 3, 5 and 8 at known poses."""
    folder = tmp_path / "frames"
    folder.mkdir()
    truth = {}
    for k, (mid, T) in enumerate([(3, pose(0.8, 20.0)), (5, pose(1.2, -30.0, 0.1)), (8, pose(1.6, 10.0))]):
        cv2.imwrite(
            str(folder / f"view{k}.png"), render_marker_view("DICT_ARUCO_ORIGINAL", mid, SIZE, K, T, W, H)
        )
        truth[f"view{k}.png"] = (mid, T)
    return folder, truth


def test_generate_png_and_pdf_at_true_size(tmp_path):
    out = tmp_path / "marker.png"
    assert main(["generate", "--dict", "DICT_4X4_50", "--id", "7", "--size-mm", "80", "--out", str(out)]) == 0
    png, pdf = tmp_path / "marker.png", tmp_path / "marker.pdf"
    im = Image.open(png)
    assert im.info["dpi"][0] == pytest.approx(600, abs=0.01)
    side = 80 / 25.4 * 600
    quiet = side / 6  # one module of the 6-module DICT_4X4 marker
    assert im.size[0] == im.size[1] == pytest.approx(side + 2 * quiet, abs=2)
    arr = np.asarray(im)
    q = int(quiet)
    assert arr[: q - 2].min() == 255 and arr[:, : q - 2].min() == 255  # white quiet zone
    small = cv2.resize(arr, (300, 300), interpolation=cv2.INTER_AREA)
    from perception.aruco import ArucoConfig, ArucoDetector

    assert [d.id for d in ArucoDetector(ArucoConfig("DICT_4X4_50")).detect(small)] == [7]
    # the PDF page is the marker with its quiet zone at its true width (points = mm / 25.4 * 72)
    box = re.search(rb"/MediaBox \[ *0 0 ([0-9.]+) ([0-9.]+) *\]", pdf.read_bytes())
    assert box is not None
    total_mm = 80 + 2 * 80 / 6
    assert float(box.group(1)) == pytest.approx(total_mm / 25.4 * 72, abs=0.01)


def test_generate_errors(tmp_path, capsys):
    assert (
        main(
            [
                "generate",
                "--dict",
                "DICT_4X4_50",
                "--id",
                "50",
                "--size-mm",
                "50",
                "--out",
                str(tmp_path / "m"),
            ]
        )
        == 2
    )
    assert "outside DICT_4X4_50" in capsys.readouterr().err
    assert (
        main(
            ["generate", "--dict", "DICT_NOPE", "--id", "1", "--size-mm", "50", "--out", str(tmp_path / "m")]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "unknown ArUco dictionary 'DICT_NOPE'" in err and "DICT_6X6_250" in err


def test_detect_folder_without_calibration(tmp_path, frames, capsys):
    folder, truth = frames
    out = tmp_path / "out"
    assert (
        main(
            [
                "detect",
                str(folder),
                "--dict",
                "DICT_ARUCO_ORIGINAL",
                "--marker-size",
                "0.15",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "no --calib (a pose needs a camera calibration)" in err and "--marker-size" not in err
    rows = read_jsonl(out / "detections.jsonl")
    assert sorted((r["source"].rsplit("/", 1)[-1], r["id"]) for r in rows) == sorted(
        (name, mid) for name, (mid, _) in truth.items()
    )
    assert all("tvec" not in r for r in rows)
    assert sorted(p.name for p in (out / "annotated").iterdir()) == ["view0.png", "view1.png", "view2.png"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pose"] is False and summary["detections"] == 3 and summary["note"]


def test_detect_with_calibration_gives_poses(tmp_path, frames):
    folder, truth = frames
    calib = tmp_path / "camera.yml"
    write_calib(calib)
    out = tmp_path / "out"
    files = [str(folder / name) for name in truth]
    args = ["detect", *files, "--dict", "DICT_ARUCO_ORIGINAL", "--marker-size", "0.15", "--calib", str(calib)]
    assert main([*args, "--out", str(out)]) == 0
    rows = read_jsonl(out / "detections.jsonl")
    assert len(rows) == 3
    for r in rows:
        mid, T = truth[r["source"].rsplit("/", 1)[-1]]
        assert r["id"] == mid
        T_est = np.asarray(r["T_cam_marker"])
        assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 0.01 * T[2, 3]
        assert rotation_angle_deg(T_est[:3, :3], T[:3, :3]) < 2.0
        assert len(r["corners"]) == 4 and r["reprojection_error"] < 0.5
    # annotated frame differs from the input (outline and axes drawn)
    drawn = cv2.imread(str(out / "annotated" / "view0.png"))
    assert np.count_nonzero(np.abs(drawn.astype(int) - cv2.imread(files[0]).astype(int)).sum(axis=2)) > 200


def _write_video(path, n=12):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (W, H))
    assert writer.isOpened()
    truth = []
    for i in range(n):
        T = pose(0.7 + 0.05 * i, 25.0 - 2.0 * i)
        writer.write(
            cv2.cvtColor(render_marker_view("DICT_ARUCO_ORIGINAL", 4, SIZE, K, T, W, H), cv2.COLOR_GRAY2BGR)
        )
        truth.append(T)
    writer.release()
    return truth


def test_detect_video(tmp_path):
    video = tmp_path / "walk.avi"
    truth = _write_video(video)
    calib = tmp_path / "camera.xml"
    write_calib(calib)
    out = tmp_path / "out"
    args = [
        "detect",
        str(video),
        "--dict",
        "DICT_ARUCO_ORIGINAL",
        "--marker-size",
        "0.15",
        "--calib",
        str(calib),
    ]
    assert main([*args, "--out", str(out)]) == 0
    rows = read_jsonl(out / "detections.jsonl")
    assert [r["frame"] for r in rows] == list(range(len(truth)))
    assert rows[3]["t"] == pytest.approx(0.3)
    cam = CameraModel(K)
    for r, T in zip(rows, truth):
        expected = cam.project(square_object_points(SIZE) @ T[:3, :3].T + T[:3, 3])
        assert np.abs(np.asarray(r["corners"]) - expected).max() < 1.0  # after JPEG compression
        assert np.linalg.norm(np.asarray(r["tvec"]) - T[:3, 3]) < 0.01 * T[2, 3]
    annotated = out / "annotated" / "walk.mp4"
    cap = cv2.VideoCapture(str(annotated))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == len(truth)
    cap.release()


def test_video_that_ends_early(tmp_path, capsys):
    video = tmp_path / "cut.avi"
    _write_video(video, n=12)
    data = video.read_bytes()
    video.write_bytes(data[: len(data) // 2])  # the header still announces 12 frames
    out = tmp_path / "out"
    assert main(["detect", str(video), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cut.avi: the video ended early, after" in err and "of the 12 frames" in err
    assert len(read_jsonl(out / "detections.jsonl")) >= 1  # the frames it had are kept


def test_bad_inputs(tmp_path, frames, capsys):
    folder, _ = frames
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG not really")
    assert main(["detect", str(bad), "--out", str(tmp_path / "o1")]) == 2
    assert "broken.png: cannot read the image" in capsys.readouterr().err

    assert main(["detect", str(tmp_path / "missing.png"), "--out", str(tmp_path / "o2")]) == 2
    assert "missing.png: no such file or folder" in capsys.readouterr().err

    assert main(["detect", str(folder), "--dict", "DICT_5X5_9", "--out", str(tmp_path / "o3")]) == 2
    err = capsys.readouterr().err
    assert "unknown ArUco dictionary 'DICT_5X5_9'" in err and "DICT_5X5_50" in err

    calib = tmp_path / "calib.yml"
    fs = cv2.FileStorage(str(calib), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", W)
    fs.write("image_height", H)
    fs.write("camera_matrix", K)
    fs.release()
    args = [
        "detect",
        str(folder),
        "--marker-size",
        "0.15",
        "--calib",
        str(calib),
        "--out",
        str(tmp_path / "o4"),
    ]
    assert main(args) == 2
    assert "calib.yml: missing key 'distortion_coefficients'" in capsys.readouterr().err

    small = tmp_path / "small"
    small.mkdir()
    cv2.imwrite(str(small / "a.png"), np.zeros((240, 320), np.uint8))
    write_calib(tmp_path / "cam.yml")
    args = ["detect", str(small), "--marker-size", "0.15", "--calib", str(tmp_path / "cam.yml")]
    assert main([*args, "--out", str(tmp_path / "o5")]) == 2
    err = capsys.readouterr().err
    assert "a.png: detect: the image is 320 x 240 but the camera model is 640 x 480" in err
    assert json.loads((tmp_path / "o5" / "summary.json").read_text())["failed"][0]["source"].endswith("a.png")


def test_exif_rotated_photo_is_read_as_the_sensor_wrote_it(tmp_path):
    """A phone photo 640 x 480 tagged orientation 6 (shown 480 x 640) fits a 640 x 480 calibration."""
    T = pose(1.0, 15.0)
    img = render_marker_view("DICT_ARUCO_ORIGINAL", 6, SIZE, K, T, W, H)
    exif = Image.Exif()
    exif[0x0112] = 6  # Orientation: rotate 90 CW to display
    photo = tmp_path / "phone.jpg"
    Image.fromarray(img).save(photo, exif=exif, quality=95)
    assert cv2.imread(str(photo)).shape[:2] == (W, H)  # OpenCV's default turns it
    write_calib(tmp_path / "cam.yml")
    out = tmp_path / "out"
    args = ["detect", str(photo), "--marker-size", "0.15", "--calib", str(tmp_path / "cam.yml")]
    assert main([*args, "--out", str(out)]) == 0
    (row,) = read_jsonl(out / "detections.jsonl")
    assert row["id"] == 6 and np.linalg.norm(np.asarray(row["tvec"]) - T[:3, 3]) < 0.01


def test_bad_file_in_a_folder_is_skipped_and_reported(tmp_path, frames, capsys):
    folder, truth = frames
    (folder / "broken.png").write_bytes(b"\x89PNG not really")
    out = tmp_path / "out"
    assert main(["detect", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "broken.png: cannot read the image" in err and "1 of 4 inputs failed" in err
    summary = json.loads((out / "summary.json").read_text())
    assert [f["source"].rsplit("/", 1)[-1] for f in summary["failed"]] == ["broken.png"]
    assert summary["detections"] == 3 and summary["frames"] == 3
    assert sorted(r["id"] for r in read_jsonl(out / "detections.jsonl")) == sorted(
        m for m, _ in truth.values()
    )


def test_folder_with_a_subfolder_named_like_an_image(tmp_path, frames):
    folder, truth = frames
    (folder / "sub.png").mkdir()
    out = tmp_path / "out"
    assert main(["detect", str(folder), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(p.rsplit("/", 1)[-1] for p in summary["inputs"]) == sorted(truth)
    assert summary["detections"] == 3


def test_calibration_without_marker_size_says_so(tmp_path, frames, capsys):
    folder, _ = frames
    write_calib(tmp_path / "cam.yml")
    out = tmp_path / "out"
    assert main(["detect", str(folder), "--calib", str(tmp_path / "cam.yml"), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "no --marker-size" in err and "calibration" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pose"] is False and summary["note"].startswith("no --marker-size")
    assert main(["detect", str(folder), "--out", str(tmp_path / "o2")]) == 0
    assert "no --calib" in capsys.readouterr().err
    assert "no --marker-size" in json.loads((tmp_path / "o2" / "summary.json").read_text())["note"]


def test_out_that_cannot_be_written(tmp_path, frames, capsys):
    folder, _ = frames
    taken = tmp_path / "taken"
    taken.write_text("a file, not a folder")
    assert main(["detect", str(folder), "--out", str(taken)]) == 2
    err = capsys.readouterr().err
    assert f"eventbot-aruco: error: {taken}: " in err and "Traceback" not in err
    below = taken / "marker"
    assert main(["generate", "--id", "1", "--size-mm", "50", "--out", str(below)]) == 2
    err = capsys.readouterr().err
    assert f"eventbot-aruco: error: {taken}: " in err


@pytest.mark.parametrize(
    "option, value, expected",
    [
        ("--size-mm", "inf", "--size-mm inf: expected a positive finite size"),
        ("--size-mm", "nan", "--size-mm nan: expected a positive finite size"),
        ("--size-mm", "-5", "--size-mm -5.0: expected a positive finite size"),
        ("--size-mm", "0.01", "--size-mm 0.01 at --dpi 600 is 0 px, fewer than the 7 modules"),
        ("--size-mm", "5000", "gives a PNG 151856 px wide: expected at most 30000"),
        ("--quiet-zone", "nan", "--quiet-zone nan: expected 1..10 modules"),
        ("--quiet-zone", "0.5", "--quiet-zone 0.5: expected 1..10 modules"),
        ("--dpi", "10", "--dpi 10: expected 50..4800"),
    ],
)
def test_generate_rejects_bad_sizes(tmp_path, capsys, option, value, expected):
    args = ["generate", "--id", "1", "--size-mm", "50", "--out", str(tmp_path / "m")]
    i = args.index(option) + 1 if option in args else len(args)
    args = args[:i] + [value] + args[i + 1 :] if option in args else [*args, option, value]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err
    assert not (tmp_path / "m.png").exists()
