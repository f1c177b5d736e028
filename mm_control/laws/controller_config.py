"""Whole-controller configurations: 'the report's chapter 5 choice' and 'our default'.

A ``ControllerConfig`` names the law (feedback linearization or a chapter-3 linear scheme),
the gains of both axes, the payload estimator, the velocity source and the initial mass
estimate; ``build_controllers`` turns it into the two law objects
(``update(t, dt, measurement) -> volts``) on a nominal ``VoltageModel``.

``report_chapter5_config()``: the report's chapter-5 algorithm as written. Feedback
linearization, K_p = diag(49, 16), K_d = diag(14, 8), lambda = (1, 0.1); the sliding-mode
relay switches the model's payload between the estimator's bounds (0.35 kg when s Y > 0, else
2 kg: ``sm_relay: bounds``, no boundary layer), filtered by 10/(s+10), and that filtered
estimate is what both laws use; the nut target is stepped to m_hat g l / (k r) (no reference
filter). On the chapter-5 move (2 kg unknown, from 0.35 kg, 60 -> 90 deg in 3 s, 1 kHz,
back-EMF velocity) it gives a 4.09 deg peak error (report figure 5-2: about 4.1), m_hat(1.5 s)
= 1.89 kg, 0.74 deg at the move's end (the report's continuous simulation: 0.3 deg; sampling
the relay at 1 kHz with the amplifier's back-EMF noise and lag keeps the mean of the relay,
the estimate, about 0.1 kg short of 2 kg) and commands of at most 14.2 / 13.0 V.

``report_chapter5_tuned_config()``: the same gains with three changes. The relay is centred on
the estimate (m_hat -+ 1.65 kg: a symmetric sign-gradient law, where relay levels at the range
ends bias the mean towards the range centre), a boundary layer sat(s Y / 500) replaces sgn
(the report assumed noiseless measurements; with the back-EMF noise, about 0.5 rad/s after
the amplifier's filter, a pure sgn switches on noise whenever s is near zero, and with the
estimate at the 2 kg bound those switches only pull it down), and a nut reference filter
(w_n = 10 rad/s, 0.45 m/s, 5 m/s^2) in place of the stepped target. The same move: 2.74 deg
peak, m_hat within 5 % from 1.08 s, 0.16 deg at the move's end, the nut within 0.33 mm of the
estimate's balance point; the price is the macro command at the 27.5 V rail while the nut
follows its filtered reference.

``default_config()``: our tuning. Feedback linearization with a stiffer micro loop
(K_p = 2500, K_d = 100: double pole at -50 rad/s) and least-squares estimation (H(s) =
200/(s+200), forgetting 0.2 s, covariance reset when |eps_f| > 1 V: at the start and at a pick
or place; in tracking and holding |eps_f| stays below 0.4 V; P(0) = P_max = 100 kg^2/(V^2 s),
so the first 30 ms of a move learn the payload: holding, the forgetting keeps P near
1/(W^2 T_f), far below the ceiling, so the estimate is no noisier at rest),
and a macro loop K_p = 400, K_d = 40 (-20 rad/s) behind a 20 rad/s, 0.3 m/s, 3 m/s^2 reference
filter: the 0.152 m nut travel from the 0.35 kg to the 2 kg balance point takes about 0.65 s
at up to 0.3 m/s (22 V of back-EMF at that speed: the macro command peaks at 22.6 V of 27.5 V).
Its estimate is bounded to 0.1..3 kg, wider than the payloads (0.35..2 kg), because on the real
arm it estimates the effective payload: with the controllers on the nominal model, a spring k
and a link length l off by factors (k/k_nom, l/l_nom) make the micro row see
m_eff = m (l/l_nom)(k_nom/k) (2.33 kg for 2 kg with k -10 %, l +5 %), and the nut target
m_eff g l_nom/(k_nom r) is then the true balance point m g l/(k r). Clamped at 2 kg, the nut
ended 30 mm short of it (``config/scenarios/mismatch.yaml``, docs/controllers.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from mm_control.laws.balancing import BalanceReferenceConfig, BalancingConfig, BalancingController
from mm_control.laws.estimators import EstimatorConfig, make_estimator
from mm_control.laws.feedback_linearization import AxisGains
from mm_control.laws.linear_schemes import (
    SCHEMES,
    LinearMacroController,
    LinearMicroController,
    LinearSchemeGains,
    table_3_4_gains,
)
from mm_control.laws.measurement import MeasurementConfig
from mm_control.laws.model import VoltageModel
from mm_control.laws.plugins import LawContext, PluginLaw, build_plugin, is_plugin_path, load_law
from mm_control.laws.supervisor import SupervisorConfig
from mm_control.laws.tracking import TrackingConfig, TrackingController
from mm_msgs_py.dotted import config_from_values, flatten
from mm_msgs_py.validation import ParameterError, Validated, quantity
from mm_sim.model.params import PlantParams

LAWS = ("feedback_linearization", "linear")  # or a plug-in 'package.module:Class' (plugins)
LAW_PARAMETERS = "law_parameters."  # the dotted prefix of a plug-in law's parameters
# our estimator (see the module docstring): least squares, P(0) = P_max = 100, the effective
# payload in 0.1..3 kg (``EstimatorConfig()`` itself keeps the report's 0.35..2 kg, P = 10)
DEFAULT_ESTIMATOR = EstimatorConfig(
    kind="least_squares",
    mass_min=0.1,
    mass_max=3.0,
    ls_filter_bandwidth=200.0,
    ls_initial_covariance=100.0,
    ls_max_covariance=100.0,
    ls_forgetting_time=0.2,
    ls_reset_threshold=1.0,
)


@dataclass(frozen=True)
class ControllerConfig(Validated):
    """Everything both controller nodes need (the nodes' parameters map onto these fields)."""

    law: str = "feedback_linearization"
    scheme: str = "balancing_tracking"
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    balancing: BalancingConfig = field(default_factory=BalancingConfig)
    linear: LinearSchemeGains | None = None  # None: table 3-4's gains for ``scheme``
    estimator: EstimatorConfig = field(default_factory=lambda: DEFAULT_ESTIMATOR)
    measurement: MeasurementConfig = field(default_factory=MeasurementConfig)
    initial_mass_estimate: float = quantity(0.35, "kg", 0.0, 10.0, "m_hat before any estimate")
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    # a plug-in law's Parameters (``law: package.module:Class``; None: its defaults)
    law_parameters: Any = None

    def check_consistency(self) -> None:
        if is_plugin_path(self.law):
            cls = load_law(self.law)
            if self.law_parameters is None:
                object.__setattr__(self, "law_parameters", cls.Parameters())
            elif not isinstance(self.law_parameters, cls.Parameters):
                raise ParameterError(
                    f"ControllerConfig.law_parameters is a {type(self.law_parameters).__name__}"
                    f", not {self.law}'s {cls.Parameters.__name__}"
                )
        elif self.law not in LAWS:
            raise ParameterError(
                f"ControllerConfig.law = {self.law!r} is not one of {LAWS} nor a plug-in "
                "'package.module:Class'"
            )
        elif self.law_parameters is not None:
            raise ParameterError(
                f"ControllerConfig.law_parameters are for a plug-in law, not {self.law!r}"
            )
        if self.scheme not in SCHEMES:
            raise ParameterError(
                f"ControllerConfig.scheme = {self.scheme!r} is not one of {SCHEMES}"
            )
        est = self.estimator
        if not est.mass_min <= self.initial_mass_estimate <= est.mass_max:
            # (it would be clamped into the bounds without a word: say so instead)
            raise ParameterError(
                f"ControllerConfig.initial_mass_estimate = {self.initial_mass_estimate} kg is "
                f"outside estimator.mass_min..mass_max = [{est.mass_min}, {est.mass_max}] kg "
                "(widen the bounds for such a payload)"
            )
        if self.law != "linear" and self.scheme != "balancing_tracking":
            raise ParameterError(
                "ControllerConfig: feedback linearization (and a plug-in law beside it) is "
                f"built on the balancing_tracking scheme (report chapter 4), not {self.scheme!r}"
            )

    @property
    def linear_gains(self) -> LinearSchemeGains:
        return self.linear if self.linear is not None else table_3_4_gains(self.scheme)


def report_chapter5_config() -> ControllerConfig:
    """The report's chapter 5: FL + the relay between the bounds, K_p = diag(49, 16),
    K_d = diag(14, 8), lambda = (1, 0.1), 10/(s+10), the nut target stepped."""
    return ControllerConfig(
        tracking=TrackingConfig(gains=AxisGains(kp=49.0, kd=14.0, lam=1.0)),
        balancing=BalancingConfig(
            gains=AxisGains(kp=16.0, kd=8.0, lam=0.1),
            reference=BalanceReferenceConfig(filtered=False),
        ),
        estimator=EstimatorConfig(kind="sliding_mode", sm_relay="bounds"),
    )


def report_chapter5_tuned_config() -> ControllerConfig:
    """The report's gains with a centred relay, a boundary layer and a nut reference filter."""
    return ControllerConfig(
        tracking=TrackingConfig(gains=AxisGains(kp=49.0, kd=14.0, lam=1.0)),
        balancing=BalancingConfig(
            gains=AxisGains(kp=16.0, kd=8.0, lam=0.1),
            reference=BalanceReferenceConfig(bandwidth=10.0, max_speed=0.45, max_accel=5.0),
        ),
        estimator=EstimatorConfig(kind="sliding_mode", sm_boundary_layer=500.0),
    )


def default_config() -> ControllerConfig:
    """Our best tuning (see the module docstring)."""
    return ControllerConfig(
        tracking=TrackingConfig(gains=AxisGains(kp=2500.0, kd=100.0, lam=0.0)),
        balancing=BalancingConfig(
            gains=AxisGains(kp=400.0, kd=40.0, lam=0.0),
            reference=BalanceReferenceConfig(bandwidth=20.0, max_speed=0.3, max_accel=3.0),
        ),
        estimator=DEFAULT_ESTIMATOR,
    )


def linear_scheme_config(scheme: str, known_mass: float | None = None) -> ControllerConfig:
    """A chapter-3 scheme with table 3-4's gains. ``known_mass``: the report's 'observable'
    payload (fixed m_hat, used by balancing_tracking's target); None = the initial estimate."""
    return ControllerConfig(
        law="linear",
        scheme=scheme,
        estimator=EstimatorConfig(kind="none"),
        initial_mass_estimate=0.35 if known_mass is None else known_mass,
    )


def controller_config_from_values(
    values: dict[str, Any], base: ControllerConfig | None = None
) -> ControllerConfig:
    """The ``ControllerConfig`` of dotted parameter values (a parameter file's, overrides) over
    ``base`` (default: ``default_config()``), validated as the nodes read them; for a plug-in
    ``law`` its ``law_parameters.*`` are the fields of the class's ``Parameters`` (a name that
    is none of them is an error naming the law's fields)."""
    base = base or default_config()
    law = values.get("law", base.law)
    if is_plugin_path(law):
        if base.law != law or base.law_parameters is None:
            base = replace(base, law=law, law_parameters=load_law(law).Parameters())
    elif base.law_parameters is not None:
        base = replace(base, law_parameters=None)
    known = flatten(base)
    extra = sorted(k for k in values if k.startswith(LAW_PARAMETERS) and k not in known)
    if extra:
        fields = sorted(k[len(LAW_PARAMETERS) :] for k in known if k.startswith(LAW_PARAMETERS))
        whose = f"law {law!r}" if is_plugin_path(law) else f"the shipped law {law!r}"
        raise ParameterError(
            f"{', '.join(extra)}: no such parameter of {whose} (its law_parameters: "
            f"{', '.join(fields) or 'none'})"
        )
    return config_from_values(base, values)


@dataclass
class ControllerPair:
    """The two laws of one configuration: ``micro`` (runs the estimator) and ``macro``."""

    micro: TrackingController | LinearMicroController | PluginLaw
    macro: BalancingController | LinearMacroController | PluginLaw
    config: ControllerConfig
    model: VoltageModel


def controller_file_values(path: str | Path) -> dict[str, Any]:
    """The dotted parameter values of a controller parameter file (``config/controllers.yaml``
    style: sections with ``ros__parameters``, nested YAML), without ROS; later sections win."""
    raw = yaml.safe_load(Path(path).read_text()) or {}
    values: dict[str, Any] = {}
    for section in raw.values() if isinstance(raw, dict) else ():
        if isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict):
            values.update(_dotted(section["ros__parameters"]))
    return values


