"""Plant benchmark: model speed and accuracy, lockstep node speed, and the rclpy floor.

    python bench/bench_plant.py [--sim-seconds 5] [--node-seconds 3]

    python bench/bench_plant.py --model-only      # part 1 only (no ROS)

Prints, in one run:
  1. the ROS-free model (JointPlant.step: integrator + amplifiers + sensors + rating books) in
     wall microseconds per 1 ms period and simulated seconds per wall second, for both
     electrical models, with PASS/MISS against the 150x target; next to it a baseline measured
     in the same run, in interleaved slices (a fixed pure-Python workload and a small numpy
     call), so a slow figure can be told apart from a loaded machine (the ratio step/baseline
     moves little with load; the absolute figures do); then the accuracy against a Radau
     (rtol 1e-10) reference of the same equations and inputs;
  2. the lockstep plant node with a trivial in-process answering node (one executor);
  3. the floor rclpy itself sets: a bare in-process ping-pong of one JointState and two
     Float64 per tick with no physics, on the same kind of executor;
and the ratios against the targets (model >= 150x real time; node <= 2x the floor per tick).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))

from scipy.integrate import solve_ivp

from mm_sim.model.dynamics import JointModel
from mm_sim.model.integrator import ExponentialIntegrator
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant


def profile(k: int) -> tuple[float, float]:
    """A deterministic busy voltage sequence: slow levels plus per-period dither."""
    t = k * 1e-3
    return 6.0 * math.sin(2.1 * t) + 0.5 * math.sin(37.0 * k), 2.0 * math.sin(3.3 * t) + 0.3 * (
        (k * 7919) % 13 / 6.0 - 1.0
    )


MODEL_TARGET = 150.0  # x real time, per electrical model
SLICE = 100  # periods per timed slice (0.1 s simulated)


def _baseline_work(x: float) -> float:
    """The pure-Python baseline: four Euler steps of a pendulum (a loop, math.sin, float ops:
    the interpreter work the plant step is made of, without the plant)."""
    v = 0.0
    for _ in range(4):
        a = -9.81 * math.sin(x) - 0.1 * v
        x, v = x + 1e-3 * v, v + 1e-3 * a
    return x


def model_speed(model: str, sim_seconds: float) -> dict[str, float]:
    """Seconds per period of JointPlant.step (+ reading the sample), and of the baselines.

    The run is timed in slices of SLICE periods, each after a slice of each baseline, so all
    three see the same machine; the best slice is the figure (the least disturbed by other
    load), the mean over the whole run is reported beside it."""
    plant = JointPlant(PlantParams(electrical_model=model), InitialConditions(), seed=1)
    n = round(sim_seconds / plant.period)
    inputs = [profile(k) for k in range(n)]
    small = np.arange(6.0)
    clock = time.perf_counter
    best = best_py = best_np = math.inf
    total = 0.0
    for i in range(0, n, SLICE):
        start = clock()
        for _ in range(SLICE):
            _baseline_work(0.3)
        best_py = min(best_py, (clock() - start) / SLICE)
        start = clock()
        for _ in range(SLICE):
            small.dot(small)
        best_np = min(best_np, (clock() - start) / SLICE)
        chunk = inputs[i : i + SLICE]
        start = clock()
        for v_m, v_M in chunk:
            plant.step(v_m, v_M)
            plant.feedback  # noqa: B018 - what the node reads each period
        wall = clock() - start
        total += wall
        best = min(best, wall / len(chunk))
    return {"step": best, "mean": total / n, "python": best_py, "numpy": best_np}


def model_accuracy(model: str, periods: int) -> tuple[float, float]:
    """Max |phi| and |a| error of the integrator vs Radau over ``periods`` periods."""
    params = PlantParams(electrical_model=model)
    mass, h, tr = 2.0, params.control_period, params.transmission
    x0 = [tr.micro_motor_angle(math.pi / 2), 0.0, tr.macro_motor_angle(0.15), 0.0]
    x0 += [0.0, 0.0] if params.inductive else []
    integ, ref = ExponentialIntegrator(params, mass), JointModel.from_params(params, mass)
    x, xr = list(x0), np.array(x0)
    err_phi = err_a = 0.0
    for k in range(periods):
        u = profile(k)
        x = integ.step(x, u[0], u[1], h)
        sol = solve_ivp(
            ref.derivatives, (0.0, h), xr, method="Radau", rtol=1e-10, atol=1e-9, args=(u,)
        )
        xr = sol.y[:, -1]
        err_phi = max(err_phi, abs(x[0] - xr[0]) / tr.micro_gear_ratio)
        err_a = max(err_a, abs(tr.nut_position(x[2] - xr[2])))
    return err_phi, err_a


def node_tick_seconds(seconds: float) -> tuple[float, float]:
    """Wall seconds per lockstep tick of plant node + trivial answering node; and the RTF."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from mm_sim.node.plant_node import PlantNode
    from mm_sim.node.scripted_demo import ScriptedCommander

    plant = PlantNode(
        namespace="/bench_node", parameter_overrides=[Parameter("duration", value=seconds)]
    )
    commander = ScriptedCommander(lambda t: (1.0, 0.5), namespace="/bench_node")
    ex = SingleThreadedExecutor()
    ex.add_node(plant)
    ex.add_node(commander)
    while not plant.started:
        ex.spin_once(timeout_sec=0.01)
    start = time.perf_counter()
    k0 = plant.plant.step_index
    while not plant.finished:
        ex.spin_once(timeout_sec=0.1)
    wall = time.perf_counter() - start
    ticks = plant.plant.step_index - k0
    for node in (plant, commander):
        ex.remove_node(node)
        node.destroy_node()
    ex.shutdown()
    rclpy.spin_once  # noqa: B018
    return wall / ticks, seconds / wall


