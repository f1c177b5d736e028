"""What ``mm_viz`` costs the lockstep graph: its real-time factor with and without the scene.

    python bench/bench_viz.py [--seconds 3] [--rounds 3]

Runs ``LockstepGraph`` (plant + planner + 2 controllers, EventsExecutor, the chapter-5 move of
``--seconds`` s of plant time) in four set-ups, alternated ``--rounds`` times so a load change
on the shared machine hits all of them alike: alone; with ``mm_viz`` (30 Hz of plant time: its
scene built and encoded, no reader); with the recorder (writing a bag to a temp dir); with the
recorder and ``mm_viz`` (what ``mm_arm run`` runs). Prints every run's x real time (plant
seconds per wall second from sample 0 to the end; and per CPU second of the thread that runs
the graph, which a loaded machine's preemption does not inflate) and, per pair, the best of
each, and the median over the rounds of the ratio of a round's run with ``mm_viz`` to the
run without it beside it (the runs of a round follow each other within seconds: this
machine's speed drifts by up to 2x over minutes, which the best of each does not cancel and
the paired ratio does; the order within a round alternates). The target: that median >= 0.95
(within 5 %), both pairs.
The scene instants published and the bag's message count are printed as a check that it ran.
Then ``--interleaved`` runs (default 7) of ``--interleaved-seconds`` s each measure the same
within one run, which this machine's speed changes (a pure Python loop here runs 0.06-0.12 s
from one tenth of a second to the next) cannot bias: ``mm_viz`` is in the graph, and every
``WINDOW`` s of wall time a wall-clock timer attaches or detaches its two bus taps (the ground
truth's, which paces and draws it, and the tracking state's), so the windows with and without
it alternate; the ratio is the plant's samples per wall second in the windows with it over
those without (the first second left out: start-up). Its target is the same >= 0.95.
Not a timed test: the machine is shared; the load average is printed.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))

TARGET_RATIO = 0.95  # with mm_viz / without
WINDOW = 0.05  # s wall: an interleaved run's windows with and without mm_viz
SETTLE = 1.0  # s wall left out at the start of an interleaved run
SETUPS = ("graph", "graph+viz", "graph+rec", "graph+rec+viz")


def run(setup: str, seconds: float, tmp: Path, index: int) -> dict[str, float]:
    """One LockstepGraph run in ``setup``; its x real time and what the extras did."""
    from rclpy.parameter import Parameter

    from mm_control.runs.graph import LockstepGraph
    from mm_control.runs.scenarios import chapter5_move
    from mm_sim.node.viz_node import VizNode

    ns = f"/bench_viz_{index}"
    sim_time = [Parameter("use_sim_time", value=True)]
    extra: list = []
    viz: list[VizNode] = []
    if "viz" in setup:

        def make_viz() -> VizNode:
            viz.append(VizNode(namespace=ns))
            return viz[0]

        extra.append(make_viz)
    if "rec" in setup:
        from mm_control.bags.recorder_node import RecorderNode

        bag = [Parameter("output", value=str(tmp / f"bag{index}")), *sim_time]
        extra.append(lambda: RecorderNode(namespace=ns, parameter_overrides=bag))
    graph = LockstepGraph(
        chapter5_move(seconds, hold=0.0), namespace=ns, executor="events", extra_nodes=extra
    )
    cpu0 = time.thread_time()
    try:
        graph.run()
        cpu = time.thread_time() - cpu0
    finally:
        graph.shutdown()
    recorder = [n for n in graph.nodes if hasattr(n, "bag")]
    return {
        "rtf": seconds / graph.lockstep_wall_time,
        "cpu_rtf": seconds / cpu,
        "scenes": float(viz[0].published) if viz else 0.0,
        "written": float(recorder[0].bag.message_count) if recorder else 0.0,
    }


def interleaved(seconds: float, tmp: Path, index: int, record: bool, rate: float) -> float:
    """One LockstepGraph run with ``mm_viz`` attached in every other ``WINDOW``: the plant's
    sample rate in the windows with it over the rate in those without."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from mm_control.runs.graph import LockstepGraph
    from mm_control.runs.scenarios import chapter5_move
    from mm_msgs_py import topics
    from mm_msgs_py.intra_process import LocalSubscription, sample_subscription
    from mm_msgs_py.qos import qos_for
    from mm_sim.node.viz_node import VizNode

    ns = f"/bench_viz_i{index}"
    viz: list[VizNode] = []
    windows: list[tuple[float, int, bool]] = []  # (wall time, samples so far, viz attached)

    class Toggler(Node):
        def __init__(self) -> None:
            super().__init__("viz_toggler", namespace=ns)
            self.samples: list = []  # (a tap: one entry a ground-truth sample)
            self.sub = sample_subscription(
                self,
                JointState,
                topics.GROUND_TRUTH,
                lambda _d: None,
                qos_for(topics.GROUND_TRUTH),
                tap=(self.samples, None),
            )
            self.attached = True
            self.create_timer(WINDOW, self.flip)

        def flip(self) -> None:
            taps = [s for s in viz[0]._subs if isinstance(s, LocalSubscription) and s.tap]
            # (the window starting now: the state after the flip)
            windows.append((time.perf_counter(), len(self.samples), not self.attached))
            for sub in taps:
                tap_list = sub.bus.tap_list(sub.topic_name, sub.tap)
                if self.attached:
                    tap_list.remove(sub.tap)
                else:
                    tap_list.append(sub.tap)
            self.attached = not self.attached

    def make_viz() -> VizNode:
        viz.append(VizNode(namespace=ns, parameter_overrides=[Parameter("rate", value=rate)]))
        return viz[0]

    extra: list = [make_viz, Toggler]
    if record:
        from mm_control.bags.recorder_node import RecorderNode

        bag = [
            Parameter("output", value=str(tmp / f"bag_i{index}")),
            Parameter("use_sim_time", value=True),
        ]
        extra.append(lambda: RecorderNode(namespace=ns, parameter_overrides=bag))
    graph = LockstepGraph(
        chapter5_move(seconds, hold=0.0), namespace=ns, executor="events", extra_nodes=extra
    )
    try:
        graph.run()
    finally:
        graph.shutdown()
    t0 = windows[0][0] + SETTLE
    rates = [  # (samples per wall second, attached) of each window after the first second
        ((n_next - n) / (t_next - t), on)
        for (t, n, on), (t_next, n_next, _) in itertools.pairwise(windows)
        if t >= t0
    ]
    # each window with it over the mean of its two neighbours without (a drift cancels), and
    # the median of those (a stall in one window, a preemption, moves it little)
    ratios = [
        here / (0.5 * (before + after))
        for (before, _), (here, on), (after, _) in zip(rates, rates[1:], rates[2:], strict=False)
        if on
    ]
    return statistics.median(ratios)


