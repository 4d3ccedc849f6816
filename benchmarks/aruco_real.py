"""ArUco / AprilTag detection and pose on real photographs, against OpenCV on the same images.

Reads a folder laid out as ``../shared/data/aruco_real`` (``expected.json``, ``images/``, ``calib/``, ``config/``;
see its README) and measures, for ``perception.aruco.ArucoDetector`` with its defaults ("ours") and for OpenCV:

- id sets with the right dictionary: images whose decoded ids equal the expected multiset (or lie within the
  recorded bounds), with the defaults and with the source's stated detector parameters; false ids (not expected, or
  outside the upper bound) with the right dictionary; detections with every other predefined dictionary (other
  sizes of the same family excepted, as the README does); detections on the negatives; on the AprilTag frames, the
  ids against the AprilTag library's own (full resolution, its own region contrast floor).
- board-image poses (every image of a board with a calibration): each marker's single-frame pose against its pose on
  the board, the board's pose fitted to all its corners (ChArUco: the chessboard corners; GridBoard: the marker
  corners, OpenCV's sub-pixel refinement) with ``solvePnP`` and ``solvePnPRefineLM``: position error (% of range),
  angle error, flips (angle error > 20 degrees).
- the robot-arm marker: the rotation between its two poses against the rotation between the arm's two poses.
- time per frame (CPU time of the thread, median of repeats) on the 640 x 480 frame with three tags (jl_tagtest):
  ours with every pose refined, ours refining one target id, OpenCV's detector with IPPE_SQUARE.

OpenCV's reference configurations: for id sets, its defaults (``DetectorParameters()``) as expected.json records
them; for poses, its best single-marker configuration: CORNER_REFINE_APRILTAG and SOLVEPNP_IPPE_SQUARE (lowest
reprojection error). Each figure is printed beside OpenCV's, with the ratio ours / OpenCV.

    .venv/bin/python benchmarks/aruco_real.py [--data ../shared/data/aruco_real] [--repeats 15] [--no-other-dicts]

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from perception.aruco import ArucoConfig, ArucoDetector, rotation_angle_deg
from perception.aruco.dictionaries import DICTIONARIES, get_dictionary
from perception.camera import CameraError, CameraModel, load_camera

DEFAULT_DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "aruco_real"
FLIP_DEG = 20.0
TIMING_IMAGE = "images/jl_tagtest.jpg"  # 640 x 480, three tag36h11 tags, a calibration


# ------------------------------------------------------------------------------------------------ the data set


def load_entries(root: Path) -> list[dict]:
    return json.loads((root / "expected.json").read_text())["images"]


def dictionary_of(e: dict, root: Path) -> str:
    """The registry name, or the path of the custom dictionary file."""
    return str(root / e["custom_dictionary"]) if e.get("custom_dictionary") else e["dictionary"]


def source_overrides(e: dict, root: Path) -> dict:
    """ArucoConfig fields for the source's stated detector parameters (detector_params_needed)."""
    need = e.get("detector_params_needed") or {}
    kw: dict = {}
    if "from_file" in need:
        kw["detector_params"] = str(root / need["from_file"])
    if need.get("cornerRefinementMethod") == cv2.aruco.CORNER_REFINE_APRILTAG:
        kw["refinement"] = "apriltag"
    if "markerBorderBits" in need:
        kw["marker_border_bits"] = int(need["markerBorderBits"])
    return kw


def opencv_params(e: dict, root: Path, needed: bool) -> cv2.aruco.DetectorParameters:
    p = cv2.aruco.DetectorParameters()
    for k, v in ((e.get("detector_params_needed") or {}) if needed else {}).items():
        if k == "from_file":
            fs = cv2.FileStorage(str(root / v), cv2.FILE_STORAGE_READ)
            p.readDetectorParameters(fs.root())
        else:
            setattr(p, k, v)
    return p


