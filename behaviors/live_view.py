"""The mission live in the browser (``eventbot-mission --view``) and as a recording: Rerun's web viewer.

:class:`LiveView` logs the run into a Rerun recording (rerun-sdk, MIT OR Apache-2.0) on the ``sim_time``
timeline: it hosts Rerun's gRPC data server (127.0.0.1, a free port) and the web viewer the wheel ships (no
download at run time, no ROS), and writes the same stream as ``mission.rrd`` in the run folder, which the viewer
opens afterwards (``rerun RUN/mission.rrd``). A browser that connects late gets the whole run (the server buffers
it). Entities (the map's 2-D view is in map-image pixels: one cell a pixel, x right, y up the image):

- ``map/grid`` (the occupancy grid, frontier cells cyan), ``map/robot`` (SLAM pose), ``map/robot_truth``,
  ``map/trajectory``, ``map/scan`` (lidar points at the SLAM pose), ``map/path``, ``map/frontier``, ``map/goal``,
  ``map/marker`` (the estimate), ``map/marker_truth``;
- ``camera/image`` (JPEG), ``camera/image/detections`` (outlines with ids);
- ``events/image`` (ON blue, OFF red) and ``events/image/tracks`` with ``--event-camera``;
- ``tree`` (the tree with statuses, as text), ``mission/status`` (sim time and the active branch, a log line at
  every change of branch).

Poses, the scan and camera images go out every ``POSE_PERIOD`` / ``CAMERA_PERIOD`` (0.2 s) of sim time, the grid
at the session's ``output.map_period`` and the trajectories every ``TRAJECTORY_PERIOD`` (1 s).
"""

from __future__ import annotations

import math
import socket
import time
import urllib.parse
from collections.abc import Callable
from pathlib import Path

import numpy as np

from behaviors.errors import BehaviorsError
from behaviors.watch import MapFrame, WatchSink, grid_rgb, mission_state, scan_world
from perception.messages import event_frame

TIMELINE = "sim_time"
CAMERA_PERIOD = 0.2  # s of sim time between camera images sent (the camera's 30 Hz would be ~4 MB/s)
POSE_PERIOD = 0.2  # s of sim time between robot poses and lidar scans sent (every other tick)
TRAJECTORY_PERIOD = 1.0  # s of sim time between trajectory updates (the whole line each time)


