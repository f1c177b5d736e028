"""The command lines of ``mm_arm urdf``, ``mm_arm animate`` and ``mm_arm view``.

mm_arm urdf [-o FILE] [--params-file FILE]
mm_arm animate BAG [-o run.gif|run.mp4] [--fps 30] [--speed 1] [--from T] [--to T]
                   [--frame T --png FILE]
mm_arm view BAG [--port 8765] [--host 127.0.0.1] [--speed 1] [--loop]
mm_arm view --live [--ns NAME] [--port 8765] [--host 127.0.0.1]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from mm_sim.model.plant_parameters import PHYSICS


def physics_of_params_file(path: Path) -> dict[str, Any]:
    """The physics values (dotted names) a ROS parameter file gives ``mm_plant`` (its
    ``mm_plant`` and ``/**`` sections, later ones winning)."""
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a ROS parameter file (a mapping of node names)")
    values: dict[str, Any] = {}
    for node, section in data.items():
        name = str(node).rsplit("/", 1)[-1]
        if name not in ("mm_plant", "**") or not isinstance(section, dict):
            continue
        params = section.get("ros__parameters") or {}
        values.update({k: v for k, v in params.items() if k in PHYSICS})
    return values


def urdf_main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="mm_arm urdf", description="Write the joint's URDF, sized by the plant's physics."
    )
    ap.add_argument("-o", "--output", metavar="FILE", help="write here (default: stdout)")
    ap.add_argument("--params-file", metavar="FILE", type=Path, help="mm_plant parameter file")
    args = ap.parse_args(argv)
    from mm_control.runs.scenario_run import plant_model
    from mm_msgs_py.validation import ParameterError
    from mm_sim.viz.urdf import joint_urdf

    try:
        values = physics_of_params_file(args.params_file) if args.params_file else {}
        params, _ = plant_model(values)
    except (OSError, ValueError, ParameterError, yaml.YAMLError) as err:
        print(f"mm_arm urdf: {err}", file=sys.stderr)
        return 2
    text = joint_urdf(params)
    if args.output:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(text)
        print(f"URDF written to {args.output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def animate_main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="mm_arm animate",
        description="Animate a recorded run: the joint's side view above error and estimate.",
    )
    ap.add_argument("bag", help="rosbag2 directory (metadata.yaml + .mcap)")
    ap.add_argument("-o", "--output", metavar="FILE", help="run.gif or run.mp4 (default BAG.gif)")
    ap.add_argument("--fps", type=float, default=30.0, help="frames per second of video")
    ap.add_argument("--speed", type=float, default=1.0, help="plant seconds per video second")
    ap.add_argument("--from", dest="start", type=float, metavar="T", help="start [s plant]")
    ap.add_argument("--to", dest="end", type=float, metavar="T", help="end [s plant]")
    ap.add_argument("--frame", type=float, metavar="T", help="only one frame at T, as a PNG")
    ap.add_argument("--png", metavar="FILE", help="the --frame PNG (default BAG_frame.png)")
    ap.add_argument("--namespace", metavar="NS", help="the run's namespace (default: detect)")
    args = ap.parse_args(argv)
    from mm_control.analysis import load_run
    from mm_control.analysis.animation import animate, frame_png
    from mm_control.bags.run_data import BagError
    from mm_msgs_py.messages import MessageFormatError

    bag = Path(args.bag)
    try:
        run = load_run(bag, args.namespace)
        if args.frame is not None:
            path = frame_png(run, args.frame, args.png or f"{bag.resolve()}_frame.png")
        else:
            out = args.output or f"{bag.resolve()}.gif"
            path = animate(run, out, args.fps, args.speed, args.start, args.end)
    except (BagError, MessageFormatError, FileNotFoundError, ValueError) as err:
        print(f"mm_arm animate: {err}", file=sys.stderr)
        return 2
    print(f"written: {path}")
    return 0


def view_main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="mm_arm view",
        description="Serve the 3-D scene over the Foxglove WebSocket protocol "
        "(Foxglove or Lichtblick: open ws://localhost:PORT).",
    )
    ap.add_argument("bag", nargs="?", help="a recorded bag to serve (play, seek)")
    ap.add_argument("--live", action="store_true", help="join a running graph instead")
    ap.add_argument("--ns", metavar="NAME", help="--live: the graph's namespace")
    ap.add_argument("--host", default="127.0.0.1", help="listen address (default loopback)")
    ap.add_argument("--port", type=int, default=8765)
    ap.add_argument("--speed", type=float, default=1.0, help="BAG: playback speed")
    ap.add_argument("--loop", action="store_true", help="BAG: play again from the start")
    args = ap.parse_args(argv)
    if args.live == (args.bag is not None):
        print("mm_arm view: give a BAG or --live (one of them)", file=sys.stderr)
        return 2
    try:
        from mm_control.viewer import server
    except ImportError as err:
        print(
            f"mm_arm view needs foxglove-sdk ({err}): pip install 'mm_arm[viz]'", file=sys.stderr
        )
        return 2
    if args.live:
        return server.serve_live(args.ns or "", args.host, args.port)
    return server.serve_bag(Path(args.bag), args.host, args.port, args.speed, args.loop)


__all__ = ["animate_main", "physics_of_params_file", "urdf_main", "view_main"]