def id_verdict(e: dict, got: list[int]) -> tuple[bool, int]:
    """(exact: the expected multiset or within the bounds, number of false ids)."""
    if e.get("expected_ids") is not None:
        exp = Counter(e["expected_ids"])
        return Counter(got) == exp, sum((Counter(got) - exp).values())
    lo, hi = set(e["expected_ids_lower_bound"]), set(e["expected_ids_upper_bound"])
    return lo <= set(got) <= hi, len(set(got) - hi)


def same_family(a: str, b: str) -> bool:
    """Other sizes of one ArUco family (DICT_6X6_50 / DICT_6X6_250 ...) share their markers' first codes."""
    pa, pb = a.split("_"), b.split("_")
    return len(pa) == 3 and len(pb) == 3 and pa[1] == pb[1] and "X" in pa[1]


def calibration(path: Path) -> CameraModel:
    """The camera of a calibration file; the opencv_contrib tutorial's file has no image size (then unknown)."""
    try:
        return load_camera(path)
    except CameraError:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
        fs.release()
        return CameraModel(K, D.reshape(-1))


def gray_of(root: Path, e: dict) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(root / e["file"]), cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)


# ------------------------------------------------------------------------------------------------------ ids


def ocv_ids(gray: np.ndarray, dictionary: str, params: cv2.aruco.DetectorParameters) -> list[int]:
    _, ids, _ = cv2.aruco.ArucoDetector(get_dictionary(dictionary), params).detectMarkers(gray)
    return [] if ids is None else sorted(int(i) for i in ids.ravel())


def our_ids(gray: np.ndarray, **kw) -> list[int]:
    return sorted(d.id for d in ArucoDetector(ArucoConfig(**kw)).detect(gray))


def library_ids(gray: np.ndarray, dictionary: str) -> list[int] | None:
    """The AprilTag library's own ids (pupil-apriltags at full resolution with its own region contrast floor of 5
    grey levels, edges refined: the detector's library instance with the library's setting), kept by the detector's
    acceptance rule (bits corrected, decision margin); None for a dictionary that is no family of the library's."""
    from perception.aruco import detector as det_mod
    from perception.aruco.dictionaries import apriltag_family

    family = apriltag_family(dictionary)
    if family is None:
        return None
    lib = det_mod._apriltag_detector(family)  # one per family for the process (its destructor is unsafe)
    if lib.quad_thresh is not None:
        lib.quad_thresh.min_white_black_diff = det_mod._APRILTAG_DEFAULT_WHITE_BLACK_DIFF
    max_hamming = det_mod._APRILTAG_MAX_HAMMING.get(family, 2)
    return sorted(
        int(t.tag_id)
        for t in lib.detect(gray)
        if t.hamming <= max_hamming and t.decision_margin >= det_mod._APRILTAG_MIN_MARGIN
    )


def id_sets(root: Path, entries: list[dict], other_dicts: bool) -> dict:
    """Counts per configuration: exact id sets, false ids (right dictionary), other-dictionary detections."""
    r = Counter()
    rows = []
    for e in entries:
        g = gray_of(root, e)
        if e.get("dictionary") == "ANY":
            if other_dicts:
                for name in DICTIONARIES:
                    r["neg_ours"] += len(our_ids(g, dictionary=name))
                    r["neg_ocv"] += len(ocv_ids(g, name, cv2.aruco.DetectorParameters()))
            continue
        d = dictionary_of(e, root)
        ours, ocv = our_ids(g, dictionary=d), ocv_ids(g, d, cv2.aruco.DetectorParameters())
        (ok_o, false_o), (ok_c, false_c) = id_verdict(e, ours), id_verdict(e, ocv)
        r["images"] += 1
        r["exact_ours"] += ok_o
        r["exact_ocv"] += ok_c
        r["false_ours"] += false_o
        r["false_ocv"] += false_c
        if e.get("detector_params_needed"):
            src_o = our_ids(g, dictionary=d, **source_overrides(e, root))
            src_c = ocv_ids(g, d, opencv_params(e, root, True))
            r["src_images"] += 1
            r["src_exact_ours"] += id_verdict(e, src_o)[0]
            r["src_exact_ocv"] += id_verdict(e, src_c)[0]
            r["false_ours"] += id_verdict(e, src_o)[1]
        # where OpenCV's defaults or the source's parameters get the set, ours with its defaults should too
        r["ocv_gets"] += ok_c
        r["ocv_gets_ours_too"] += ok_c and ok_o
        rows.append((Path(e["file"]).name, len(ours), len(ocv), ok_o, ok_c))
        lib = library_ids(g, d)
        if lib is not None and e.get("marker_border_bits", 1) == 1:
            r["apriltag_images"] += 1
            r["apriltag_ours"] += len(ours)
            r["apriltag_library"] += len(lib)
            r["apriltag_same_as_library"] += Counter(ours) == Counter(lib)
        if other_dicts and not e.get("custom_dictionary"):
            for name in DICTIONARIES:
                if name.upper() == d.upper() or same_family(name, d.upper()):
                    continue
                r["other_ours"] += len(our_ids(g, dictionary=name))
                r["other_ocv"] += len(ocv_ids(g, name, cv2.aruco.DetectorParameters()))
    return {"counts": dict(r), "rows": rows}


