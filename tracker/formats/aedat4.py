"""AEDAT 4 (iniVation DV) recordings, decoded by the ``aedat`` package (MIT): events, APS frames and IMU.

Times are the file's microsecond timestamps; t = 0 is the earliest event, frame or IMU sample. IMU samples are
converted from g and deg/s to m/s^2 and rad/s. AEDAT 4 is read, not written (no permissive writer on PyPI).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tracker.formats import FormatError, Recording, from_microseconds

G = 9.80665  # m/s^2 per g


def _frame_image(frame: dict, where: str) -> np.ndarray:
    px = np.asarray(frame["pixels"])
    if px.ndim == 3:  # colour (BGR/BGRA) frames: to grey
        import cv2

        px = cv2.cvtColor(px[..., :3], cv2.COLOR_BGR2GRAY)
    if px.dtype != np.uint8:
        raise FormatError(f"{where}: frame at t={frame['t']} us has pixel type {px.dtype}, expected 8-bit")
    return px


def read_aedat4(path: Path) -> Recording:
    import aedat

    try:
        decoder = aedat.Decoder(str(path))
        streams = decoder.id_to_stream()
        events, frames, imus = [], [], []
        for packet in decoder:
            if "events" in packet:
                events.append(packet["events"])
            if "frame" in packet:
                frames.append(packet["frame"])
            if "imus" in packet:
                imus.append(packet["imus"])
    except (OSError, RuntimeError, ValueError) as exc:
        raise FormatError(f"{path}: not a readable AEDAT 4 file ({exc})") from None
    if not events:
        raise FormatError(f"{path}: the AEDAT 4 file holds no events stream")
    e = np.concatenate(events)
    imu = np.concatenate(imus) if imus else None
    starts = [int(e["t"].min())] + [int(f["t"]) for f in frames]
    if imu is not None and imu.size:
        starts.append(int(imu["t"].min()))
    t0 = min(starts)
    ev, _ = from_microseconds(e["t"].astype(np.int64), e["x"], e["y"], e["on"], t0)
    size = next(((s["width"], s["height"]) for s in streams.values() if s.get("type") == "events"), None)
    imgs = [((int(f["t"]) - t0) * 1e-6, _frame_image(f, str(path))) for f in frames]
    imu_rows = None
    if imu is not None and imu.size:
        imu_rows = np.column_stack(
            [(imu["t"].astype(np.int64) - t0) * 1e-6]
            + [imu[f"accelerometer_{a}"].astype(np.float64) * G for a in "xyz"]
            + [np.deg2rad(imu[f"gyroscope_{a}"].astype(np.float64)) for a in "xyz"]
        )
    return Recording(ev, size, imgs, imu_rows, t0)
