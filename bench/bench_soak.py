"""Soak test: the real-time multi-process graph, pick-and-place cycles with random faults.

    python bench/bench_soak.py [--minutes 10] [--seed 0] [--period 0.002] [--out DIR]
                               [--domain-id 87] [--mem-interval 10] [--warmup 60]

Starts ``mm_recorder`` (everything, to OUT/bag), ``mm_planner``, both controllers and
``mm_plant`` (mode realtime, control period ``--period``, duration 0 = until stopped), each as
its own process (logs in OUT/<node>.log), like ``mm_arm run --realtime``. This process drives
pick-and-place cycles on the wall clock (one cycle ~12 s: hold, payload 2 kg, goal 40 deg in
1.5 s, payload 0.35 kg, goal 140 deg in 1.5 s) and injects one fault per cycle at a random
moment (numpy ``default_rng(seed)``: kind and magnitude drawn from all the kinds of
``mm_sim.model.faults``); ~2 s after each fault it calls every reset service (both supervisors, the
plant's amplifiers) and goes on with the cycle (a supervisor still tripped before a goal is
reset first: the planner refuses goals while the tracking supervisor is tripped). After
``--minutes`` it stops the plant first, then the planner and controllers, then the recorder
(SIGINT by PID), and prints: commands late, watchdog trips and overruns (the plant's last
diagnostics), faults injected per kind, supervisor trips seen, memory (VmRSS) per node at the
end of the warm-up and at the end with its growth (a linear fit over the samples after the
warm-up; must be flat), exceptions in the logs, every node's exit code, and per topic the
messages published (each node's ``[mm_arm] published {...}`` line) against those in the bag
(must be equal; lost ground-truth samples are located in plant time by the plant's diagnostics
in the bag). The warm-up is at most a third of the run, so a short run still has samples to
fit.

Exit code 0 if recorded == published for every compared topic, no log holds "Traceback" or
"Exception" and every node exited 0; else 1.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from soak_processes import Child, ros_args, spawn, stop  # noqa: E402
from soak_results import (  # noqa: E402 - bench/ is the script's folder
    RECORDER_RE,
    BagScan,
    exception_lines,
    fmt,
    memory_rows,
    published_counts,
    scan_bag,
    truth_losses,
)

from mm_msgs_py import topics  # noqa: E402

NODES = (  # (log name, module); started in this order (the plant last, once all listen)
    ("recorder", "mm_control.bags.recorder_node"),
    ("planner", "mm_control.nodes.planner_node"),
    ("tracking", "mm_control.nodes.tracking_node"),
    ("balancing", "mm_control.nodes.balancing_node"),
    ("plant", "mm_sim.node.plant_node"),
)
REPORTING = ("plant", "tracking", "balancing")  # nodes that print "[mm_arm] published"
FEEDBACK_SUBSCRIBERS = 4  # recorder, planner, two controllers: the plant waits for them
STARTUP_TIMEOUT = 60.0  # s wall for the plant's first diagnostics
SERVICE_TIMEOUT = 5.0  # s wall per service call / parameter set
FAULT_SETTLE = 2.0  # s wall between a fault and the resets
CYCLE = 12.0  # s wall, one pick-and-place cycle without its fault
RESETS = (
    ("tracking", topics.TRACKING_RESET_SUPERVISOR),
    ("balancing", topics.BALANCING_RESET_SUPERVISOR),
    ("plant", topics.RESET_AMPLIFIER),
)


# --- the cycle and its faults ------------------------------------------------------------
def cycle_steps() -> list[tuple[float, str, float]]:
    """One pick-and-place cycle: (time in the cycle [s], action, value)."""
    return [
        (1.0, "payload", 2.0),  # pick
        (3.0, "goal", 40.0),  # deg, in 1.5 s
        (6.5, "payload", 0.35),  # place
        (8.5, "goal", 140.0),
        (CYCLE, "end", 0.0),
    ]


def random_fault(rng: Any) -> dict[str, Any]:
    """One fault mapping (``inject_fault``), kind and magnitude drawn from ``rng``."""
    from mm_sim.model.faults import KINDS

    kind = str(rng.choice(KINDS))
    motor = str(rng.choice(("micro", "macro")))
    if kind == "encoder_glitch":
        sign = 1 if rng.random() < 0.5 else -1
        return {"kind": kind, "motor": motor, "counts": sign * int(rng.integers(100, 301))}
    if kind == "back_emf_noise":
        return {
            "kind": kind,
            "motor": motor,
            "noise_std": round(float(rng.uniform(0.1, 0.3)), 3),
            "duration": 0.5,
        }
    if kind == "feedback_loss":
        return {
            "kind": kind,
            "probability": round(float(rng.uniform(0.05, 0.3)), 3),
            "duration": 1.0,
        }
    if kind == "feedback_latency":
        return {"kind": kind, "samples": int(rng.integers(1, 6)), "duration": 1.0}
    if kind == "stuck_motor":
        return {"kind": kind, "motor": motor, "duration": 0.3}
    if kind == "encoder_dropout":
        return {"kind": kind, "motor": motor, "duration": 0.2}
    if kind == "overcurrent_trip":
        return {"kind": kind, "motor": motor}
    if kind == "payload_drop":
        return {"kind": kind, "mass": 0.35}
    raise ValueError(f"no magnitudes for fault kind {kind!r}")


def fault_yaml(fault: dict[str, Any], index: int) -> str:
    """The YAML flow mapping; the comment makes every injection's string unique."""
    return "{" + ", ".join(f"{k}: {v}" for k, v in fault.items()) + "}  # soak fault " + str(index)