# ----------------------------------------------------------------------------------------------------- poses


def make_board(e: dict, root: Path):
    b = e["board"]
    d = get_dictionary(dictionary_of(e, root))
    if b["type"] == "CharucoBoard":
        board = cv2.aruco.CharucoBoard(tuple(b["size"]), b["square_length"], b["marker_length"], d)
        board.setLegacyPattern(bool(b.get("legacy_pattern")))
        return board
    return cv2.aruco.GridBoard(tuple(b["size"]), b["marker_length"], b["marker_separation"], d)


def board_pose(gray: np.ndarray, board, camera: CameraModel) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, RMS px) of the board from all its corners: ChArUco chessboard corners, or GridBoard marker corners
    (OpenCV's detector, sub-pixel corners); solvePnP then solvePnPRefineLM."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    if isinstance(board, cv2.aruco.CharucoBoard):
        det = cv2.aruco.CharucoDetector(board, detectorParams=params)
        ch_corners, ch_ids, _, _ = det.detectBoard(gray)
        obj, img = board.matchImagePoints(ch_corners, ch_ids)
    else:
        corners, ids, _ = cv2.aruco.ArucoDetector(board.getDictionary(), params).detectMarkers(gray)
        obj, img = board.matchImagePoints(corners, ids)
    ok, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.dist)
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, camera.K, camera.dist, rvec, tvec)
    proj = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.dist)[0]
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img.reshape(-1, 2)) ** 2, axis=1))))
    return cv2.Rodrigues(rvec)[0], tvec.reshape(3), rms


def marker_truth(board, R: np.ndarray, t: np.ndarray) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """id -> (R_cam_marker, t_cam_marker) of every board marker from the board pose (marker frame: x from TL to TR,
    y from BL to TL, z out of the face, origin at the centre, as a single marker's)."""
    out = {}
    for mid, obj in zip(np.asarray(board.getIds()).ravel(), board.getObjPoints()):
        c = np.asarray(obj, dtype=np.float64).reshape(4, 3)
        x = c[1] - c[0]
        y = c[0] - c[3]
        x, y = x / np.linalg.norm(x), y / np.linalg.norm(y)
        M = np.column_stack([x, y, np.cross(x, y)])
        out[int(mid)] = (R @ M, R @ c.mean(axis=0) + t)
    return out


