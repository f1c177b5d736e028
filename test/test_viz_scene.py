"""The 3-D scene's geometry (ROS-free): what it draws is the plant's physics and parameters."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

from mm_sim.model.params import LinkParams, PlantParams
from mm_sim.viz.scene import (
    JointGeometry,
    JointScene,
    SceneState,
    angle_of_orientation,
    link_orientation,
    payload_diameter,
    spring_color,
)
from mm_sim.viz.urdf import joint_urdf

PARAMS = PlantParams()


def by_ns(shapes):
    return {s.ns: s for s in shapes}


def state(phi=1.0, a=0.1, force=20.0, mass=2.0, ref=math.nan, m_hat=math.nan, held=False):
    return SceneState(0, phi, a, force, mass, ref, m_hat, held)


@pytest.mark.parametrize("phi", np.linspace(0.0, math.pi, 13))
def test_the_link_orientation_gives_back_the_angle_and_points_the_link_at_it(phi):
    q = link_orientation(phi)
    assert abs(angle_of_orientation(q) - phi) < 1e-12
    shapes = by_ns(JointScene(JointGeometry.from_params(PARAMS)).shapes(state(phi=phi)))
    tip = np.array(shapes["payload"].position)
    l_len = PARAMS.link.link_length
    assert np.allclose(tip, [l_len * math.sin(phi), 0.0, l_len * math.cos(phi)], atol=1e-12)
    # the link cylinder's centre is half way to the payload
    assert np.allclose(shapes["link"].position, tip / 2, atol=1e-12)


def test_a_longer_link_is_drawn_longer_and_the_nut_where_the_truth_puts_it():
    long = replace(PARAMS, link=LinkParams(link_length=0.8))
    shapes = by_ns(JointScene(JointGeometry.from_params(long)).shapes(state(phi=math.pi / 2)))
    assert shapes["link"].scale[2] == pytest.approx(0.8, abs=1e-12)
    assert shapes["payload"].position[0] == pytest.approx(0.8, abs=1e-12)
    shapes = by_ns(JointScene(JointGeometry.from_params(PARAMS)).shapes(state(a=0.1234)))
    assert shapes["nut"].position[2] == 0.1234


@pytest.mark.parametrize("phi,a", [(0.3, 0.05), (1.2, 0.184), (2.6, 0.24)])
def test_the_drawn_spring_gives_the_plants_torque_and_screw_force(phi, a):
    # (a zero-free-length spring from the anchor to the nut, as drawn: its torque on the link
    # about +y is -k a r sin(phi), its load along the screw k (a - r cos(phi)), eq. 2-1/2-2)
    g = JointGeometry.from_params(PARAMS)
    coil = g.spring_coil(phi, a)
    anchor, nut = np.array(coil[0]), np.array(coil[-1])
    k, r = PARAMS.link.spring_stiffness, PARAMS.link.spring_radius
    force_on_anchor = k * (nut - anchor)
    torque_y = anchor[2] * force_on_anchor[0] - anchor[0] * force_on_anchor[2]
    assert torque_y == pytest.approx(-k * a * r * math.sin(phi), rel=1e-12)
    # the spring pulls the nut down the screw by -force_on_anchor: the load k (a - r cos phi)
    force_on_nut = -force_on_anchor
    assert -force_on_nut[2] == pytest.approx(k * (a - r * math.cos(phi)), rel=1e-12)
    assert np.linalg.norm(anchor) == pytest.approx(r, rel=1e-12)


def test_colours_and_sizes_show_the_state():
    scene = JointScene(JointGeometry.from_params(PARAMS))
    free = by_ns(scene.shapes(state(held=False)))
    held = by_ns(scene.shapes(state(held=True, m_hat=1.9, ref=1.01)))
    assert free["link"].color[0] < 0.5 < held["link"].color[0]  # red while held
    assert "nut_target" not in free  # no estimate yet: no ghost
    a_hat = 1.9 * 9.8 * 0.4 / (568.0 * 0.075)
    assert held["nut_target"].position[2] == pytest.approx(a_hat, rel=1e-12)
    assert held["nut_target"].color[3] < 0.5  # a ghost
    assert "m_hat 1.90 kg" in held["text"].text and "e +0.573 deg" in held["text"].text
    # a steel sphere of 2 kg is 78.7 mm across; more mass, a bigger sphere
    assert payload_diameter(2.0) == pytest.approx(0.0787, abs=5e-4)
    assert payload_diameter(0.35) < payload_diameter(2.0)
    slack, taut = spring_color(0.0, 100.0), spring_color(150.0, 100.0)
    assert slack[0] == 0.0 and slack[2] == 1.0 and taut[0] == 1.0 and taut[2] == 0.0


def test_the_urdf_has_the_joints_mm_viz_names_with_the_plants_limits():
    long = replace(PARAMS, link=LinkParams(link_length=0.55))
    robot = ET.fromstring(joint_urdf(long))
    joints = {j.get("name"): j for j in robot.iter("joint")}
    link, nut = joints["link"], joints["nut"]
    assert link.get("type") == "revolute" and nut.get("type") == "prismatic"
    assert float(link.find("limit").get("lower")) == pytest.approx(PARAMS.stops.link_min, 1e-5)
    assert float(link.find("limit").get("upper")) == pytest.approx(PARAMS.stops.link_max, 1e-5)
    assert float(nut.find("limit").get("upper")) == pytest.approx(PARAMS.stops.nut_max, 1e-5)
    payload = joints["payload_mount"].find("origin").get("xyz").split()
    assert float(payload[2]) == pytest.approx(0.55)
    links = {e.get("name") for e in robot.iter("link")}
    assert {"base", "arm", "payload", "screw", "nut"} <= links


def test_the_shipped_urdf_is_the_one_the_command_makes():
    from pathlib import Path

    shipped = Path(__file__).resolve().parents[1] / "urdf" / "mm_joint.urdf"
    assert shipped.read_text() == joint_urdf(PARAMS), (
        "regenerate: mm_arm urdf -o urdf/mm_joint.urdf"
    )