# --- the driver ----------------------------------------------------------------------------
class Soak:
    """This process's node: goals, payload sets, faults, resets; watches diagnostics."""

    def __init__(self, children: list[Child], events: TextIO, mem_interval: float) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.parameter_client import AsyncParameterClient
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import JointTrajectory

        from mm_msgs_py.qos import qos_for

        self.children = children
        self.events = events
        self.mem_interval = mem_interval
        self.node = Node("mm_soak_driver")
        self.timing: dict[str, str] = {}
        self.fault_status: dict[str, str] = {}
        self.diagnostics = 0
        self.fault_starts: Counter[str] = Counter()
        self.trips: dict[str, list[str]] = {"tracking": [], "balancing": []}
        self.safety_mode = {"tracking": "ok", "balancing": "ok"}
        self.plans = 0
        self.goals_sent = 0
        self.goals_unanswered = 0
        self.injected: Counter[str] = Counter()
        self.inject_failures: list[str] = []
        self.reset_failures: list[str] = []
        self.unprompted_resets = 0
        self.t0 = time.monotonic()
        self.started_at: float | None = None  # first plant diagnostics
        self._next_sample = 0.0
        self.dead: Child | None = None
        node = self.node
        node.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, qos_for(topics.DIAGNOSTICS)
        )
        node.create_subscription(
            DiagnosticArray, topics.FAULTS, self._on_faults, qos_for(topics.FAULTS)
        )
        for name, topic in (
            ("tracking", topics.TRACKING_SAFETY),
            ("balancing", topics.BALANCING_SAFETY),
        ):
            node.create_subscription(
                DiagnosticArray,
                topic,
                lambda msg, name=name: self._on_safety(name, msg),
                qos_for(topic),
            )
        node.create_subscription(
            JointTrajectory, topics.TRAJECTORY, self._on_plan, qos_for(topics.TRAJECTORY)
        )
        self.goal_pub = node.create_publisher(JointTrajectory, topics.GOAL, qos_for(topics.GOAL))
        self.params = AsyncParameterClient(node, "mm_plant")
        self.resets = {who: node.create_client(Trigger, srv) for who, srv in RESETS}

    # --- callbacks ---
    def _on_diag(self, msg: Any) -> None:
        self.diagnostics += 1
        if self.started_at is None:
            self.started_at = time.monotonic()
        for status in msg.status:
            if status.name == topics.TIMING_STATUS:
                self.timing = {kv.key: kv.value for kv in status.values}
            elif status.name == "mm_plant: faults":
                self.fault_status = {kv.key: kv.value for kv in status.values}

    def _on_faults(self, msg: Any) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if values.get("event") == "start":
                self.fault_starts[values.get("kind", "?")] += 1

    def _on_safety(self, who: str, msg: Any) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self.safety_mode[who] = values.get("mode", "?")
            if values.get("event") == "trip":
                self.trips[who].append(status.message)
                self.log(f"{who} supervisor trip -> {values.get('mode')}: {status.message}")

    def _on_plan(self, msg: Any) -> None:
        self.plans += 1

    # --- helpers ---
    def now(self) -> float:
        return time.monotonic() - self.t0

    def log(self, text: str, echo: bool = False) -> None:
        line = f"[{self.now():8.2f} s] {text}"
        self.events.write(line + "\n")
        self.events.flush()
        if echo:
            print(line, flush=True)

    def sample_memory(self) -> None:
        t = self.now()
        for child in self.children:
            mb = child.rss_mb()
            if mb is not None:
                child.rss.append((t, mb))

    def spin_for(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Spin this node for ``seconds`` (or until ``until()``); sample memory on the way.
        False if a child process died (the soak cannot go on)."""
        import rclpy

        deadline = time.monotonic() + seconds
        while True:
            if until is not None and until():
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return True
            rclpy.spin_once(self.node, timeout_sec=min(0.05, remaining))
            if self.now() >= self._next_sample:
                self._next_sample = self.now() + self.mem_interval
                self.sample_memory()
            for child in self.children:
                if child.code is None and child.proc.poll() is not None:  # not stopped by us
                    self.dead = child
                    self.log(f"{child.name} exited early with {child.proc.returncode}", True)
                    return False

    def wait_future(self, future: Any, timeout: float = SERVICE_TIMEOUT) -> bool:
        return self.spin_for(timeout, future.done) and future.done()

    def set_plant_parameter(self, name: str, value: Any) -> str | None:
        """None if the plant took it, else why not."""
        from rclpy.parameter import Parameter

        future = self.params.set_parameters([Parameter(name, value=value)])
        if not self.wait_future(future):
            return f"no answer in {SERVICE_TIMEOUT:g} s"
        result = future.result().results[0]
        return None if result.successful else result.reason or "refused"

    def call_resets(self) -> list[str]:
        from std_srvs.srv import Trigger

        answers = []
        for who, client in self.resets.items():
            if not client.wait_for_service(timeout_sec=SERVICE_TIMEOUT):
                answers.append(f"{who}: service not available")
                self.reset_failures.append(answers[-1])
                continue
            future = client.call_async(Trigger.Request())
            if not self.wait_future(future):
                answers.append(f"{who}: no answer in {SERVICE_TIMEOUT:g} s")
                self.reset_failures.append(answers[-1])
                continue
            response = future.result()
            answers.append(f"{who}: {response.message}")
            if not response.success:
                self.reset_failures.append(answers[-1])
        self.log("resets: " + " | ".join(answers))
        return answers

    def send_goal(self, deg: float, seconds: float = 1.5) -> None:
        from mm_msgs_py.messages import GoalPoint, goal_msg

        if any(mode != "ok" for mode in self.safety_mode.values()):  # the planner would refuse
            self.unprompted_resets += 1
            self.log(f"supervisors {self.safety_mode} before a goal: resetting", echo=True)
            self.call_resets()
            self.spin_for(0.2)
        before = self.plans
        self.goal_pub.publish(goal_msg([GoalPoint(math.radians(deg), seconds)]))
        self.goals_sent += 1
        if self.spin_for(1.0, lambda: self.plans > before) and self.plans > before:
            self.log(f"goal {deg:g} deg in {seconds:g} s: planned")
        else:
            self.goals_unanswered += 1
            self.log(f"goal {deg:g} deg in {seconds:g} s: no plan within 1 s", echo=True)

    def inject(self, index: int, fault: dict[str, Any]) -> bool:
        text = fault_yaml(fault, index)
        why = self.set_plant_parameter("inject_fault", text)
        if why is None:
            self.injected[fault["kind"]] += 1
        else:
            self.inject_failures.append(f"{text}: {why}")
        self.log(f"fault {index}: {text}" + ("" if why is None else f" REFUSED: {why}"))
        return why is None

    # --- the soak ---
    def run(self, seconds: float, rng: Any) -> None:
        end = time.monotonic() + seconds
        cycle = 0
        while time.monotonic() < end and self.dead is None:
            cycle += 1
            fault = random_fault(rng)
            fault_at = float(rng.uniform(0.5, CYCLE - 0.5))
            steps = cycle_steps()
            t_cycle = 0.0  # time in the cycle; fault handling pauses it
            pending_fault = True
            for t_step, action, value in steps:
                if pending_fault and fault_at < t_step:
                    if not self.spin_for(fault_at - t_cycle):
                        return
                    t_cycle = fault_at
                    pending_fault = False
                    self.inject(cycle, fault)
                    if not self.spin_for(FAULT_SETTLE):
                        return
                    answers = self.call_resets()
                    self.log(
                        f"cycle {cycle}: {fault_yaml(fault, cycle).split('  #')[0]} "
                        f"at {fault_at:.2f} s -> " + " | ".join(answers),
                        echo=True,
                    )
                if not self.spin_for(t_step - t_cycle):
                    return
                t_cycle = t_step
                if time.monotonic() >= end:
                    return
                if action == "payload":
                    why = self.set_plant_parameter("payload_mass", value)
                    self.log(f"payload {value:g} kg" + ("" if why is None else f" FAILED: {why}"))
                elif action == "goal":
                    self.send_goal(value)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="soak length [min wall]")
    ap.add_argument("--seed", type=int, default=0, help="seed of the faults (and the plant)")
    ap.add_argument("--period", type=float, default=0.002, help="control period [s]")
    ap.add_argument("--out", type=Path, default=None, help="output dir (default: a temp dir)")
    ap.add_argument("--domain-id", type=int, default=87, help="ROS_DOMAIN_ID of the soak")
    ap.add_argument(
        "--mem-interval", type=float, default=10.0, help="VmRSS sampling period [s wall]"
    )
    ap.add_argument(
        "--warmup",
        type=float,
        default=60.0,
        help="memory warm-up [s wall] (at most a third of the run)",
    )
    args = ap.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    out: Path = args.out or Path(tempfile.mkdtemp(prefix="mm_soak_"))
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "bag"
    if bag.exists():
        print(f"{bag} exists already: give a new --out", file=sys.stderr)
        return 2
    seconds = args.minutes * 60.0
    warmup = min(args.warmup, seconds / 3.0)

    import numpy as np
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from mm_sim.model.params import LinkParams

    payload = 0.35
    params = {
        "recorder": {"output": str(bag)},
        "planner": {},
        "tracking": {"control_period": args.period, "max_feedback_age": 0.02},
        "balancing": {"control_period": args.period, "max_feedback_age": 0.02},
        "plant": {
            "mode": "realtime",
            "wait_for_peers": True,
            "control_period": args.period,
            "duration": 0.0,
            "seed": args.seed,
            "payload_mass": payload,
            "initial_link_angle": math.radians(90.0),
            "initial_nut_position": LinkParams().balance_point(payload),
            "min_feedback_subscribers": FEEDBACK_SUBSCRIBERS,
        },
    }
    print(
        f"soak: {args.minutes:g} min of pick-and-place with random faults (seed {args.seed}), "
        f"T = {args.period * 1e3:g} ms, ROS_DOMAIN_ID {args.domain_id}, out {out}",
        flush=True,
    )
    children = [spawn(name, module, ros_args(params[name]), out) for name, module in NODES]
    by_name = {c.name: c for c in children}
    events = open(out / "driver_events.log", "w")  # noqa: SIM115 - closed below
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    soak = Soak(children, events, args.mem_interval)
    interrupted = False
    wall = 0.0
    try:
        print("  pids: " + ", ".join(f"{c.name} {c.proc.pid}" for c in children), flush=True)
        if not soak.spin_for(STARTUP_TIMEOUT, lambda: soak.started_at is not None):
            raise RuntimeError(f"{soak.dead.name if soak.dead else '?'} exited at start-up")
        if soak.started_at is None:
            raise RuntimeError(f"no plant diagnostics in {STARTUP_TIMEOUT:g} s")
        soak.log(f"plant running after {soak.now():.1f} s", echo=True)
        soak.spin_for(1.0)  # the planner's first (hold) plan, the controllers settle
        soak.run(seconds, np.random.default_rng(args.seed))
    except KeyboardInterrupt:
        interrupted = True
        print("interrupted: stopping the nodes", flush=True)
    finally:
        soak.sample_memory()
        wall = time.monotonic() - (soak.started_at or soak.t0)
        soak.log("stopping the plant", echo=True)
        stop([by_name["plant"]])
        soak.spin_for(1.0)  # the last diagnostics
        time.sleep(1.0)
        stop([by_name[n] for n in ("planner", "tracking", "balancing")])
        stop([by_name["recorder"]])
        soak.node.destroy_node()
        rclpy.try_shutdown()
        events.close()

    ok = not interrupted
    print()
    print(
        f"wall duration (plant running): {wall:.1f} s ({wall / 60:.2f} min), driver log "
        f"{out / 'driver_events.log'}"
    )
    timing, faults_st = soak.timing, soak.fault_status
    samples = int(timing.get("samples_published", 0) or 0)

    def share(key: str) -> str:
        n = int(timing.get(key, 0) or 0)
        return f"{n}" + (f" ({100.0 * n / samples:.2f} % of {samples} ticks)" if samples else "")

    print(f"plant diagnostics (last of {soak.diagnostics} received):")
    print(f"  late micro commands : {share('late_micro_commands')}")
    print(f"  late macro commands : {share('late_macro_commands')}")
    print(f"  watchdog trips      : {timing.get('watchdog_trips', 'n/a')}")
    print(f"  overruns            : {timing.get('overruns', 'n/a')}")
    print(
        f"  lost / delayed feedback samples (faults): "
        f"{faults_st.get('lost_feedback_samples', 'n/a')} / "
        f"{faults_st.get('delayed_feedback_samples', 'n/a')}"
    )
    kinds = sorted(set(soak.injected) | set(soak.fault_starts))
    print(
        f"faults injected: {sum(soak.injected.values())} (started on plant/faults: "
        f"{sum(soak.fault_starts.values())})"
    )
    for kind in kinds:
        print(
            f"  {kind:18s} injected {soak.injected[kind]:3d}  started {soak.fault_starts[kind]:3d}"
        )
    for failure in soak.inject_failures:
        print(f"  REFUSED: {failure}")
    print(
        f"goals sent {soak.goals_sent}, without a plan within 1 s {soak.goals_unanswered}; "
        f"resets before a goal (unprompted trips) {soak.unprompted_resets}"
    )
    planner_log = by_name["planner"].log_path.read_text(errors="replace")
    # ("goal 7 rejected at plant t=12.345 s: REASON")
    rejected = re.findall(r"goal \d+ rejected at [^:]*: (.*)", planner_log)
    reasons = Counter(re.sub(r"[-+]?\d+\.?\d*", "#", r) for r in rejected)
    print(f"goals the planner rejected: {len(rejected)}")
    for reason, n in reasons.most_common():
        print(f"  {n:3d} x {reason}")
    for failure in soak.reset_failures:
        print(f"  reset failed: {failure}")
    for who, trips in soak.trips.items():
        reasons = Counter(re.sub(r"[-+]?\d+\.?\d*", "#", r) for r in trips)
        print(f"supervisor trips seen, {who}: {len(trips)}")
        for reason, n in reasons.most_common():
            print(f"  {n:3d} x {reason}")

    print(f"memory (VmRSS, sampled every {args.mem_interval:g} s; fit after {warmup:g} s):")
    print(f"  {'node':10s} {'at warm-up':>10s} {'at end':>8s} {'growth':>8s} {'MB/min':>8s} n")
    for name, first, last, growth, slope, n in memory_rows(children, warmup):
        print(
            f"  {name:10s} {fmt(first, '10.1f')} {fmt(last)} {fmt(growth, '+8.2f')} "
            f"{fmt(slope, '+8.3f')} {n}"
        )

    print("exceptions in the logs:")
    hits = [line for child in children for line in exception_lines(child)]
    for line in hits[:40]:
        print(f"  {line}")
    if len(hits) > 40:
        print(f"  ... {len(hits) - 40} more")
    if not hits:
        print("  none")
    ok &= not hits

    print("exit codes: " + ", ".join(f"{c.name} {c.code}" for c in children))
    ok &= all(c.code == 0 for c in children)

    published: dict[str, int] = {"/goal": soak.goals_sent}  # this process's goals
    for name in REPORTING:
        counts = published_counts(by_name[name])
        if counts is None:
            print(f"  {name}: no '[mm_arm] published' line in {by_name[name].log_path}")
            ok = False
            continue
        published.update(counts)
    recorder_counts = {
        m.group(1): int(m.group(2))
        for m in RECORDER_RE.finditer(by_name["recorder"].log_path.read_text(errors="replace"))
    }
    try:
        scan = scan_bag(bag)
    except Exception as err:  # a bag that cannot be read is a failed soak, said in one line
        print(f"bag {bag} cannot be read: {err!r}")
        scan = BagScan({}, {}, [], [])
        ok = False
    recorded, meta = scan.read, scan.meta
    print(f"recorded vs published (bag {bag}):")
    print(f"  {'topic':34s} {'published':>10s} {'recorded':>10s} {'rec. recv':>10s} equal")
    for topic in sorted(published):
        pub, rec = published[topic], recorded.get(topic, 0)
        equal = pub == rec
        ok &= equal
        recv = recorder_counts.get(topic)
        print(
            f"  {topic:34s} {pub:10d} {rec:10d} {recv if recv is not None else 'n/a':>10} "
            f"{'yes' if equal else 'NO (' + format(rec - pub, '+d') + ')'}"
        )
    others = sorted(set(recorded) - set(published))
    if others:
        print("  not compared: " + ", ".join(f"{t} {recorded[t]}" for t in others))
    bad_meta = {t: (recorded[t], meta[t]) for t in recorded if meta.get(t) != recorded[t]}
    if bad_meta:
        print(f"  metadata counts differ from the messages read: {bad_meta}")
    losses = truth_losses(scan)
    if losses:
        print(
            "  /plant/ground_truth samples missing from the bag, located by the plant's "
            "diagnostics (plant t [s]: lost): "
            + ", ".join(f"{t:.1f}: {n}" for t, n in losses[:30])
            + (" ..." if len(losses) > 30 else "")
        )
    print(f"result: {'PASS' if ok else 'FAIL'} (logs and bag in {out})")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
