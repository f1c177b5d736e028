"""Sweep files: a base scenario and the axes to vary, as YAML, validated before anything runs.

    name: payload_by_move_time
    scenario: config/scenarios/default_controller.yaml  # from the repo root (or config/'s
                                                        # parent when installed), or next to
                                                        # this file
    duration: 5.0                  # optional: the run's length [s] instead of the scenario's
    grid:                          # the cartesian product of the axes (file order)
      payload: [0.35, 1.0, 2.0]
      move_time: [0.75, 1.5, 3.0]
      plant.link.spring_stiffness: {relative: [0.9, 1.1]}   # factors of the base value
      controller_config: [controllers.yaml, report_chapter5.yaml]
    # or sampled (instead of grid): the same file gives the same cases
    samples: 200
    seed: 1                        # the sampler's seed (an axis "seed" is the noise seed)
    random:
      payload: {uniform: [0.35, 2.0]}
      plant.micro.resistance: {relative: {normal: [1.0, 0.05], clip: [0.8, 1.2]}}
      seed: {choice: [0, 1, 2]}    # also {integers: [0, 99]} (both ends included)
    spec:                          # the pass/fail rules (defaults: the report's)
      error_deg: 0.5               # max |phi - phi_d| over the run ...
      error_metric: max_error_deg  # ... or over what this column measures (move1_max_error_deg)
      settle_s: 1.5                # each move: time after its planned end to settle ...
      settle_band_deg: 0.05        # ... into this band about its target (the analysis')
      overshoot_pct: 5.0           # each move's final approach
      ratings: true                # within the table 5-3 ratings
      diverged_deg: 20.0           # |phi - phi_d| beyond this: the case diverged
    plots:                         # (a list of heat maps is fine too)
      heatmap: {metric: max_error_deg, x: payload, y: move_time}
      histograms: [max_error_deg, estimate_error_pct]

Axis names: ``mm_control.sweeps.axes``. ``load_sweep`` raises ``SweepError`` naming the key,
axis or value: an unknown key or axis, a value of the wrong type or out of range, a grid axis
with no values, a sweep with no cases, a shorthand the base scenario cannot take (goal_deg
needs a single goal). Each case is then built (``cases.check_all``) before the first runs.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import numbers
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mm_control.laws.planner import ViaPoint
from mm_control.runs.scenario_file import ScenarioError, ScenarioSpec, config_dir, load_scenario
from mm_control.sweeps.axes import AxisKind, SweepError, check_factor, check_value, resolve_axis
from mm_control.sweeps.metric_names import METRIC_NAMES, is_metric

TOP_KEYS = {"name", "scenario", "duration", "grid", "samples", "seed", "random", "spec", "plots"}
SPEC_KEYS = {
    "error_deg",
    "error_metric",
    "settle_s",
    "settle_band_deg",
    "overshoot_pct",
    "ratings",
    "diverged_deg",
}
PLOT_KEYS = {"heatmap", "histograms"}
DISTRIBUTIONS = ("uniform", "normal", "choice", "integers")
MAX_CASES = 10_000_000  # a grid beyond this is a typo, not a sweep


@dataclass(frozen=True)
class Distribution:
    """How a sampled axis draws: uniform [lo, hi], normal [mean, std] (optionally clipped),
    choice [values], integers [lo, hi] (both included)."""

    kind: str
    params: tuple[Any, ...]
    clip: tuple[float, float] | None = None

    def draw(self, rng: np.random.Generator) -> Any:
        if self.kind == "uniform":
            return float(rng.uniform(self.params[0], self.params[1]))
        if self.kind == "normal":
            x = float(rng.normal(self.params[0], self.params[1]))
            return x if self.clip is None else min(max(x, self.clip[0]), self.clip[1])
        if self.kind == "integers":
            return int(rng.integers(self.params[0], self.params[1], endpoint=True))
        return self.params[int(rng.integers(len(self.params)))]  # choice

    def support(self) -> tuple[Any, ...]:
        """Values that bound what it draws (checked against the axis range up front)."""
        if self.kind == "choice":
            return self.params
        if self.kind == "normal":
            return self.clip or (self.params[0],)
        return self.params


@dataclass(frozen=True)
class Axis:
    kind: AxisKind
    relative: bool = False
    values: tuple[Any, ...] = ()  # grid: the values (factors when relative)
    distribution: Distribution | None = None  # samples

    @property
    def name(self) -> str:
        return self.kind.name


@dataclass(frozen=True)
class PassSpec:
    """Pass/fail rules of a case (the report's chapter 1 specification by default)."""

    error_deg: float = 0.5
    error_metric: str = "max_error_deg"  # the column the error rule reads
    settle_s: float = 1.5
    settle_band_deg: float = 0.05  # |phi - target| band of "settled" (AnalysisConfig's)
    overshoot_pct: float = 5.0
    ratings: bool = True
    diverged_deg: float = 20.0


@dataclass(frozen=True)
class PlotSpec:
    heatmaps: tuple[tuple[str, str, str], ...] = ()  # (metric, x axis, y axis) each
    histograms: tuple[str, ...] = ()


@dataclass(frozen=True)
class Case:
    """One run of a sweep: its axis values (factors for relative axes) and a stable id."""

    index: int
    values: tuple[tuple[str, Any], ...]
    case_id: str


@dataclass(frozen=True)
class SweepSpec:
    name: str
    source: Path
    base: ScenarioSpec
    axes: tuple[Axis, ...]
    samples: int = 0  # 0: a grid
    seed: int = 0
    passing: PassSpec = field(default_factory=PassSpec)
    plots: PlotSpec = field(default_factory=PlotSpec)
    digest: str = ""  # of the base scenario and the run length: part of every case id

    @property
    def sampled(self) -> bool:
        return self.samples > 0

    @property
    def count(self) -> int:
        return self.samples if self.sampled else math.prod(len(a.values) for a in self.axes)

    def axis(self, name: str) -> Axis:
        return next(a for a in self.axes if a.name == name)


def _keys(where: str, mapping: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(mapping, dict):
        raise SweepError(f"{where} must be a mapping, got {type(mapping).__name__}")
    unknown = sorted(set(map(str, mapping)) - allowed)
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return mapping


def _number(where: str, value: Any, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise SweepError(f"{where} must be a finite number, got {value!r}")
    if not low <= value <= high:
        raise SweepError(f"{where} = {value!r} is outside [{low:g}, {high:g}]")
    return float(value)


def find_file(name: str | Path, near: Path | None = None) -> Path:
    """A file named in or for a sweep: as given (from the working directory), next to
    ``near``, from the repository root (config/'s parent), or under config/ itself; so
    ``config/sweeps/x.yaml`` also resolves after a plain pip install (share/mm_arm/config)."""
    path = Path(name)
    config = config_dir()
    candidates = [path]
    if near is not None and not path.is_absolute():
        candidates.append(near.parent / path)
    if not path.is_absolute():
        candidates.append(config.parent / path)
        if path.parts and path.parts[0] == "config":
            candidates.append(config.joinpath(*path.parts[1:]))
        candidates.append(config / "sweeps" / path)
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    raise SweepError(
        f"{name}: no such file (looked in {', '.join(str(c.parent) for c in candidates)})"
    )


def _grid_values(axis: AxisKind, raw: Any) -> Axis:
    where = f"grid.{axis.name}"
    relative = isinstance(raw, dict)
    if relative:
        raw = _keys(where, raw, {"relative"}).get("relative")
    if not isinstance(raw, list):
        raise SweepError(f"{where} must be a list of values (or {{relative: [factors]}})")
    if not raw:
        raise SweepError(f"{where}: no values (an empty axis makes an empty sweep)")
    check = check_factor if relative else check_value
    values = tuple(check(axis, v, f"{where}[{i}]") for i, v in enumerate(raw))
    if len(set(values)) != len(values):
        raise SweepError(f"{where}: repeated values {list(raw)}")
    return Axis(axis, relative, values)


def _distribution(axis: AxisKind, raw: Any) -> Axis:
    where = f"random.{axis.name}"
    relative = isinstance(raw, dict) and "relative" in raw
    if relative:
        raw = _keys(where, raw, {"relative"})["relative"]
        where += ".relative"
    raw = _keys(where, raw, {*DISTRIBUTIONS, "clip"})
    kinds = [k for k in DISTRIBUTIONS if k in raw]
    if len(kinds) != 1:
        raise SweepError(f"{where}: give exactly one of {list(DISTRIBUTIONS)}")
    kind, params = kinds[0], raw[kinds[0]]
    if not isinstance(params, list) or not params:
        raise SweepError(f"{where}.{kind} must be a non-empty list")
    clip = None
    if "clip" in raw:
        if kind != "normal":
            raise SweepError(f"{where}: clip is for a normal distribution")
        lo, hi = (_number(f"{where}.clip", v) for v in _pair(f"{where}.clip", raw["clip"]))
        if not lo < hi:
            raise SweepError(f"{where}.clip = {raw['clip']} must be [low, high] with low < high")
        clip = (lo, hi)
    if kind != "choice" and not axis.numeric:
        raise SweepError(f"{where}: {axis.name} is not a number: give {{choice: [...]}}")
    if kind in ("uniform", "normal") and axis.integer and not relative:
        raise SweepError(f"{where}: {axis.name} takes whole numbers: give integers or choice")
    if kind in ("uniform", "normal", "integers"):
        a, b = _pair(f"{where}.{kind}", params)
        a, b = _number(f"{where}.{kind}", a), _number(f"{where}.{kind}", b)
        if kind == "normal" and not b >= 0:
            raise SweepError(f"{where}.normal = {params}: the standard deviation must be >= 0")
        if kind != "normal" and not a <= b:
            raise SweepError(f"{where}.{kind} = {params} must be [low, high] with low <= high")
        if kind == "integers" and (int(a) != a or int(b) != b):
            raise SweepError(f"{where}.integers = {params} must be whole numbers")
        params = (int(a), int(b)) if kind == "integers" else (a, b)
    else:
        params = tuple(params)
    dist = Distribution(kind, tuple(params), clip)
    for v in dist.support():  # the ends of what it can draw are inside the axis's range
        if relative:
            check_factor(axis, v, f"{where}.{kind}")
        else:
            check_value(axis, v, f"{where}.{kind}")
    return Axis(axis, relative, distribution=dist)


def _pair(where: str, raw: Any) -> tuple[Any, Any]:
    if not isinstance(raw, list) or len(raw) != 2:
        raise SweepError(f"{where} must be a list of two numbers, got {raw!r}")
    return raw[0], raw[1]


def _passing(raw: Any) -> PassSpec:
    raw = _keys("spec", raw or {}, SPEC_KEYS)
    out = {}
    for key in SPEC_KEYS - {"ratings", "error_metric"}:
        if key in raw:
            out[key] = _number(f"spec.{key}", raw[key], 0.0)
    if "error_metric" in raw:
        metric = raw["error_metric"]
        if not isinstance(metric, str) or not is_metric(metric) or not metric.endswith("_deg"):
            degrees = sorted(m for m in METRIC_NAMES if m.endswith("_deg"))
            raise SweepError(f"spec.error_metric = {metric!r}: one of {degrees} (any move)")
        out["error_metric"] = metric
    if "ratings" in raw:
        if not isinstance(raw["ratings"], bool):
            raise SweepError(f"spec.ratings must be true or false, got {raw['ratings']!r}")
        out["ratings"] = raw["ratings"]
    return PassSpec(**out)


def _plots(raw: Any, axes: tuple[Axis, ...], sampled: bool) -> PlotSpec:
    raw = _keys("plots", raw or {}, PLOT_KEYS)
    names = [a.name for a in axes]
    heatmaps = []
    raw_maps = raw.get("heatmap", [])
    for i, hm in enumerate(raw_maps if isinstance(raw_maps, list) else [raw_maps]):
        where = f"plots.heatmap[{i}]" if isinstance(raw_maps, list) else "plots.heatmap"
        hm = _keys(where, hm, {"metric", "x", "y"})
        metric, x, y = hm.get("metric", "max_error_deg"), hm.get("x"), hm.get("y")
        for key, value in (("x", x), ("y", y)):
            if value not in names:
                raise SweepError(f"{where}.{key} = {value!r} is not an axis: {names}")
        if x == y:
            raise SweepError(f"{where}: x and y must be two different axes")
        if not isinstance(metric, str) or not is_metric(metric):
            raise SweepError(f"{where}.metric = {metric!r}: one of {sorted(METRIC_NAMES)}")
        heatmaps.append((metric, x, y))
    if "heatmap" not in raw and not sampled and len(names) >= 2:
        heatmaps.append(("max_error_deg", names[0], names[1]))
    histograms = raw.get("histograms", ["max_error_deg", "estimate_error_pct"] if sampled else [])
    if not isinstance(histograms, list) or not all(
        isinstance(h, str) and is_metric(h) for h in histograms
    ):
        raise SweepError(f"plots.histograms = {histograms!r}: a list of {sorted(METRIC_NAMES)}")
    return PlotSpec(tuple(heatmaps), tuple(histograms))


def _base(path: Path, raw: dict[str, Any]) -> tuple[ScenarioSpec, str]:
    if "scenario" not in raw:
        raise SweepError(f"{path}: 'scenario' (the base scenario file) is missing")
    if not isinstance(raw["scenario"], str):
        raise SweepError(f"scenario must be a file name, got {raw['scenario']!r}")
    scenario_path = find_file(raw["scenario"], path)
    try:
        base = load_scenario(scenario_path)
    except ScenarioError as err:
        raise SweepError(f"scenario {raw['scenario']}: {err}") from None
    if base.variants:
        raise SweepError(
            f"scenario {raw['scenario']} has variants: sweep them with a controller_config axis"
        )
    sc = base.scenario
    if sc.faults or sc.resets:
        raise SweepError(
            f"scenario {raw['scenario']}: faults and resets need the ROS graph; a sweep runs "
            "the ROS-free closed loop"
        )
    if "duration" in raw:
        duration = _number("duration", raw["duration"], 1e-3, 1e5)
        late = [t for t, *_ in (*sc.goals, *sc.payload_changes) if t > duration]
        if late:
            raise SweepError(f"duration = {duration:g} s ends before the event at {late[0]} s")
        base = replace(base, scenario=replace(sc, duration=duration))
    digest = hashlib.sha1(scenario_path.read_bytes())
    digest.update(repr(base.scenario.duration).encode())
    return base, digest.hexdigest()[:12]


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file (see the module docstring)."""
    path = find_file(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise SweepError(f"{path}: {err}") from None
    raw = _keys(str(path), raw, TOP_KEYS)
    base, digest = _base(path, raw)
    if ("grid" in raw) == ("random" in raw):
        raise SweepError(f"{path}: give either grid (the product of axes) or samples + random")
    sampled = "random" in raw
    section = raw["random" if sampled else "grid"]
    if not isinstance(section, dict) or not section:
        raise SweepError(f"empty sweep: {'random' if sampled else 'grid'} names no axis")
    axes = []
    for name, value in section.items():
        kind = resolve_axis(name)
        axes.append(_distribution(kind, value) if sampled else _grid_values(kind, value))
    samples = 0
    if sampled:
        if "samples" not in raw:
            raise SweepError("random needs samples: N (how many cases to draw)")
        samples = int(_number("samples", raw["samples"], 0, MAX_CASES))
        if samples == 0 or samples != raw["samples"]:
            raise SweepError(f"empty sweep: samples = {raw['samples']!r} (a whole number >= 1)")
    elif "samples" in raw:
        raise SweepError("samples is for a sampled sweep (random:), not a grid")
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"seed must be a whole number >= 0, got {seed!r}")
    axes_t = tuple(axes)
    spec = SweepSpec(
        name=str(raw.get("name", path.stem)),
        source=path,
        base=base,
        axes=axes_t,
        samples=samples,
        seed=seed,
        passing=_passing(raw.get("spec")),
        plots=_plots(raw.get("plots"), axes_t, sampled),
        digest=digest,
    )
    if spec.count > MAX_CASES:
        raise SweepError(f"{spec.count} cases: more than {MAX_CASES}; split the sweep")
    check_axes_fit_base(spec)
    return spec


def controller_file(name: str, sweep_source: Path) -> Path:
    """A controller parameter file: next to the sweep file, else in config/ (config/scenarios
    holds scenarios, never controller files)."""
    scenarios = (config_dir() / "scenarios").resolve()
    for candidate in (sweep_source.parent / name, config_dir() / name):
        if candidate.is_file() and candidate.resolve().parent != scenarios:
            return candidate.resolve()
    raise SweepError(
        f"controller_config {name!r} not found next to {sweep_source} or in {config_dir()}"
    )


def goal_events(spec: ScenarioSpec) -> list[tuple[float, tuple[ViaPoint, ...]]]:
    """The scenario's goals as (time, points), its start goal (at t = 0) first."""
    sc = spec.scenario
    return ([(0.0, sc.start_goal)] if sc.start_goal else []) + list(sc.goals)


def check_axes_fit_base(sweep: SweepSpec) -> None:
    """What the axes need of the base scenario: goals for move_time, one single-point goal
    for goal_deg (not with angle_deg: both set the target), controller files that exist,
    moves that end before the run does."""
    goals = goal_events(sweep.base)
    for axis in sweep.axes:
        if axis.name in ("move_time", "goal_deg") and not goals:
            raise SweepError(f"axis {axis.name}: the base scenario has no goal event")
        if axis.name == "goal_deg" and (len(goals) != 1 or len(goals[0][1]) != 1):
            raise SweepError(
                f"axis goal_deg: the base scenario has {len(goals)} goal event(s); goal_deg "
                "sets the target of a scenario with a single one-point goal"
            )
        if axis.name == "goal_deg" and any(a.name == "angle_deg" for a in sweep.axes):
            raise SweepError("axes goal_deg and angle_deg both set the target: give one")
        if axis.name == "controller_config":
            for name in _possible_values(axis):
                controller_file(name, sweep.source)
        if axis.name == "move_time":
            longest = max(_possible_values(axis))
            for t, _ in goals:
                end = t + longest
                if end > sweep.base.scenario.duration + 1e-9:
                    raise SweepError(
                        f"axis move_time = {longest:g} s: the move from t = {t:g} s would end "
                        f"at {end:g} s, after the run's end ({sweep.base.scenario.duration:g} "
                        "s); set a longer duration"
                    )


def _possible_values(axis: Axis) -> tuple[Any, ...]:
    if axis.distribution is None:
        return axis.values
    return axis.distribution.support()


def case_id(sweep: SweepSpec, values: tuple[tuple[str, Any], ...], index: int) -> str:
    """Stable across runs: the base scenario, the run length and the case's values (and, for
    a sampled sweep, its index: two draws may give the same values)."""
    key = repr((sweep.digest, sorted(values), index if sweep.sampled else None))
    return hashlib.sha1(key.encode()).hexdigest()[:12]


def iter_cases(sweep: SweepSpec) -> Iterator[Case]:
    """The cases in order (lazily): the grid's product, or the samples drawn row by row (so
    the first N cases of a larger ``samples`` are the same)."""
    names = [a.name for a in sweep.axes]
    if not sweep.sampled:
        for i, combo in enumerate(itertools.product(*(a.values for a in sweep.axes))):
            values = tuple(zip(names, combo, strict=True))
            yield Case(i, values, case_id(sweep, values, i))
        return
    rng = np.random.default_rng(sweep.seed)
    for i in range(sweep.samples):
        drawn = []
        for axis in sweep.axes:
            assert axis.distribution is not None
            value = axis.distribution.draw(rng)
            where = f"random.{axis.name} (sample {i})"
            if axis.relative:
                value = check_factor(axis.kind, value, where)
            else:
                value = check_value(axis.kind, value, where)
            drawn.append((axis.name, value))
        values = tuple(drawn)
        yield Case(i, values, case_id(sweep, values, i))


__all__ = [
    "Axis",
    "Case",
    "Distribution",
    "PassSpec",
    "PlotSpec",
    "SweepSpec",
    "case_id",
    "check_axes_fit_base",
    "controller_file",
    "find_file",
    "goal_events",
    "iter_cases",
    "load_sweep",
]