def _dotted(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_dotted(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def nominal_model() -> PlantParams:
    """The model the controllers believe by default: the report's parameters."""
    return PlantParams()


def build_controllers(
    config: ControllerConfig, model_params: PlantParams | None = None
) -> ControllerPair:
    """The micro and macro law objects of ``config`` on the nominal model ``model_params``."""
    model = VoltageModel(model_params)
    m0 = config.initial_mass_estimate
    estimator = make_estimator(config.estimator, model, m0)
    if is_plugin_path(config.law):
        axes = load_law(config.law).axes
        p = model_params or nominal_model()

        def plugin(axis: str) -> PluginLaw:
            context = LawContext(axis, model, m0, p.control_period, config)
            return build_plugin(config.law, config.law_parameters, context)

        micro_law: TrackingController | PluginLaw = (
            plugin("tracking")
            if "tracking" in axes
            else TrackingController(config.tracking, model, estimator)
        )
        macro_law: BalancingController | PluginLaw = (
            plugin("balancing")
            if "balancing" in axes
            else BalancingController(config.balancing, model, m0)
        )
        return ControllerPair(micro_law, macro_law, config, model)
    if config.law == "feedback_linearization":
        micro: TrackingController | LinearMicroController = TrackingController(
            config.tracking, model, estimator
        )
        macro: BalancingController | LinearMacroController = BalancingController(
            config.balancing, model, m0
        )
    else:
        gains = config.linear_gains
        micro = LinearMicroController(config.scheme, gains, model, estimator)
        macro = LinearMacroController(config.scheme, gains, model, m0)
    return ControllerPair(micro, macro, config, model)
