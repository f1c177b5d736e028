"""``mm_stack``: the joint's whole stack as separate nodes in one process, on one executor.

    mm_stack [--record DIR [--no-viz]] [--no-planner] [--no-intra-process]
             [--rt-priority N | --no-rt] [--ros-args ...]
    ros2 run mm_arm mm_stack --ros-args --params-file config/plant.yaml \
        --params-file config/controllers.yaml -p mode:=realtime

``mm_plant``, ``mm_planner``, ``mm_tracking_controller``, ``mm_balancing_controller`` and,
with ``--record DIR``, ``mm_recorder`` (writing DIR) and ``mm_viz`` (``--no-viz``: not) are the
same Node classes the standalone
executables run, with their own names, parameters, topics and services, exactly as when run
alone, composed in one process the way a ROS 2 component container composes nodes: the
``--ros-args`` apply to the process (a params file's ``mm_plant:`` section goes to the plant,
``/**:`` to every node; ``-p name:=value`` goes to every node, and the nodes that declare
``name`` take it -- ``mode`` and ``duration`` only the plant, ``control_period`` the plant and
both controllers; ``-r __ns:=/joint4`` puts all in a namespace, and remaps ``/clock`` to
``/joint4/clock`` unless the arguments remap ``/clock`` themselves: each namespaced stack keeps
its own clock). An override no node of the
stack declares is warned about once, by each node. One rclpy EventsExecutor spins them all
(the recorder too: its per-sample topics come by the bus, ``ProcessSpinner``), so a 1 kHz
tick costs no inter-process wake-ups: in real time the commands of sample k reach the plant
without a DDS round trip between processes. The per-sample topics (feedback, ground
truth, commands, states, estimate, ``/clock``) go between the nodes over the intra-process
bus (``mm_msgs_py.intra_process``, what rclcpp's intra-process communication does), and
to the middleware only when someone outside listens; ``--no-intra-process`` sends them over
the middleware between the nodes too.

With ``-p mode:=realtime`` on the command line (or ``--rt-priority N``) the process's executor
thread runs at SCHED_FIFO priority 50 (N) with its memory locked (``mm_msgs_py.realtime_settings``;
``--no-rt``: neither).

The stack ends on SIGINT/SIGTERM, or when the plant reaches its ``duration``; each node's
published counts are printed, as the standalone nodes do. A configuration error of any node
names it and exits 2 before anything spins.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from mm_control.nodes.balancing_node import BalancingNode
from mm_control.nodes.planner_node import PlannerNode
from mm_control.nodes.tracking_node import TrackingNode
from mm_control.runs import bringup
from mm_control.runs.realtime import REALTIME_THREAD_PRIORITY, realtime_parameters
from mm_msgs_py.node_runtime import run_nodes
from mm_sim.node.plant_node import PlantNode


def stack_factories(
    recorder: Callable[[], Any] | None = None, planner: bool = True, viz: bool = False
) -> list[Callable[[], Any]]:
    """What builds each node of the stack: the listeners, the plant, then the recorder. None
    misses the first sample: the plant starts from its timer, once the process spins. The
    recorder comes last so that every publisher is there when it starts: it puts their topics
    into the bag then, not at each topic's first message in the middle of the first periods."""
    factories: list[Callable[[], Any]] = [PlannerNode] if planner else []
    # (in one process the controllers are there: the plant waits for them in real time too)
    factories += [TrackingNode, BalancingNode, lambda: PlantNode(peers_in_process=True)]
    if viz:  # (mm_viz: the 3-D scene, before the recorder so its topics are there)
        from mm_sim.node.viz_node import VizNode

        factories.append(VizNode)
    return factories if recorder is None else [*factories, recorder]


def with_namespaced_clock(ros_args: list[str]) -> list[str]:
    """``ros_args`` plus ``-r /clock:=NS/clock`` when they put the process in a namespace NS
    (``-r __ns:=NS``) and do not remap ``/clock`` already (see ``bringup.clock_remap``)."""
    remaps = [
        ros_args[i + 1]
        for i, arg in enumerate(ros_args[:-1])
        if arg in ("-r", "--remap") and "--ros-args" in ros_args[:i]
    ]
    namespaces = [r.split(":=", 1)[1] for r in remaps if r.startswith("__ns:=")]
    if not namespaces or any(r.split(":=", 1)[0] in ("/clock", "clock") for r in remaps):
        return ros_args
    namespace = bringup.normalize_namespace(namespaces[-1])
    return [*ros_args, "--ros-args", *bringup.clock_remap(namespace)]


def realtime_requested(ros_args: Sequence[str]) -> bool:
    """Whether the command line sets the plant's ``mode`` to realtime (``-p mode:=realtime``,
    ``-p mm_plant:mode:=realtime``); a params file's mode is not looked at."""
    return any(
        a.split(":=", 1)[0].rsplit(":", 1)[-1] == "mode" and a.endswith(":=realtime")
        for a in ros_args
    )


def main(argv: Sequence[str] | None, recorder_class: Any) -> int:
    """``mm_stack``'s command line; ``recorder_class`` builds ``mm_recorder`` (the bags room
    holds it, above this one: the executable's entry point in ``mm_control.cli`` passes it)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index("--ros-args") :] if "--ros-args" in argv else []
    own = argv[: len(argv) - len(ros_args)]
    ap = argparse.ArgumentParser(prog="mm_stack", description=__doc__.splitlines()[0])
    ap.add_argument("--record", metavar="DIR", help="also run mm_recorder, writing the bag DIR")
    ap.add_argument("--no-planner", action="store_true", help="leave mm_planner out")
    ap.add_argument("--no-viz", action="store_true", help="no mm_viz (3-D scene) when recording")
    ap.add_argument(
        "--no-intra-process",
        action="store_true",
        help="send the per-sample topics between the nodes over the middleware too",
    )
    ap.add_argument(
        "--rt-priority",
        metavar="N",
        type=int,
        help="SCHED_FIFO priority of the process's executor thread (default: "
        f"{REALTIME_THREAD_PRIORITY} with -p mode:=realtime on the command line, else none)",
    )
    ap.add_argument("--no-rt", action="store_true", help="no real-time priority")
    args = ap.parse_args(own)
    if args.rt_priority is not None and not 0 <= args.rt_priority <= 99:
        ap.error(f"--rt-priority {args.rt_priority} is not in 0..99")
    priority = args.rt_priority
    if priority is None:
        priority = REALTIME_THREAD_PRIORITY if realtime_requested(ros_args) else 0
    for name, value in realtime_parameters(0 if args.no_rt else priority).items():
        ros_args = [*(ros_args or ["--ros-args"]), "-p", f"{name}:={bringup.yaml_scalar(value)}"]
    recorder = None
    if args.record is not None:
        from rclpy.parameter import Parameter

        output = [Parameter("output", value=args.record)]
        recorder = lambda: recorder_class(parameter_overrides=output)  # noqa: E731
    factories = stack_factories(
        recorder, planner=not args.no_planner, viz=recorder is not None and not args.no_viz
    )
    try:
        ros_args = with_namespaced_clock(ros_args)
    except ValueError as err:
        print(f"mm_stack: {err}", file=sys.stderr)
        return 2
    return run_nodes(factories, ["mm_stack", *ros_args], intra_process=not args.no_intra_process)
