"""One mission run into a run folder: the loop of ``eventbot-mission``, the benchmarks and the tests.

:func:`run_mission` builds a :class:`~behaviors.session.MissionSession` from the config, steps it every
``robot.control_dt`` of sim time until the task ends (or Ctrl-C), and writes the run folder
(:mod:`behaviors.run_report`): summary, resolved config, tick log, tree, map, overlays, event-camera outputs and,
with ``output.record``, an MCAP recording of the run's ROS 2 topics.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from behaviors.config import MissionConfig, MissionError
from behaviors.run_report import write_run_folder, write_tree_files
from behaviors.session import MissionSession

__all__ = ["MissionConfig", "MissionError", "run_mission"]


def run_mission(cfg: MissionConfig, out: str | Path, progress: Callable[[str], None] | None = None) -> dict:
    """Run one mission and write its folder; returns the summary (also in ``out/summary.json``)."""
    out = Path(out)
    say = progress or (lambda s: None)
    sinks = []
    if cfg.output.record:
        from perception.messages import McapRecorder

        sinks.append(McapRecorder(out / cfg.output.record))
    try:
        session = MissionSession(cfg, sinks=sinks, say=say)
    except BaseException:
        for s in sinks:
            s.close()
        raise
    try:
        return _run(session, out, say)
    finally:
        for s in sinks:  # a failed or interrupted run still closes its recording
            s.close()
        session.close()


def _run(session: MissionSession, out: Path, say: Callable[[str], None]) -> dict:
    cfg, cam, target = session.config, session.camera, session.target
    out.mkdir(parents=True, exist_ok=True)
    write_tree_files(session.root, out)
    say(
        f"world {cfg.world.source!r} seed {cfg.seed}, camera {cfg.camera.profile} {cam.width}x{cam.height} @ "
        f"{cam.rate_hz:g} Hz, target {target.dictionary} id {target.id} ({target.size:g} m)"
    )
    try:
        while not session.done:
            session.step(cfg.robot.control_dt)
    except KeyboardInterrupt:
        session.finish("interrupted")
    summary = session.results()
    if session.tree.events is not None:
        from behaviors.event_nodes import event_outputs

        summary["event_camera"] = event_outputs(session.tree.events, out)
    if cfg.output.record:
        summary["recording"] = cfg.output.record
    write_run_folder(session, out, summary)
    say(
        f"{'SUCCESS' if summary['success'] else 'FAILURE'}: {summary['reason']} (sim {session.time:.1f} s, "
        f"real-time factor {summary['real_time_factor']:.2f})"
    )
    return summary