def quartiles(xs: list[float]) -> list[float]:
    return statistics.quantiles(xs, n=4) if len(xs) > 1 else xs * 3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="plant time per run [s]")
    ap.add_argument("--rounds", type=int, default=8, help="runs of each set-up, alternated")
    ap.add_argument("--no-recorder", action="store_true", help="only the two without it")
    ap.add_argument(
        "--rate", type=float, default=30.0, help="mm_viz's rate in the interleaved runs [Hz]"
    )
    ap.add_argument("--interleaved", type=int, default=7, help="interleaved runs of each pair")
    ap.add_argument(
        "--interleaved-seconds", type=float, default=20.0, help="plant time an interleaved run"
    )
    args = ap.parse_args()
    import rclpy

    rclpy.init()
    setups = SETUPS if not args.no_recorder else SETUPS[:2]
    best: dict[str, float] = dict.fromkeys(setups, 0.0)
    best_cpu: dict[str, float] = dict.fromkeys(setups, 0.0)
    paired: dict[str, list[float]] = {base: [] for base in ("graph", "graph+rec")}
    paired_cpu: dict[str, list[float]] = {base: [] for base in ("graph", "graph+rec")}
    print(f"load average {os.getloadavg()[0]:.2f}; {args.seconds:g} s of plant time a run")
    with tempfile.TemporaryDirectory(prefix="bench_viz_") as tmp:
        index = 0
        for r in range(args.rounds):
            this_round: dict[str, dict[str, float]] = {}
            for setup in setups if r % 2 == 0 else setups[::-1]:
                out = this_round[setup] = run(setup, args.seconds, Path(tmp), index)
                index += 1
                best[setup] = max(best[setup], out["rtf"])
                best_cpu[setup] = max(best_cpu[setup], out["cpu_rtf"])
                print(
                    f"round {r + 1} {setup:14s} {out['rtf']:6.2f}x real time"
                    f" ({out['cpu_rtf']:6.2f}x of its thread's CPU time)"
                    f"  scenes {out['scenes']:.0f}  bag messages {out['written']:.0f}",
                    flush=True,
                )
            for base in paired:
                if base in this_round:
                    with_viz = this_round[base + "+viz"]
                    paired[base].append(with_viz["rtf"] / this_round[base]["rtf"])
                    paired_cpu[base].append(with_viz["cpu_rtf"] / this_round[base]["cpu_rtf"])
        within: dict[str, list[float]] = {base: [] for base in ("graph", "graph+rec")}
        for r in range(args.interleaved):
            for base in ("graph", "graph+rec")[: len(setups) // 2]:
                ratio = interleaved(
                    args.interleaved_seconds, Path(tmp), index, "rec" in base, args.rate
                )
                index += 1
                within[base].append(ratio)
                print(f"interleaved {r + 1} {base:10s} with / without mm_viz {ratio:.3f}")
    rclpy.try_shutdown()
    print(f"load average {os.getloadavg()[0]:.2f}")
    ok = True
    for base in ("graph", "graph+rec")[: len(setups) // 2]:
        ratio = statistics.median(paired[base])
        cpu_ratio = statistics.median(paired_cpu[base])
        ok &= ratio >= TARGET_RATIO
        print(
            f"{base:10s} best {best[base]:6.2f}x, with mm_viz {best[base + '+viz']:6.2f}x "
            f"(CPU {best_cpu[base]:.2f}x / {best_cpu[base + '+viz']:.2f}x); paired ratio, "
            f"median of {len(paired[base])}: {ratio:.3f} (target >= {TARGET_RATIO}: "
            f"{'ok' if ratio >= TARGET_RATIO else 'MISS'}; quartiles "
            f"{' / '.join(f'{q:.3f}' for q in quartiles(paired[base]))}); "
            f"of CPU time {cpu_ratio:.3f}"
        )
    for base, ratios in within.items():
        if ratios:
            ratio = statistics.median(ratios)
            ok &= ratio >= TARGET_RATIO
            print(
                f"{base:10s} interleaved in one run, median of {len(ratios)}: {ratio:.3f} "
                f"({', '.join(f'{x:.3f}' for x in ratios)}; target >= {TARGET_RATIO}: "
                f"{'ok' if ratio >= TARGET_RATIO else 'MISS'})"
            )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
