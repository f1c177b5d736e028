"""The parameters both controller nodes declare, and the values read from them.

The whole ``ControllerConfig`` (dotted names; defaults = our best controller, as in
``config/controllers.yaml``), what the laws believe the arm is (``model.<dotted physics
name>``: the nominal, the report's, model unless set; a plant with other physics is a model
mismatch), and the sampling facts both nodes need. A plug-in ``law`` (``package.module:Class``)
adds its ``Parameters`` as ``law_parameters.*`` (declared once ``law`` is read). All are
read-only at run time. The four sampling ones are typed by rclpy (1 is not a float there);
their ranges are checked again here, as every value is.
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import Any

from mm_control.laws.controller_config import (
    LAW_PARAMETERS,
    ControllerConfig,
    controller_config_from_values,
    default_config,
    nominal_model,
)
from mm_control.laws.plugins import is_plugin_path
from mm_msgs_py.parameters import declare, declare_config, finish_parameters, read_config
from mm_msgs_py.qos import STREAM_DEPTH, declare_stream_depth
from mm_msgs_py.realtime_settings import declare_realtime
from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError, spec_of
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import unknown_physics

DEFAULT_MAX_FEEDBACK_AGE = 0.02  # s


@dataclasses.dataclass(frozen=True)
class ControllerSettings:
    """What a controller node was configured with."""

    config: ControllerConfig  # the laws, the estimator, the supervisor, the measurement
    model_params: PlantParams  # the arm the laws believe in
    control_period: float  # T [s], in [1e-5, 0.1]
    transmission: Transmission  # the encoders (counts_per_turn)
    max_feedback_age: float  # [s], in [0, 10]; 0 = off (real time only)
    state_decimation: int  # ~/state on every Nth answered sample, in [1, 1e6]
    stream_depth: int = STREAM_DEPTH  # the per-sample publishers' history depth, in [1, 1e5]


def declare_and_read(node: Any) -> ControllerSettings:
    """Declare the controller parameters on ``node`` (descriptions, ranges, read-only; an
    override naming none of them is warned about) and read them, each validated."""
    declare_config(node, default_config())
    declare_config(node, nominal_model(), prefix="model.")
    declare(
        node,
        "control_period",
        0.001,
        "T: the plant's sample and command period [s]",
        low=1e-5,
        high=0.1,
        dynamic_typing=False,
    )
    cpt = spec_of(Transmission, "counts_per_turn")
    declare(
        node,
        "counts_per_turn",
        512,
        f"{cpt.doc} (the plant's)",
        low=cpt.low,
        high=cpt.high,
        dynamic_typing=False,
    )
    declare(
        node,
        "max_feedback_age",
        DEFAULT_MAX_FEEDBACK_AGE,
        "real time: a sample this much later than the timeliest recent one is not answered [s]",
        low=0.0,
        high=10.0,
        dynamic_typing=False,
    )
    # (1: all; recording and analysis want them all)
    declare(
        node,
        "state_decimation",
        1,
        "publish ~/state on every Nth answered sample (1: all)",
        low=1,
        high=10**6,
        dynamic_typing=False,
    )
    base = default_config()
    law = node.get_parameter("law").value
    if is_plugin_path(law):  # a plug-in law: its Parameters' fields, law_parameters.*
        base = controller_config_from_values({"law": law})
        declare_config(node, base.law_parameters, prefix=LAW_PARAMETERS)
    config = read_config(node, base)
    unknown_physics(node._parameter_overrides, prefix="model.")
    model_params = read_config(node, nominal_model(), prefix="model.")
    period = node.get_parameter("control_period").value
    if not isinstance(period, numbers.Real) or not 1e-5 <= period <= 0.1:
        raise ParameterError(f"control_period = {period!r} s is outside [1e-05, 0.1] s")
    transmission = Transmission(counts_per_turn=node.get_parameter("counts_per_turn").value)
    max_age = node.get_parameter("max_feedback_age").value
    if not isinstance(max_age, numbers.Real) or not 0.0 <= max_age <= 10.0:
        raise ParameterError(f"max_feedback_age = {max_age!r} s is outside [0, 10] s")
    every = node.get_parameter("state_decimation").value
    if not isinstance(every, int) or not 1 <= every <= 10**6:
        raise ParameterError(f"state_decimation = {every!r} is not a whole number in [1, 1e6]")
    declare_realtime(node)  # thread_priority, cpu_affinity, ...: applied by run_nodes
    depth = declare_stream_depth(node)  # (mm_arm up --realtime: REALTIME_STREAM_DEPTH)
    finish_parameters(node)  # ranges and read-only for `ros2 param describe`; typos warned
    return ControllerSettings(
        config, model_params, float(period), transmission, float(max_age), every, depth
    )


__all__ = ["DEFAULT_MAX_FEEDBACK_AGE", "ControllerSettings", "declare_and_read"]
