"""eventbot-ros: the ROS 2 Jazzy bridge (the simulated robot as a node; an ArUco detector node)."""

from __future__ import annotations

import argparse
import sys

from eventbot.arguments import image_size
from eventbot.cli import EXIT_SIGINT, EXIT_SIGTERM, add_version, run
from perception.ros import INSTALL_HINT, available


def _check_aruco(a: argparse.Namespace) -> None:
    """The detector parameters given on the command line, validated as the node will use them."""
    from perception.aruco import ArucoConfig

    if a.dictionary is not None or a.marker_size is not None:
        ArucoConfig(dictionary=a.dictionary or ArucoConfig.dictionary, marker_size=a.marker_size)
    if a.target_ids is not None:
        from perception.ros.aruco_node import target_ids

        target_ids(a.target_ids)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventbot-ros", description=__doc__)
    add_version(p)
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("sim", help="the simulation as a node on the sim clock (/clock, sensors, perception)")
    s.add_argument(
        "--world", default="default", help="default | a world YAML file | random (seeded by --seed)"
    )
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--camera-profile", default="sim", choices=["sim", "real-robot"])
    s.add_argument(
        "--camera-size",
        type=image_size,
        default=None,
        help="WIDTHxHEIGHT (default: the profile's, 640x480)",
    )
    s.add_argument("--camera-rate", type=float, default=None, help="Hz (default: the profile's, 30 for sim)")
    s.add_argument(
        "--rate",
        type=float,
        default=1.0,
        help="real-time factor to pace to (default 1; 0: as fast as possible)",
    )
    s.add_argument(
        "--max-sim-time",
        type=float,
        default=None,
        help="stop after this many sim seconds (--mission: the mission's budget, 300)",
    )
    s.add_argument(
        "--mission", action="store_true", help="run the mission tree in the node (/cmd_vel ignored)"
    )
    s.add_argument(
        "--no-aruco", action="store_true", help="no detection in the node (use eventbot-ros aruco)"
    )
    s.add_argument(
        "--events",
        action="store_true",
        help="simulate a DAVIS240 (rendered so that the image moves <= ~1 px between samples) and publish its "
        "event frames (/camera/events, at its 20 Hz APS rate) and the tracked features (/tracker/features)",
    )
    s.add_argument("--dict", dest="dictionary", default=None, help="target dictionary (default: the world's)")
    s.add_argument("--target-id", type=int, default=None, help="target marker id (default: the world's)")
    s.add_argument("--marker-size", type=float, default=None, help="marker side in m (default: the world's)")
    s.add_argument(
        "--record",
        default=None,
        metavar="BAG",
        help="also record the topics: a rosbag2 bag folder (MCAP storage, offered QoS), or one MCAP file if BAG ends in .mcap",
    )
    s.add_argument("--gui", action="store_true", help="open pybullet's window")
    s.add_argument("--quiet", action="store_true")
    _mission_parser(sub)
    a = sub.add_parser(
        "aruco", help="ArUco detector node: image + camera_info in; poses, markers, debug image"
    )
    a.add_argument("--name", default="aruco", help="node name (outputs are /NAME/poses, /NAME/markers, ...)")
    a.add_argument("--marker-size", type=float, default=None, help="m (parameter marker_size)")
    a.add_argument("--dict", dest="dictionary", default=None, help="parameter dictionary")
    a.add_argument(
        "--target-ids",
        default=None,
        help="parameter target_ids: ids whose poses are refined, e.g. 3,7 (default: every marker's)",
    )
    a.add_argument("--camera-frame", default=None, help="parameter camera_frame")
    a.add_argument("--image-topic", default=None, help="parameter image_topic (default /camera/image_raw)")
    a.add_argument("--camera-info-topic", default=None, help="parameter camera_info_topic")
    return p


