"""One mission run into a run folder: the loop of ``eventbot-mission``, the benchmarks and the tests.

:func:`run_mission` builds a :class:`~behaviors.session.MissionSession` from the config, steps it every
``robot.control_dt`` of sim time until the task ends (or Ctrl-C), and writes the run folder
(:mod:`behaviors.run_report`): summary, resolved config, tick log, tree, map, overlays, event-camera outputs and,
with ``output.record``, a ROS 2 bag of the run's topics (:mod:`perception.rosbag_recording`). The folder follows
the project's run-folder contract (:mod:`eventbot.run_folder`): complete or not there, never mixed with an earlier
run's files.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from behaviors.config import MissionConfig, MissionError
from behaviors.run_report import write_run_folder, write_tree_files
from behaviors.session import MissionSession
from eventbot.run_folder import RunFolder
from eventbot.signals import interrupt_reason, signals_deferred

__all__ = ["MissionConfig", "MissionError", "run_mission"]


def run_mission(
    cfg: MissionConfig,
    out: str | Path,
    progress: Callable[[str], None] | None = None,
    overwrite: bool = False,
    backend=None,
    figures: bool = True,
) -> dict:
    """Run one mission and write its folder; returns the summary (also in ``out/summary.json``).

    The folder is staged beside ``out`` and swapped in whole (:class:`eventbot.run_folder.RunFolder`): a run
    refused before it starts leaves ``out`` as it was. Ctrl-C or SIGTERM end the run with reason ``interrupted``
    or ``terminated``, write its folder, and are raised again. ``backend``: the robot (default: the simulator
    the config describes; ``eventbot-ros mission`` passes a ROS 2 robot). ``figures``: the map plot and the
    detection overlays (False for runs whose folder is pruned to its summary, as a batch's are)."""
    say = progress or (lambda s: None)
    world = Path(cfg.world.source)
    inputs = [world] if world.suffix in (".yaml", ".yml") else []
    with RunFolder(out, command="eventbot-mission", overwrite=overwrite, inputs=inputs) as folder:
        sinks = []
        if cfg.output.record:
            from perception.rosbag_recording import open_recorder

            sinks.append(open_recorder(folder.path / cfg.output.record))
        try:
            sinks += watchers(cfg, folder.path, say)
            session = MissionSession(cfg, sinks=sinks, say=say, backend=backend)
            try:
                summary, stopped = _run(session, folder.path, say, figures)
            finally:
                session.close()
        finally:
            for s in sinks:  # a failed or interrupted run still closes its recording
                s.close()
        if stopped is not None:
            folder.commit(interrupt_reason(stopped))
            raise stopped
    return summary


def watchers(cfg: MissionConfig, out: Path, say: Callable[[str], None]) -> list:
    """The sinks that watch the run: the video (``output.video``), the live view and its recording
    (``output.view``, ``output.rrd``)."""
    o, sinks = cfg.output, []
    if o.video:
        from behaviors.video import VideoSink

        sinks.append(VideoSink(out / o.video, o.video_speedup, o.video_fps))
    rrd = o.rrd or ("mission.rrd" if o.view else None)
    if o.view or rrd:
        from behaviors.live_view import LiveView

        try:
            sinks.append(LiveView(out / rrd, o.view, o.view_port, o.view_hold, cfg.events.enabled, say))
        except BaseException:
            for s in sinks:
                s.close()
            raise
    return sinks


def _run(
    session: MissionSession, out: Path, say: Callable[[str], None], figures: bool = True
) -> tuple[dict, BaseException | None]:
    """(summary, the interrupt that stopped the run or None), the run folder written into ``out``."""
    cfg, target = session.config, session.target
    write_tree_files(session.root, out)
    say(f"{session.backend.description}, target {target.dictionary} id {target.id} ({target.size:g} m)")
    stopped = None
    try:
        while not session.done:
            session.step(cfg.robot.control_dt)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (eventbot.signals.Terminated)
        stopped = exc
        session.finish(interrupt_reason(exc))
    with signals_deferred():  # a second signal waits until the folder is written
        summary = session.results()
        if session.tree.events is not None:
            from behaviors.event_nodes import event_outputs

            summary["event_camera"] = event_outputs(session.tree.events, out)
        if cfg.output.record:
            summary["recording"] = cfg.output.record
        for sink in session.out.sinks:  # the video and the live view say what they wrote
            if hasattr(sink, "summary"):
                summary.update(sink.summary())
        write_run_folder(session, out, summary, figures)
    say(
        f"{'SUCCESS' if summary['success'] else 'FAILURE'}: {summary['reason']} (sim {session.elapsed:.1f} s, "
        f"real-time factor {summary['real_time_factor']:.2f})"
    )
    return summary, stopped
