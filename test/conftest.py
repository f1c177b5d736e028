"""Test set-up: DDS stays on this machine, each run picks its own domain, one rclpy context."""

from __future__ import annotations

import os
import random
from collections.abc import Iterator

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(1, 100)))


@pytest.fixture(scope="session")
def ros() -> Iterator[None]:
    """rclpy initialised once for the session (nodes are created and destroyed per test)."""
    rclpy = pytest.importorskip("rclpy")
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture
def namespace(request: pytest.FixtureRequest) -> str:
    """A namespace per test, so one test's topics never reach another's nodes."""
    return "/t_" + "".join(c if c.isalnum() else "_" for c in request.node.name)[:60]


@pytest.fixture
def executor(ros: None) -> Iterator[object]:
    """A SingleThreadedExecutor; the nodes added to it are destroyed afterwards."""
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor()
    yield ex
    for node in list(ex.get_nodes()):
        ex.remove_node(node)
        node.destroy_node()
    ex.shutdown()
