"""Launch the bench graph on a ROS 2 install: ``ros2 launch drive_ros bench.launch.py ...``.

Starts plant, current_sensor, controller and recorder, and speed_pi when the scenario has speed
control (inferred from the scenario), with config/bench.params.yaml. With ``external:=controller``
(or ``controller.external: true`` in the scenario) a node of your own is the controller: the
launch starts the reference_generator instead and logs what to start (README, "A controller node
of your own"). ``ros2 launch drive_ros
bench.launch.py --show-args`` lists the arguments. The bag directory is a new
``drive_ros_bag_<local time>`` unless ``bag_dir`` names one (which must not exist, or be empty:
checked before any node starts), where the recorder writes the validated ``scenario.yaml``. The
launch ends when the run ends and then writes ``summary.json`` beside it (``drive_ros.service``);
it exits non-zero when a node failed (a fault, a bad parameter, a failed handshake). The nodes end
when this launch process dies, even by SIGKILL (``drive_ros.nodes.base.end_with_parent``).
"""
import os
import signal
import time

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, LogInfo, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "scenario": ("demo", "scenario file, or the name of one in the package's config/scenarios "
                         "(`drive-ros list` shows them)"),
    "overrides": ("", "scenario overrides key.path=value, separated by ';', e.g. "
                      "'duration=0.1;controller.scale.L_q=2'"),
    "seed": ("-1", "random seed; -1 keeps the scenario's"),
    "until_stopped": ("false", "true: run until Ctrl-C (duration: null); send references with "
                               "`ros2 topic pub` meanwhile"),
    "namespace": ("", "ROS namespace of the drive: its topics, its clock (<ns>/clock) and its "
                      "bag directory (<ns>/<bag_dir>); several drives share a domain this way"),
    "bag_dir": ("", "bag directory to create (must not exist, or be empty); relative to the "
                    "working directory, below the namespace; default: a new "
                    "drive_ros_bag_YYYY_MM_DD-HH_MM_SS (local time, as rosbag2 names bags)"),
    "wait_for_publishers": ("0", "start when this many publishers of the reference the graph "
                                 "reads (torque_ref, or speed_ref in speed control) have matched"),
    "network": ("host", "host: DDS stays on this host (shared memory and loopback only); any: "
                        "the ROS 2 defaults, for a graph spread over hosts"),
    "external": ("", "controller: a node of your own is the controller (not started here; "
                     "controller.external=true); empty: the scenario says"),
    "real_time_factor": ("0", "simulated time advances at most this many times wall time "
                              "(1: real time); 0: as fast as possible"),
    "references_from": ("", "a bag: the external references it recorded (torque_ref, or "
                            "speed_ref) become the reference profile at their recorded periods, "
                            "as drive-ros run --references-from; empty: none"),
}
EXTERNAL = ("", "controller")


# exit codes of a node that a signal stopped cleanly (Ctrl-C, SIGTERM): the end of the run
STOPPED = {0, 128 + signal.SIGINT, 128 + signal.SIGTERM, -signal.SIGINT, -signal.SIGTERM}


class RunFailed(RuntimeError):
    """A bench node exited with an error: the launch exits with 1."""


def _fail_on_error(event, _context):
    if event.returncode not in STOPPED:
        raise RunFailed(f"{event.action.node_name} exited with {event.returncode}")


def _nodes(context):
    from drive_ros import service
    from drive_ros.core import scenario as scenario_mod
    from drive_ros.core.topics import bench_roles
    from drive_ros.launcher import HOST_PROFILE, PARENT_ENV, external_hint, references_from
    from drive_ros.paths import scenario as scenario_path

    t0 = time.monotonic()
    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    overrides = [o for o in arg["overrides"].split(";") if o.strip()]
    if arg["until_stopped"].lower() == "true":
        overrides.append("duration=null")
    if arg["external"] not in EXTERNAL:
        raise RunFailed(f"external: must be one of {list(EXTERNAL)}, got {arg['external']!r}")
    if arg["external"]:
        overrides.append("controller.external=true")
    path = str(scenario_path(arg["scenario"]))
    seed = int(arg["seed"])
    # a bad scenario fails here, naming the field
    sc = scenario_mod.load(path, overrides, seed if seed >= 0 else None)
    refs = os.path.abspath(arg["references_from"]) if arg["references_from"] else ""
    if refs:  # a bag without references fails here, before any node starts; each node
        try:  # makes the same profile from it (parameter references_from)
            sc = references_from(sc, refs)
        except ValueError as exc:
            raise RunFailed(f"references_from: {exc}") from None
    share = get_package_share_directory("drive_ros")
    try:  # an existing bag directory fails here, before any node starts
        bag = service.launch_bag_dir(arg["bag_dir"], arg["namespace"])
    except FileExistsError as exc:
        raise RunFailed(str(exc)) from None
    ns = arg["namespace"].strip("/")
    params = [os.path.join(share, "config", "bench.params.yaml"),
              {"scenario_file": path, "seed": seed, "references_from": refs,
               "wait_for_publishers": int(arg["wait_for_publishers"]),
               # the recorder puts a relative bag_dir below the namespace itself
               "bag_dir": str(bag.relative_to(ns) if ns and not bag.is_absolute() else bag),
               "report_file": str(bag.resolve() / service.NODES_FILE)}]
    try:  # the plant paces the run and checks the value (a bad one: exit 2, one line)
        params.append({"real_time_factor": float(arg["real_time_factor"])})
    except ValueError:
        raise RunFailed(f"real_time_factor: must be a number, got "
                        f"{arg['real_time_factor']!r}") from None
    if overrides:
        params.append({"overrides": overrides})
    env = {PARENT_ENV: str(os.getpid())}  # the nodes end when this launch process dies
    if arg["network"] == "host" and "FASTDDS_DEFAULT_PROFILES_FILE" not in os.environ:
        env.update({"FASTDDS_DEFAULT_PROFILES_FILE": os.path.join(share, "config", HOST_PROFILE),
                    "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    nodes = [Node(package="drive_ros", executable=role, name=role, output="screen",
                  namespace=arg["namespace"], parameters=params, additional_env=env)
             for role in bench_roles(sc)]
    hint = external_hint(sc, {"ROS_DOMAIN_ID": os.environ.get("ROS_DOMAIN_ID", "0")},
                         arg["network"], arg["namespace"])
    given = [o for o in arg["overrides"].split(";") if o.strip()]
    codes: dict = {}

    def on_exit(event, context):
        """Record the node's exit; after the last one, write summary.json into the bag
        directory (drive_ros.service.conclude_launch); a failed node fails the
        launch."""
        codes[event.action.node_name] = event.returncode
        actions = []
        if len(codes) == len(nodes):
            line = service.conclude_launch(sc, bag, list(codes.values()), time.monotonic() - t0,
                                           given, STOPPED)
            actions.append(LogInfo(msg=f"drive-ros: {line}"))
        _fail_on_error(event, context)
        return actions

    return [*[LogInfo(msg=line) for line in hint], *nodes,
            *[RegisterEventHandler(OnProcessExit(target_action=n, on_exit=on_exit))
              for n in nodes]]


def generate_launch_description():
    return LaunchDescription([
        *[DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()],
        OpaqueFunction(function=_nodes),
    ])