def ocv_best_poses(gray, dictionary, camera, size, params=None) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """OpenCV's best single-marker configuration: AprilTag corner refinement, IPPE_SQUARE, lowest error."""
    p = params or cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    corners, ids, _ = cv2.aruco.ArucoDetector(get_dictionary(dictionary), p).detectMarkers(gray)
    h = size / 2
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
    out = {}
    for c, i in zip(corners, [] if ids is None else ids.ravel()):
        n, rv, tv, err = cv2.solvePnPGeneric(
            obj, c.reshape(4, 1, 2), camera.K, camera.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        k = int(np.argmin(np.asarray(err).ravel()))
        out[int(i)] = (cv2.Rodrigues(rv[k])[0], np.asarray(tv[k]).reshape(3))
    return out


def pose_errors(est: dict, truth: dict) -> list[tuple[float, float]]:
    """(position error % of range, angle error deg) of every estimated marker that is on the board."""
    out = []
    for mid, (R, t) in est.items():
        if mid in truth:
            Rg, tg = truth[mid]
            out.append((100 * float(np.linalg.norm(t - tg) / np.linalg.norm(tg)), rotation_angle_deg(R, Rg)))
    return out


def board_poses(root: Path, entries: list[dict]) -> dict:
    res: dict = {"ours": [], "ocv": [], "corners": [], "boards": [], "approx_ours": [], "approx_ocv": []}
    for e in entries:
        if not (e.get("board") and e.get("calibration")):
            continue
        # a calibration the data set calls approximate (the tutorial's, 2.3 px board residual) is reported apart
        approx = "approximate" in e.get("calibration_note", "")
        g = gray_of(root, e)
        cam = calibration(root / e["calibration"])
        board = make_board(e, root)
        R, t, rms = board_pose(g, board, cam)
        truth = marker_truth(board, R, t)
        size = e["board"]["marker_length"]
        d = dictionary_of(e, root)
        ours = {
            m.id: (m.T_cam_marker[:3, :3], m.tvec)
            for m in ArucoDetector(ArucoConfig(dictionary=d, marker_size=size), cam).detect(g)
            if m.has_pose
        }
        e_o, e_c = pose_errors(ours, truth), pose_errors(ocv_best_poses(g, d, cam, size), truth)
        if (
            not approx
        ):  # ours on the four (edge-refined) corners only: is the cell-edge fit right on real prints?
            cfg = ArucoConfig(dictionary=d, marker_size=size, pose_points="corners")
            four = {
                m.id: (m.T_cam_marker[:3, :3], m.tvec)
                for m in ArucoDetector(cfg, cam).detect(g)
                if m.has_pose
            }
            res["corners"] += pose_errors(four, truth)
        res["approx_ours" if approx else "ours"] += e_o
        res["approx_ocv" if approx else "ocv"] += e_c
        res["boards"].append(
            (Path(e["file"]).name, e["board"]["type"], rms, pose_stats(e_o), pose_stats(e_c))
        )
    return res


def pose_stats(errs: list[tuple[float, float]]) -> dict:
    a = np.array(errs, dtype=np.float64).reshape(-1, 2)
    pos, ang = a[:, 0], a[:, 1]
    ok = ang <= FLIP_DEG
    return {
        "n": len(a),
        "flips": int((~ok).sum()),
        "pos_pct_median": float(np.median(pos)),
        "pos_pct_max": float(pos.max()),
        "pos_pct_max_without_flips": float(pos[ok].max()) if ok.any() else float("nan"),
        "markers_within_1pct": float(np.mean(pos <= 1.0)),
        "angle_deg_median": float(np.median(ang)),
        "angle_deg_p90": float(np.percentile(ang, 90)),
        "angles_within_2deg": float(np.mean(ang <= 2.0)),
    }


def robot_arm(root: Path, entries: list[dict]) -> dict:
    """Rotation between the marker's two poses against the rotation between the arm's two end-effector poses."""
    arm = [e for e in entries if e.get("robot_pose_file")]
    if len(arm) < 2:
        return {}
    out: dict = {}
    for who in ("ours", "ocv"):
        Rs, Re = [], []
        for e in arm:
            g, cam, size = gray_of(root, e), calibration(root / e["calibration"]), e["marker_length_m"]
            if who == "ours":
                dets = ArucoDetector(ArucoConfig(dictionary=e["dictionary"], marker_size=size), cam).detect(g)
                Rs.append(dets[0].T_cam_marker[:3, :3])
            else:
                Rs.append(next(iter(ocv_best_poses(g, e["dictionary"], cam, size).values()))[0])
            Re.append(np.asarray(json.loads((root / e["robot_pose_file"]).read_text())["end2base"])[:3, :3])
        errs = []
        for i in range(len(arm)):
            for j in range(i + 1, len(arm)):
                errs.append(abs(rotation_angle_deg(Rs[i], Rs[j]) - rotation_angle_deg(Re[i], Re[j])))
        out[who] = float(np.max(errs))
    out["pairs"] = len(arm) * (len(arm) - 1) // 2
    return out


# ------------------------------------------------------------------------------------------------------ time


def cpu_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.thread_time()
        fn()
        ts.append(time.thread_time() - t0)
    return 1e3 * float(np.median(ts))


def timing(root: Path, entries: list[dict], repeats: int) -> dict:
    cv2.setNumThreads(1)
    e = next(x for x in entries if x["file"] == TIMING_IMAGE)
    img = cv2.imread(str(root / e["file"]))
    cam, size, d = calibration(root / e["calibration"]), e["marker_length_m"], e["dictionary"]
    full = ArucoDetector(ArucoConfig(dictionary=d, marker_size=size), cam)
    target_id = (e["expected_ids"][0],)
    target = ArucoDetector(ArucoConfig(dictionary=d, marker_size=size, pose_ids=target_id), cam)
    cfg = ArucoConfig(dictionary=d, marker_size=size, pose_ids=target_id, backend="opencv")
    target_ocv_quads = ArucoDetector(cfg, cam)
    ocv_det = cv2.aruco.ArucoDetector(get_dictionary(d))
    h = size / 2
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)

    def ocv() -> None:
        corners, ids, _ = ocv_det.detectMarkers(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
        for c in corners:
            cv2.solvePnPGeneric(obj, c.reshape(4, 1, 2), cam.K, cam.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)

    def run(det):
        def f():
            det.reset()
            det.detect(img)

        return f

    return {
        "image": e["file"],
        "markers": len(e["expected_ids"]),
        "ours_all_refined_ms": cpu_ms(run(full), repeats),
        "ours_target_refined_ms": cpu_ms(run(target), repeats),
        "ours_opencv_quads_target_refined_ms": cpu_ms(run(target_ocv_quads), repeats),
        "ocv_ms": cpu_ms(ocv, repeats),
    }


# ------------------------------------------------------------------------------------------------------ main


def ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}" if b else ("1.00" if a == b else "inf")