def _mission_parser(sub) -> None:
    from behaviors.ros.robot import PRESETS

    m = sub.add_parser(
        "mission",
        help="the mission tree driving a ROS 2 robot (/scan, /odom, camera in; /cmd_vel out), "
        "with the same run folder as eventbot-mission",
    )
    m.add_argument("--robot", default="eventbot-sim", choices=sorted(PRESETS), help="topic and limit preset")
    m.add_argument("--config", help="mission config file (YAML/TOML/JSON), as eventbot-mission --config")
    m.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="set one mission config key"
    )
    m.add_argument(
        "--dict", dest="dictionary", help="target dictionary, e.g. DICT_4X4_50 (required on a robot)"
    )
    m.add_argument("--target-id", type=int, help="target marker id (required)")
    m.add_argument("--marker-size", type=float, help="printed marker side in m (required)")
    m.add_argument("--max-sim-time", type=float, help="time budget in robot-clock seconds (default 300)")
    m.add_argument("--node-name", default="eventbot_mission")
    m.add_argument("--out", default="out/ros_mission", help="run folder (default: out/ros_mission)")
    m.add_argument(
        "--overwrite", action="store_true", help="replace --out even if it is not an eventbot run folder"
    )
    m.add_argument("--quiet", action="store_true")
    from behaviors.cli import watch_arguments
    from behaviors.config import MissionConfig

    watch_arguments(m, MissionConfig())  # --video, --view: as eventbot-mission


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if "--ros-args" in argv:  # everything from --ros-args on goes to rclpy
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    a = _parser().parse_args(argv)
    if not available():
        print(f"eventbot-ros: {INSTALL_HINT}", file=sys.stderr)
        return 1
    body = {"aruco": _aruco, "mission": _mission, "sim": _sim}[a.command]
    rc = run("eventbot-ros", lambda: body(a, ros_args))
    # a node stopped by Ctrl-C or SIGTERM (what ros2 launch sends) has ended cleanly, its run folder written:
    # status 0, as ROS 2 nodes do
    return 0 if rc in (EXIT_SIGINT, EXIT_SIGTERM) else rc


def _mission(a: argparse.Namespace, ros_args: list[str]) -> int:
    """The mission over ROS 2: the config resolved before rclpy starts (a bad key is a usage error), then the
    robot's parameters declared on the node, then the same run_mission as eventbot-mission."""
    from behaviors.cli import FLAG_KEYS
    from behaviors.config import load_mission_config
    from eventbot.configs import parse_set

    overrides = parse_set(a.set)
    flags = {key: getattr(a, dest, None) for dest, key in FLAG_KEYS.items()}
    overrides.update({k: v for k, v in flags.items() if v is not None})
    cfg = load_mission_config(a.config, overrides)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from behaviors.mission import run_mission
    from behaviors.ros.robot import RosBackend, declare_parameters, preset, tree_limits
    from perception.ros.msgs import ros_environment

    ros_environment(localhost=False)  # a real robot is on the network; the environment can still restrict it
    # SIGINT / SIGTERM stay the project's (eventbot.cli.run): the run folder is written before the node ends
    rclpy.init(args=["eventbot-ros", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(a.node_name)
    try:
        robot = declare_parameters(node, preset(a.robot))
        backend = RosBackend(node, robot)
        say = None if a.quiet else lambda s: print(s, flush=True)
        summary = run_mission(
            tree_limits(cfg, robot), a.out, progress=say, overwrite=a.overwrite, backend=backend
        )
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"run folder: {a.out}")
    return 0 if summary["success"] else 1


def _aruco(a: argparse.Namespace, ros_args: list[str]) -> int:
    names = {
        "marker_size": a.marker_size,
        "dictionary": a.dictionary,
        "target_ids": a.target_ids,
        "camera_frame": a.camera_frame,
        "image_topic": a.image_topic,
        "camera_info_topic": a.camera_info_topic,
    }
    _check_aruco(a)  # before rclpy.init: a bad value is a usage error, not a traceback
    from perception.ros.aruco_node import run_aruco_node

    return run_aruco_node(
        a.name, ["eventbot-ros", *ros_args], {k: v for k, v in names.items() if v is not None}
    )


def _sim(a: argparse.Namespace, ros_args: list[str]) -> int:
    from behaviors.cli import FLAG_KEYS
    from behaviors.config import MissionConfig
    from behaviors.ros.sim_bridge import BridgeConfig, run_sim_node

    # --record is the node's recording here (run_sim_node), not a mission run folder's
    flags = {key: getattr(a, dest, None) for dest, key in FLAG_KEYS.items() if dest != "record"}
    flags["events.enabled"] = a.events
    budget = a.max_sim_time or (
        MissionConfig().max_sim_time if a.mission else None
    )  # the mission's one budget
    mission = MissionConfig(task=a.mission, max_sim_time=budget)
    mission = mission.with_overrides({k: v for k, v in flags.items() if v is not None})
    cfg = BridgeConfig(mission=mission, real_time_factor=a.rate, publish_aruco=not a.no_aruco)
    run_sim_node(
        cfg,
        record=a.record,
        args=["eventbot-ros", *ros_args],
        say=None if a.quiet else lambda s: print(s, flush=True),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
