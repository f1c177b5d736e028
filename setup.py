"""ament_python package mm_arm: also installable with plain pip (console scripts on PATH)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "mm_arm"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(
        include=["mm_msgs_py", "mm_msgs_py.*", "mm_sim", "mm_sim.*", "mm_control", "mm_control.*"]
    ),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
        (f"share/{PACKAGE}/config/sweeps", glob("config/sweeps/*.yaml")),
        (f"share/{PACKAGE}/config/score", glob("config/score/*.yaml")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
    ],
    package_data={"mm_sim": ["py.typed"], "mm_control": ["py.typed"], "mm_msgs_py": ["py.typed"]},
    python_requires=">=3.10",
    install_requires=[
        "numpy",
        "scipy",
        "PyYAML",
        "rosbags>=0.11.9,<0.12",
        "mcap>=1.6,<2",  # Writer.flush (a chunk on time), tested with 1.6.0
        "mcap-ros2-support>=0.5",
        "matplotlib>=3.7",
        "control>=0.10",
    ],
    extras_require={
        # A machine without a system ROS 2 install gets rclpy and the messages as wheels.
        "ros-wheels": [
            "ros-rclpy",
            "ros-std-msgs",
            "ros-sensor-msgs",
            "ros-trajectory-msgs",
            "ros-rosgraph-msgs",
            "ros-diagnostic-msgs",
            "ros-std-srvs",
            "ros-rmw-fastrtps-cpp",
            "ros-visualization-msgs",
        ],
        "test": ["pytest", "ruff", "control>=0.10"],
        # `mm_arm sweep --backend ray`: the cases as Ray tasks, locally or on a cluster
        "ray": ["ray>=2.9"],
        # `mm_arm view`: the scene live or from a bag over the Foxglove WebSocket protocol
        "viz": ["foxglove-sdk>=0.30", "websockets>=12"],  # (websockets: the test's client)
    },
    zip_safe=True,
    maintainer="mm_arm developers",
    maintainer_email="mm-arm@example.com",
    description="ROS 2 emulation of the Delft robot arm macro-micro joint and its controllers",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "mm_plant = mm_sim.node.plant_node:main",
            "mm_recorder = mm_control.bags.recorder_node:main",
            "mm_planner = mm_control.nodes.planner_node:main",
            "mm_viz = mm_sim.node.viz_node:main",
            "mm_tracking_controller = mm_control.nodes.tracking_node:main",
            "mm_balancing_controller = mm_control.nodes.balancing_node:main",
            "mm_stack = mm_control.cli:stack_main",
            "mm_arm = mm_control.cli:main",
        ],
    },
)