def report_ids(c: dict) -> None:
    print("== id sets (real images, right dictionary)      ours    OpenCV  ratio")
    lines = [
        ("exact id sets, defaults", c["exact_ours"], c["exact_ocv"]),
        ("exact with the source's parameters", c.get("src_exact_ours", 0), c.get("src_exact_ocv", 0)),
        ("false ids, right dictionary", c["false_ours"], c["false_ocv"]),
        ("detections, other dictionaries", c.get("other_ours", 0), c.get("other_ocv", 0)),
        ("detections on the negatives (all dicts)", c.get("neg_ours", 0), c.get("neg_ocv", 0)),
    ]
    for name, a, b in lines:
        print(f"{name:46s} {a:6d}  {b:8d}  {ratio(a, b)}")
    print(
        f"OpenCV's defaults get {c['ocv_gets']} of {c['images']} id sets; ours gets {c['ocv_gets_ours_too']} of those"
    )
    print(
        f"AprilTag frames ({c.get('apriltag_images', 0)}): tags ours {c.get('apriltag_ours', 0)}, the AprilTag library "
        f"at its own settings (full resolution) {c.get('apriltag_library', 0)}; the same ids on "
        f"{c.get('apriltag_same_as_library', 0)} of {c.get('apriltag_images', 0)}"
    )


