"""Bag analysis (mm_control.analysis and its plots) on real bags of real closed-loop runs.

The bags are written by ``mm_control.bags.synth`` from ROS-free closed-loop runs (the plant, the
controllers, the graph's topics, types, stamps and lockstep log times, CDR through the rosbags
typestore) and read back by ``analysis.load_run`` through rosbags' AnyReader. The same run is
analysed from memory (``run_from_result``): every metric must agree to 1e-9.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mm_control import analysis, cli
from mm_control.analysis import BagError, analyze, load_run, run_from_result
from mm_control.bags.synth import RunBagWriter, write_run_bag
from mm_control.laws.controller_config import default_config, report_chapter5_config
from mm_control.laws.planner import CubicPlan
from mm_control.runs.closed_loop import run_closed_loop
from mm_control.runs.scenarios import DEG, chapter5_move, pick_and_place
from mm_msgs_py import metrics
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant

TOL = 1e-9
PERIOD = 0.001
# metadata, not metrics: where the data came from, and what only a bag carries
NOT_METRICS = {
    "source",
    "namespace",
    "messages",
    "message_counts",
    "diagnostics",
    "diagnostics_worst_level",
    "notes",
}


@pytest.fixture(scope="module")
def chapter5(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    bag = tmp_path_factory.mktemp("bags") / "chapter5"
    return bag, write_run_bag(bag, chapter5_move(3.0, hold=2.5), report_chapter5_config())


@pytest.fixture(scope="module")
def pick_place(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    bag = tmp_path_factory.mktemp("bags") / "pick_place"
    return bag, write_run_bag(bag, pick_and_place(), default_config(), namespace="/joint4")


def leaves(x: Any, prefix: str = "") -> dict[str, Any]:
    """Flatten asdict(report) to path -> scalar."""
    if isinstance(x, dict):
        out: dict[str, Any] = {}
        for k, v in x.items():
            out.update(leaves(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(x, list | tuple):
        out = {}
        for i, v in enumerate(x):
            out.update(leaves(v, f"{prefix}[{i}]"))
        return out
    return {prefix: x}


def assert_same_metrics(a: analysis.Report, b: analysis.Report, tol: float = TOL) -> int:
    da = {k: v for k, v in asdict(a).items() if k not in NOT_METRICS}
    db = {k: v for k, v in asdict(b).items() if k not in NOT_METRICS}
    la, lb = leaves(da), leaves(db)
    assert la.keys() == lb.keys()
    for key, va in la.items():
        vb = lb[key]
        if isinstance(va, float) or isinstance(vb, float):
            if math.isnan(va) or math.isnan(vb):
                assert math.isnan(va) and math.isnan(vb), key
            elif math.isinf(va) or math.isinf(vb):
                assert va == vb, key
            else:
                assert abs(va - vb) <= tol, f"{key}: {va!r} != {vb!r}"
        else:
            assert va == vb, key
    return len(la)


# --- the bag against the in-memory run -------------------------------------------------------
@pytest.mark.parametrize("case", ["chapter5", "pick_place"])
def test_metrics_from_the_bag_equal_those_of_the_in_memory_run(case, request) -> None:
    bag, result = request.getfixturevalue(case)
    from_bag = analyze(load_run(bag))
    in_memory = analyze(run_from_result(result))
    n = assert_same_metrics(from_bag, in_memory)
    assert n > 150  # moves, payload intervals, ratings, limiting: all compared
    assert from_bag.moves and from_bag.payload and from_bag.ratings


def rating(report: analysis.Report, signal: str, rating_word: str = "") -> analysis.RatingCheck:
    (check,) = [c for c in report.ratings if c.signal == signal and rating_word in c.rating]
    return check


def test_bag_metrics_equal_the_closed_loop_results_own_helpers(pick_place) -> None:
    bag, r = pick_place
    rep = analyze(load_run(bag))
    lim = r.limit_report()
    for i, motor in enumerate(("micro", "macro")):
        assert abs(rating(rep, f"{motor} voltage").peak - lim[f"{motor}_peak_voltage"]) <= TOL
        current = rating(rep, f"{motor} current", "continuous")
        assert abs(current.peak - lim[f"{motor}_peak_current"]) <= TOL
        # the amplifier's own count of the longest run above 3 A
        assert abs(current.longest_over - r.longest_surge[i]) <= TOL
        assert abs(rating(rep, f"{motor} speed").peak - lim[f"{motor}_peak_speed"]) <= TOL
        torque = rating(rep, f"{motor} torque")
        assert abs(torque.peak - lim[f"{motor}_peak_torque"]) <= TOL
        assert abs(torque.rms - lim[f"{motor}_rms_torque"]) <= TOL
    assert abs(rating(rep, "nut speed").peak - lim["max_nut_speed"]) <= TOL
    for m in rep.moves:
        assert abs(m.max_abs_error_deg - r.max_abs_error(m.start, m.end) * 180 / math.pi) <= TOL
    for p in rep.payload:
        for band, got in ((0.05, p.settling_time_5pct), (0.01, p.settling_time_1pct)):
            want = r.settling_time(r.m_hat, p.true_mass, band * p.true_mass, p.start, p.end)
            assert got == want or abs(got - want) <= TOL


def test_the_rating_times_equal_the_plants_own_rating_monitor(chapter5) -> None:
    """time over the continuous torque, as booked by the plant and sent in its diagnostics."""
    bag, _ = chapter5
    run = load_run(bag)
    rep = analyze(run)
    diag = run.diagnostics.last["mm_plant: micro motor ratings"]
    torque = rating(rep, "micro torque")
    # the last diagnostics message is at 5.5 s, the end of the run (6 significant digits)
    assert torque.time_over == pytest.approx(float(diag["time_over_torque_s"]), rel=1e-5)
    assert torque.peak == pytest.approx(float(diag["peak_torque_Nm"]), rel=1e-5)


# --- the bag itself --------------------------------------------------------------------------
def test_the_bag_opens_with_rosbags_and_mcap_ros2_and_every_message_decodes(pick_place) -> None:
    pytest.importorskip("mcap_ros2")
    import yaml
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag, r = pick_place
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    total = meta["message_count"]
    assert total > 90_000 and meta["storage_identifier"] == "mcap"
    with AnyReader([bag]) as reader:
        n = 0
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n += 1
        assert n == total
        topics = {c.topic for c in reader.connections}
    assert "/clock" in topics and "/joint4/plant/ground_truth" in topics
    assert "/joint4/mm_tracking_controller/state" in topics
    mcaps = list(bag.glob("*.mcap"))
    assert len(mcaps) == 1
    with mcaps[0].open("rb") as f:
        n, phi = 0, {}
        for _, channel, message, decoded in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            n += 1
            if channel.topic == "/joint4/plant/ground_truth":
                phi[message.log_time] = decoded.position[0]
    assert n == total
    k = 4321  # a sample: the mcap reader sees the in-memory run's link angle
    assert phi[k * 1_000_000] == r.phi[k]


def test_the_fast_decoder_gives_what_rosbags_deserialization_gives(chapter5) -> None:
    bag, _ = chapter5
    fast, slow = load_run(bag, fast=True), load_run(bag, fast=False)
    for name in (
        "truth",
        "feedback",
        "micro_command",
        "macro_command",
        "mass_estimate",
        "tracking_state",
        "balancing_state",
    ):
        a, b = getattr(fast, name), getattr(slow, name)
        assert np.array_equal(a.ns, b.ns) and np.array_equal(a.log_ns, b.log_ns), name
        assert a.columns.keys() == b.columns.keys(), name
        for col in a.columns:
            assert np.array_equal(a[col], b[col], equal_nan=True), f"{name}.{col}"
    assert np.array_equal(fast.clock_ns, slow.clock_ns)
    assert fast.plans == slow.plans and fast.goals == slow.goals


def test_the_namespace_is_found_or_named(pick_place) -> None:
    bag, _ = pick_place
    assert load_run(bag).namespace == "/joint4"
    assert load_run(bag, namespace="joint4").namespace == "/joint4"
    with pytest.raises(BagError, match="ground_truth"):
        load_run(bag, namespace="/joint5")
    with pytest.raises(BagError, match="does not exist"):
        load_run(bag.parent / "no_such_bag")


# --- events and metrics ----------------------------------------------------------------------
def test_a_payload_change_is_detected_within_one_period(pick_place) -> None:
    bag, _ = pick_place
    run = load_run(bag)
    changes = run.payload_changes
    assert [(c.mass_before, c.mass_after) for c in changes] == [(0.35, 2.0), (2.0, 0.35)]
    for c, requested in zip(changes, (1.0, 6.5), strict=True):
        assert abs(c.t - requested) <= PERIOD + 1e-12
    rep = analyze(run)
    assert [p.true_mass for p in rep.payload] == [0.35, 2.0, 0.35]
    assert rep.payload[1].previous_mass == 0.35 and rep.payload[0].previous_mass is None
    # the default controller's estimate: within 1 % in under 0.5 s after each change
    assert rep.payload[1].settling_time_1pct < 0.5 and rep.payload[2].settling_time_1pct < 0.5


def test_moves_come_from_the_published_plans(pick_place) -> None:
    bag, _ = pick_place
    rep = analyze(load_run(bag))
    assert [(round(m.start, 9), round(m.end, 9)) for m in rep.moves] == [(3.0, 4.5), (8.5, 10.0)]
    assert [round(m.to_deg, 9) for m in rep.moves] == [40.0, 140.0]
    assert rep.moves[0].from_deg == pytest.approx(90.0, abs=1e-9)
    for m in rep.moves:
        assert not m.interrupted
        assert m.max_abs_error_deg < 0.05  # as test_control_closed_loop asserts per phase
        assert abs(m.error_at_end_deg) <= m.max_abs_error_deg
        assert m.rms_error_deg <= m.max_abs_error_deg
        assert 0.0 < m.settling_time < 1.5 and m.rise_time > 0.0
        assert m.overshoot_deg >= 0.0
    # hold after move 1 ends at the place (6.5 s), not at the next move
    assert abs(rep.moves[0].hold_until - 6.501) <= 1e-9


def test_step_info_follows_python_controls_definitions() -> None:
    control = pytest.importorskip("control")
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 5.0, 2001)
    for zeta, wn, final in ((0.3, 4.0, 1.0), (0.7, 2.0, -2.5), (1.2, 6.0, 0.4)):
        sys_ = control.tf([final * wn**2], [1.0, 2 * zeta * wn, wn**2])
        _, y = control.step_response(sys_, t)
        y = y + 1e-4 * rng.standard_normal(len(t))
        want = control.step_info(y, T=t, yfinal=final, SettlingTimeThreshold=0.02)
        got = metrics.step_info(y, t, final, 0.02)
        for key, value in want.items():
            assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key


class _Hold:
    """Micro law stub: 0 V, except NaN commands from 0.3 to 0.305 s (the bridge applies 0 V)."""

    mass_estimate = 0.35
    state = None

    def set_plan(self, plan: CubicPlan) -> None:
        self.plan = plan

    def update(self, t: float, dt: float, measurement: Any) -> float:
        return math.nan if 0.3 <= t < 0.305 else 0.0


class _Slam:
    """Macro law stub: 40 V (clamped to 27.5) for 1.2 s: 45 A at stall; the nut runs into its
    stop after about 0.4 s and stalls there."""

    state = None

    def set_mass_estimate(self, m_hat: float) -> None:
        pass

    def update(self, t: float, dt: float, measurement: Any) -> float:
        return 40.0 if t < 1.2 else 0.0


def test_amplifier_limiting_events_are_found_in_the_ground_truth(tmp_path) -> None:
    plant = JointPlant(
        PlantParams(), InitialConditions(link_angle=90 * DEG, nut_position=0.1, payload_mass=0.9)
    )
    writer = RunBagWriter(tmp_path / "slam")
    try:
        run_closed_loop(
            plant, CubicPlan.hold(0.0, 90 * DEG), _Hold(), _Slam(), 1.5, observer=writer
        )
    finally:
        writer.close()
    run = load_run(tmp_path / "slam")
    assert not run.plans and not len(run.tracking_state)  # no states: phi_d = the held angle
    rep = analyze(run)
    ev = {
        (e.motor, e.kind): [
            x for x in rep.limiting_events if (x.motor, x.kind) == (e.motor, e.kind)
        ]
        for e in rep.limiting_events
    }
    clamped = ev[("macro", "voltage_clamped")]
    assert len(clamped) == 1 and clamped[0].start == pytest.approx(PERIOD, abs=1e-12)
    assert clamped[0].duration == pytest.approx(1.2, abs=1e-9)
    limited = ev[("macro", "current_limited")]
    assert limited[0].start == pytest.approx(PERIOD, abs=1e-12)  # 45 A at 27.5 V: at once
    assert all(e.peak_current <= 6.0 * (1 + 1e-6) for e in limited)
    # at the stop: 6 A for the 0.2 s surge budget, then the limit in force drops to 3 A
    exhausted = ev[("macro", "surge_exhausted")]
    s = analysis.signals(run)
    surges = [
        r
        for r in metrics.runs(np.abs(s.current[:, 1]) > 3.0 * (1 + 1e-9))
        if s.t[r[0]] < exhausted[0].start
    ]
    surge_start = s.t[surges[-1][0]]
    # (the first surge, at the start, used part of the budget; it refills at 0.1 s/s)
    assert 0.15 < exhausted[0].start - surge_start <= 0.2 + 1e-9
    i0 = round(exhausted[0].start / PERIOD)
    assert np.all(np.abs(s.current[i0 + 1 : i0 + 1 + exhausted[0].periods, 1]) <= 3.0 * (1 + 1e-6))
    assert exhausted[0].peak_current == pytest.approx(3.0, rel=1e-6)
    invalid = ev[("micro", "invalid_command")]
    assert len(invalid) == 1 and invalid[0].periods == 5
    assert invalid[0].start == pytest.approx(0.301, abs=1e-12)
    cont = rating(rep, "macro current", "continuous")
    assert cont.longest_over <= 0.2 + 1e-9 and cont.ok  # the bridge keeps the surge rule
    assert rating(rep, "macro voltage").time_over == pytest.approx(1.2, abs=1e-9)
    assert not rating(rep, "macro voltage").ok  # the command itself was 40 V
    assert not rep.within_ratings


# --- output ----------------------------------------------------------------------------------
def test_the_report_is_strict_json_and_the_tables_read(chapter5, pick_place) -> None:
    rep_a = analyze(load_run(chapter5[0]))
    rep_b = analyze(load_run(pick_place[0]))
    data = json.loads(analysis.report_to_json(rep_a))
    assert data["moves"][0]["to_deg"] == pytest.approx(90.0)
    assert data["ratings"][0]["signal"] == "micro voltage"
    text = analysis.format_report(rep_b)
    for heading in ("Moves", "Payload", "Hardware ratings", "Amplifier limiting", "diagnostics"):
        assert heading in text
    table = analysis.compare(rep_a, rep_b, ("report ch. 5", "default"))
    assert "report ch. 5" in table and "move 1" in table and "micro torque" in table


def test_plots_are_written_one_per_concern(chapter5, pick_place, tmp_path) -> None:
    from mm_control.analysis.plots import compare_plots, make_plots

    run_a, run_b = load_run(chapter5[0]), load_run(pick_place[0])
    paths = make_plots(run_b, tmp_path / "one")
    names = {p.name for p in paths}
    assert {
        "01_angle.png",
        "02_tracking_error.png",
        "03_nut_balance.png",
        "04_voltages.png",
        "05_currents.png",
        "06_speeds.png",
        "07_torques.png",
        "08_mass_estimate.png",
        "fig5_1_responses.png",
        "fig5_2_error_mass.png",
    } == names
    for p in paths:
        assert p.exists() and p.stat().st_size > 20_000, p
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    both = compare_plots(run_a, run_b, tmp_path / "two", ("ch5", "default"))
    assert len(both) == len(paths)
    assert all(p.exists() and p.stat().st_size > 20_000 for p in both)


def test_the_command_line_entry_points(chapter5, pick_place, tmp_path, capsys) -> None:
    out_json = tmp_path / "report.json"
    assert cli.main_analyze([str(chapter5[0]), "--json", str(out_json)]) == 0
    printed = capsys.readouterr().out
    assert "Hardware ratings" in printed and out_json.exists()
    assert json.loads(out_json.read_text())["samples"] == 5501
    assert cli.main_compare([str(chapter5[0]), str(pick_place[0]), "--names", "a", "b"]) == 0
    assert "b - a" in capsys.readouterr().out
    assert cli.main_analyze([str(tmp_path / "missing")]) == 2


def test_analysis_and_plots_do_not_import_ros() -> None:
    code = (
        "import sys, mm_control.analysis, mm_control.analysis.plots, mm_control.bags.synth, "
        "mm_msgs_py.metrics; assert 'rclpy' not in sys.modules, 'rclpy imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# --- a bag the recorder wrote from the ROS graph ---------------------------------------------
@pytest.mark.parametrize("path", ["middleware", "intra_process"])
def test_a_bag_recorded_from_the_ros_graph_gives_the_graphs_own_signals(
    ros, namespace, tmp_path, path
) -> None:
    """The real nodes in lockstep with mm_recorder (raw CDR from DDS or from the graph's
    intra-process bus, log time = sim time): the analysis' signals on the sample grid are the
    graph's own record of the run, exactly."""
    from rclpy.parameter import Parameter

    from mm_control.bags.recorder_node import RecorderNode
    from mm_control.runs.graph import LockstepGraph

    bag = tmp_path / "graph"

    def recorder() -> RecorderNode:
        return RecorderNode(
            parameter_overrides=[
                Parameter("output", value=str(bag)),
                Parameter("use_sim_time", value=True),
            ],
            namespace=namespace,
        )

    # a node made before the graph is outside its bus; one the graph makes is on it
    extra = recorder() if path == "middleware" else recorder
    graph = LockstepGraph(chapter5_move(1.0, hold=0.5), namespace=namespace, extra_nodes=[extra])
    try:
        result = graph.run(timeout=120.0)
        for _ in range(20):  # let the last samples reach the recorder
            graph.executor.spin_once(timeout_sec=0.01)
    finally:
        graph.shutdown()  # closes the bag
    run = load_run(bag)
    assert run.namespace == namespace and len(run.truth) == 1501
    from_bag, in_graph = analysis.signals(run), analysis.signals(run_from_result(result))
    ns_bag = np.round(from_bag.t * 1e9).astype(np.int64)
    ns_graph = np.round(in_graph.t * 1e9).astype(np.int64)
    common, i, j = np.intersect1d(ns_bag, ns_graph, return_indices=True)
    assert len(common) >= 1500  # every sample both controllers answered
    for name in ("phi", "phi_d", "a", "m_hat", "m_true", "v_command", "current", "speed"):
        a, b = getattr(from_bag, name)[i], getattr(in_graph, name)[j]
        assert np.nanmax(np.abs(a - b)) <= 1e-12, name
    # without the state topic (the recorder's default selection may leave it out) phi_d is
    # the recorded plans sampled at the stamps: the same numbers the tracking node used
    from_plans = analysis._reference_from_plans(run.t, run.plans, run.truth["link_angle"][0])
    assert np.array_equal(from_plans, from_bag.phi_d)
    rep = analyze(run)
    assert len(rep.moves) == 1 and rep.moves[0].to_deg == pytest.approx(90.0)
    assert rep.moves[0].end - rep.moves[0].start == pytest.approx(1.0, abs=1e-9)
    assert rep.within_ratings