def ping_pong_tick_seconds(ticks: int, executor: str = "single") -> float:
    """Wall seconds per tick of a bare JointState -> 2 x Float64 ping-pong, no physics."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from mm_control.runs.graph import make_executor
    from mm_msgs_py import topics
    from mm_msgs_py.qos import qos_for

    class Pinger(Node):
        def __init__(self) -> None:
            super().__init__("pinger", namespace=f"/bench_pp_{executor}")
            self.pub = self.create_publisher(
                JointState, topics.MOTOR_FEEDBACK, qos_for(topics.MOTOR_FEEDBACK)
            )
            self.got = [False, False]
            self.count = 0
            self.msg = JointState(
                name=["micro_motor", "macro_motor"],
                position=[0.0, 0.0],
                velocity=[0.0, 0.0],
                effort=[0.0, 0.0],
            )
            for i, topic in enumerate(
                (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND)
            ):
                self.create_subscription(Float64, topic, lambda m, i=i: self.on(i), qos_for(topic))

        def ping(self) -> None:
            self.msg.header.stamp.nanosec = self.count % 1_000_000_000
            self.pub.publish(self.msg)

        def on(self, i: int) -> None:
            self.got[i] = True
            if all(self.got):
                self.got = [False, False]
                self.count += 1
                self.ping()

    class Ponger(Node):
        def __init__(self) -> None:
            super().__init__("ponger", namespace=f"/bench_pp_{executor}")
            self.pubs = [
                self.create_publisher(Float64, t, qos_for(t))
                for t in (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND)
            ]
            self.create_subscription(
                JointState, topics.MOTOR_FEEDBACK, self.on, qos_for(topics.MOTOR_FEEDBACK)
            )

        def on(self, msg: JointState) -> None:
            for p in self.pubs:
                p.publish(Float64(data=1.0))

    pinger, ponger = Pinger(), Ponger()
    ex = make_executor(executor)
    ex.add_node(pinger)
    ex.add_node(ponger)
    while (
        pinger.pub.get_subscription_count() == 0
        or pinger.count_publishers(f"/bench_pp_{executor}/" + topics.MACRO_VOLTAGE_COMMAND) == 0
    ):
        ex.spin_once(timeout_sec=0.01)
    time.sleep(0.5)  # let discovery settle both ways
    pinger.ping()
    while pinger.count < 100:  # warm up
        ex.spin_once(timeout_sec=0.1)
    start, c0 = time.perf_counter(), pinger.count
    while pinger.count < c0 + ticks:
        ex.spin_once(timeout_sec=0.1)
    wall = time.perf_counter() - start
    for node in (pinger, ponger):
        ex.remove_node(node)
        node.destroy_node()
    ex.shutdown()
    return wall / ticks


def main() -> int:
    ap = argparse.ArgumentParser(description="mm_arm plant benchmark")
    ap.add_argument("--sim-seconds", type=float, default=5.0)
    ap.add_argument("--node-seconds", type=float, default=3.0)
    ap.add_argument("--accuracy-periods", type=int, default=300)
    ap.add_argument("--model-only", action="store_true", help="skip the ROS node benchmarks")
    args = ap.parse_args()

    print("== model (JointPlant.step, ROS-free, 1 ms period) ==")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    period = PlantParams().control_period
    for model in ("inductive", "quasi_static"):
        t = model_speed(model, args.sim_seconds)
        rtf, ok = period / t["step"], period / t["step"] >= MODEL_TARGET
        print(
            f"{model:13s} {t['step'] * 1e6:6.2f} us/period = {rtf:6.1f} x real time "
            f"(whole-run mean {t['mean'] * 1e6:6.2f} us)  "
            f"{'PASS' if ok else 'MISS'} (target >= {MODEL_TARGET:g}x: "
            f"<= {period / MODEL_TARGET * 1e6:.2f} us)"
        )
        print(
            f"{'':13s} baseline: pure-Python pendulum {t['python'] * 1e6:5.2f} us, numpy dot "
            f"{t['numpy'] * 1e6:5.2f} us;  step = {t['step'] / t['python']:5.2f} pendulums "
            f"= {t['step'] / t['numpy']:5.1f} numpy dots"
        )
    for model in ("inductive", "quasi_static"):
        e_phi, e_a = model_accuracy(model, args.accuracy_periods)
        print(
            f"{model:13s} accuracy vs Radau over {args.accuracy_periods} periods: "
            f"|phi| {e_phi:.1e} rad, |a| {e_a:.1e} m"
        )
    if args.model_only:
        return 0

    import rclpy

    rclpy.init()
    try:
        floor = ping_pong_tick_seconds(round(args.node_seconds * 1000))
        node_tick, node_rtf = node_tick_seconds(args.node_seconds)
    finally:
        rclpy.try_shutdown()
    print("== lockstep node vs rclpy floor (SingleThreadedExecutor, one process) ==")
    print(
        f"ping-pong floor   {floor * 1e6:8.1f} us/tick ({1e-3 / floor:6.1f} x real time at 1 kHz)"
    )
    print(f"plant node        {node_tick * 1e6:8.1f} us/tick ({node_rtf:6.1f} x real time)")
    ratio = node_tick / floor
    print(f"node / floor      {ratio:8.2f}   target <= 2: {'ok' if ratio <= 2 else 'MISS'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