def report(ids: dict, poses: dict, arm: dict, t: dict) -> dict:
    c = ids["counts"]
    report_ids(c)
    so, sc, s4 = pose_stats(poses["ours"]), pose_stats(poses["ocv"]), pose_stats(poses["corners"])
    print("== board-image poses, real calibrations (each marker vs the board's pose)")
    print(f"{'':46s} {'ours':>8s}  {'OpenCV':>8s}  ratio  {'ours, 4 corners':>15s}")
    for k in (
        "n",
        "flips",
        "pos_pct_median",
        "pos_pct_max",
        "pos_pct_max_without_flips",
        "markers_within_1pct",
        "angle_deg_median",
        "angle_deg_p90",
        "angles_within_2deg",
    ):
        print(f"{k:46s} {so[k]:8.3f}  {sc[k]:8.3f}  {ratio(so[k], sc[k]):5s}  {s4[k]:15.3f}")
    for b in poses["boards"]:
        print(
            f"   {b[0]} ({b[1]}, board-pose RMS {b[2]:.2f} px): {b[3]['n']} markers; ours / OpenCV: flips "
            f"{b[3]['flips']} / {b[4]['flips']}, position max {b[3]['pos_pct_max']:.2f} / {b[4]['pos_pct_max']:.2f} %, "
            f"angles within 2 deg {b[3]['angles_within_2deg']:.2f} / {b[4]['angles_within_2deg']:.2f}"
        )
    if poses["approx_ours"]:
        ao, ac = pose_stats(poses["approx_ours"]), pose_stats(poses["approx_ocv"])
        print(
            f"   approximate calibration (apart): flips {ao['flips']} / {ac['flips']}, position median "
            f"{ao['pos_pct_median']:.2f} / {ac['pos_pct_median']:.2f} %, angles within 2 deg "
            f"{ao['angles_within_2deg']:.2f} / {ac['angles_within_2deg']:.2f}"
        )
    if arm:
        print(
            f"== robot arm: |marker rotation - arm rotation| deg ({arm['pairs']} pair): ours {arm['ours']:.3f}, "
            f"OpenCV best {arm['ocv']:.3f}, ratio {ratio(arm['ours'], arm['ocv'])}"
        )
    print(f"== time, {t['image']} ({t['markers']} markers), CPU ms per frame    ours   OpenCV+IPPE  ratio")
    for k, what in (
        ("ours_all_refined_ms", "defaults (AprilTag library), every pose refined"),
        ("ours_target_refined_ms", "defaults, one target id refined"),
        ("ours_opencv_quads_target_refined_ms", "OpenCV quads, one target id refined"),
    ):
        print(f"{what:52s} {t[k]:6.1f}  {t['ocv_ms']:8.1f}  {ratio(t[k], t['ocv_ms'])}")
    targets = {
        "id_sets_where_opencv_gets_them": c["ocv_gets_ours_too"] == c["ocv_gets"],
        "no_false_ids_right_dictionary": c["false_ours"] == 0,
        "negatives_empty": c.get("neg_ours", 0) == 0,
        "apriltag_ids_as_the_library": c.get("apriltag_same_as_library", 0) == c.get("apriltag_images", 0),
        "board_pose_no_flips": so["flips"] == 0,
        "board_pose_position_within_1pct_every_marker": so["pos_pct_max"] <= 1.0,
        "board_pose_90pct_angles_within_2deg": so["angles_within_2deg"] >= 0.9,
        "le_10ms_three_markers_target_refined": t["ours_target_refined_ms"] <= 10.0,
        "le_10ms_three_markers_opencv_quads_target_refined": t["ours_opencv_quads_target_refined_ms"] <= 10.0,
        "le_10ms_three_markers_all_refined": t["ours_all_refined_ms"] <= 10.0,
    }
    print("targets:", ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in targets.items()))
    return {
        "ids": c,
        "poses_ours": so,
        "poses_opencv_best": sc,
        "poses_ours_four_corners": s4,
        "robot_arm": arm,
        "time": t,
        "targets": targets,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--data", default=str(DEFAULT_DATA), help="folder with expected.json, images/, calib/, config/"
    )
    ap.add_argument("--repeats", type=int, default=15, help="timing repeats per configuration")
    ap.add_argument(
        "--no-other-dicts", action="store_true", help="skip the other-dictionary and negative runs"
    )
    args = ap.parse_args()
    root = Path(args.data).resolve()
    entries = load_entries(root)
    ids = id_sets(root, entries, not args.no_other_dicts)
    poses = board_poses(root, entries)
    arm = robot_arm(root, entries)
    t = timing(root, entries, args.repeats)
    print(json.dumps(report(ids, poses, arm, t)))


if __name__ == "__main__":
    main()