class LiveViewError(BehaviorsError):
    """The live view cannot start (its port is taken, the viewer is missing)."""


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _blueprint(events: bool):
    import rerun.blueprint as rrb

    right = [rrb.Spatial2DView(origin="camera", name="camera")]
    if events:
        right.append(rrb.Spatial2DView(origin="events", name="event camera"))
    right.append(rrb.TextDocumentView(origin="tree", name="tree"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="map", name="map"),
                rrb.TextLogView(origin="mission", name="mission"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(*right),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class LiveView(WatchSink):
    """Logs the run to Rerun: served live (``serve``: the web viewer on ``port``, 0 for a free one) and/or
    saved to ``rrd`` (a path or None). :attr:`url` is the page to open; ``hold`` s of wall time after the run
    the servers stay up (``math.inf``: until Ctrl-C)."""

    def __init__(
        self,
        rrd: str | Path | None = None,
        serve: bool = True,
        port: int = 9090,
        hold: float = 0.0,
        events: bool = False,
        say: Callable[[str], None] | None = None,
    ):
        super().__init__()
        import rerun as rr

        self.rr = rr
        self.say = say or (lambda s: None)
        self.hold = float(hold) if serve else 0.0
        self.rrd = None if rrd is None else Path(rrd)
        self.rec = rr.RecordingStream("eventbot_mission")
        sinks = [rr.FileSink(str(self.rrd))] if self.rrd is not None else []
        self.url = self.grpc_uri = None
        if serve:
            server = rr.GrpcServerSink(bind_ip="127.0.0.1", port=free_port())
            sinks.append(server)
        self.rec.set_sinks(*sinks, default_blueprint=_blueprint(events))
        if serve:
            self.grpc_uri = server.uri
            self.url = self._serve_viewer(port)
        self._style()
        self._map: MapFrame | None = None
        self._next_camera = self._next_traj = self._next_pose = 0.0
        self._camera_sent = self._events_sent = self._features_sent = None
        self._branch = None
        self._t0 = 0.0
        self._closed = False

    def _serve_viewer(self, port: int) -> str:
        port = port or free_port()
        try:
            self.rr.serve_web_viewer(web_port=port, open_browser=False, connect_to=self.grpc_uri)
        except RuntimeError as exc:
            self.rec.disconnect()
            raise LiveViewError(f"live view: cannot serve the web viewer on port {port} ({exc})") from exc
        url = f"http://127.0.0.1:{port}/?url={urllib.parse.quote(self.grpc_uri, safe='')}"
        self.say(f"live view: {url}")
        return url

    # ------------------------------------------------------------------------------------------ per tick
    def write_map(self, grid, t: float, T_map_odom=None) -> None:
        """The grid, whenever the session hands it over (``output.map_period``)."""
        rr, rec = self.rr, self.rec
        self._map = MapFrame(grid)
        rec.set_time(TIMELINE, duration=self._t(t))
        rec.log("map/grid", rr.Image(np.ascontiguousarray(grid_rgb(grid)), draw_order=-10.0))

    def write_static_tf(self, T_base_cam, T_base_lidar, t: float = 0.0, T_base_events=None) -> None:
        self._t0 = float(t)  # the session hands over its mounts at its start

    def _t(self, t: float) -> float:
        return max(0.0, float(t) - self._t0)

    def on_tick(self, session) -> None:
        rr, rec = self.rr, self.rec
        s = mission_state(session)
        rec.set_time(TIMELINE, duration=s.t)
        if self._map is None:
            self._map = MapFrame(session.grid)
        if s.t + 1e-9 >= self._next_pose or session.done:
            self._next_pose = s.t + POSE_PERIOD
            self._log_pose(s, session)
        if s.branch != self._branch:
            self._branch = s.branch
            rec.log("mission/status", rr.TextLog(f"t = {s.t:.1f} s  {s.branch}"))
        if s.t + 1e-9 >= self._next_traj or session.done:
            self._next_traj = s.t + TRAJECTORY_PERIOD
            self._log_plan(s, session)
        if s.t + 1e-9 >= self._next_camera:
            self._next_camera = s.t + CAMERA_PERIOD
            self._log_camera()
        self._log_events()
        if self.tree_text:
            rec.log("tree", rr.TextDocument(self.tree_text))
            self.tree_text = ""

    def _style(self) -> None:
        """Colours and sizes once, as static components: a pose or scan then logs its positions alone (the
        colour conversion was half the cost of a tick's logging)."""
        rr, rec = self.rr, self.rec
        for name, color in (("map/robot", (230, 140, 40)), ("map/robot_truth", (60, 180, 60))):
            rec.log(name, rr.Arrows2D.from_fields(colors=[color], radii=1.5), static=True)
        rec.log("map/scan", rr.Points2D.from_fields(colors=[(255, 140, 0)], radii=0.8), static=True)

    def _log_pose(self, s, session) -> None:
        rr, rec, m = self.rr, self.rec, self._map
        for name, pose in (("map/robot", s.pose), ("map/robot_truth", s.gt_pose)):
            if pose is not None:
                c, tip = m.pixels(
                    [pose[:2], pose[:2] + 0.35 * np.array([math.cos(pose[2]), math.sin(pose[2])])]
                )
                rec.log(name, rr.Arrows2D.from_fields(origins=[c], vectors=[tip - c]))
        if self.scan is not None and s.pose is not None:
            pts = scan_world(self.scan, s.pose, np.asarray(session.backend.T_base_lidar))
            rec.log("map/scan", rr.Points2D.from_fields(positions=m.pixels(pts)))

    def _log_plan(self, s, session) -> None:
        """Trajectories, the plan, the goals and the markers (each once a second: the whole line each time)."""
        rr, rec, m, log = self.rr, self.rec, self._map, session.log
        for name, traj, color in (
            ("map/trajectory", log.est, (230, 140, 40)),
            ("map/trajectory_truth", log.gt, (60, 180, 60)),
        ):
            xy = np.asarray(traj, dtype=np.float64).reshape(-1, 3)[:, :2]
            xy = xy[np.all(np.isfinite(xy), axis=1)]
            if len(xy) > 1:
                rec.log(name, rr.LineStrips2D([m.pixels(xy)], colors=[color], radii=0.6))
        if s.path is not None and len(s.path) > 1:
            rec.log("map/path", rr.LineStrips2D([m.pixels(s.path)], colors=[(220, 40, 40)], radii=0.5))
        for name, p, color in (
            ("map/frontier", s.frontier, (160, 60, 200)),
            ("map/goal", s.goal, (200, 60, 160)),
        ):
            if p is not None:
                rec.log(name, rr.Points2D(m.pixels(p[:2]), colors=[color], radii=3.0))
        if s.marker is not None:
            rec.log(
                "map/marker",
                rr.Points2D(
                    m.pixels(s.marker[:2]), colors=[(255, 0, 0)], radii=3.0, labels=["marker (estimate)"]
                ),
            )
        truth = session.target.truth
        if truth is not None:
            p = np.asarray(truth.T_world_marker)[:2, 3]
            rec.log(
                "map/marker_truth",
                rr.Points2D(m.pixels(p), colors=[(255, 215, 0)], radii=3.0, labels=["marker (true)"]),
                static=True,
            )

    def _log_camera(self) -> None:
        import cv2

        rr, rec = self.rr, self.rec
        reading, dets = self.camera_view()
        if reading is None or reading is self._camera_sent:
            return
        self._camera_sent = reading
        bgr = cv2.cvtColor(np.asarray(reading.rgb), cv2.COLOR_RGB2BGR)
        ok, jpg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 80])
        if ok:
            rec.log("camera/image", rr.EncodedImage(contents=jpg.tobytes(), media_type="image/jpeg"))
        strips = [np.vstack([d.corners, d.corners[:1]]) for d in dets]
        rec.log(
            "camera/image/detections",
            rr.LineStrips2D(strips, colors=[(0, 255, 0)], radii=1.0, labels=[f"id {d.id}" for d in dets]),
        )

    def _log_events(self) -> None:
        rr, rec = self.rr, self.rec
        if self.events is not None and self.events is not self._events_sent:
            self._events_sent = self.events
            _, ev, w, h = self.events
            rec.log("events/image", rr.Image(event_frame(ev, w, h)))
        if self.features is not None and self.features is not self._features_sent:
            self._features_sent = self.features
            rec.log(
                "events/image/tracks", rr.Points2D(self.features[1] + 0.5, colors=[(0, 200, 0)], radii=2.0)
            )

    def summary(self) -> dict:
        """What the run's summary says of the live view and its recording."""
        return {"live_view": {"url": self.url, "rrd": None if self.rrd is None else self.rrd.name}}

    # ------------------------------------------------------------------------------------------ the end
    def close(self) -> None:
        """Flush the recording; with ``hold``, keep serving the viewer that long (Ctrl-C ends it)."""
        if self._closed:
            return
        self._closed = True
        self.rec.flush()
        if self.url is not None and self.hold > 0:
            self.say(
                f"live view: the run is over; serving {self.url} "
                + ("until Ctrl-C" if math.isinf(self.hold) else f"for {self.hold:g} s (Ctrl-C ends it)")
            )
            try:
                end = time.monotonic() + self.hold
                while time.monotonic() < end:
                    time.sleep(0.2)
            except KeyboardInterrupt:  # Ctrl-C or SIGTERM ends the hold, the run folder is still written
                pass
        self.rec.disconnect()
