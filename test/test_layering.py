"""The house's rooms import one way: contract <- model <- laws <- nodes <- runs <- design <-
bags <- analysis <- sweeps / viewer <- identification / score <- cli, and the ROS-free rooms
never import ROS.

Every import statement of every module counts, also those inside functions (a lazy import is
still a dependency). A second check imports each ROS-free module in a fresh interpreter and
looks for rclpy in ``sys.modules`` (an import through another module counts too).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mm_msgs_py", "mm_sim", "mm_control")

# room (a module-name prefix) -> rank; a module may import only from rooms of lower or equal
# rank (equal: another room of the same layer, e.g. the plant node and the controller nodes).
ROOMS: dict[str, int] = {
    "mm_msgs_py": 0,  # contract
    "mm_sim.model": 1,  # model
    "mm_sim.viz": 1,  # the 3-D scene's geometry and URDF (beside the model)
    "mm_control.laws": 2,  # laws
    "mm_sim.node": 3,  # nodes
    "mm_control.nodes": 3,
    "mm_control.runs": 4,  # runs
    "mm_control.design": 5,  # design (linear analysis)
    "mm_control.bags": 6,  # bags
    "mm_control.analysis": 7,  # analysis
    "mm_control.sweeps": 8,  # sweeps (many ROS-free runs, their rows and figures)
    "mm_control.viewer": 8,  # seeing the arm: mm_arm urdf / animate / view
    "mm_control.score": 9,  # score (controllers ranked on a suite; its fault cases in the graph)
    "mm_control.identification": 9,  # identification (reads bags, simulates, uses sweeps)
    "mm_control.cli": 10,  # cli
    # the package roots only hold a docstring: they are below everything
    "mm_sim": -1,
    "mm_control": -1,
}
ROS_FREE = (
    "mm_sim.model",
    "mm_sim.viz",
    "mm_control.laws",
    "mm_control.analysis",
    "mm_control.design",
    "mm_control.sweeps",
    "mm_control.identification",
)
ROS_PACKAGES = ("rclpy", "rosidl_runtime_py", "std_msgs", "sensor_msgs", "trajectory_msgs")
# ROS-free modules of rooms that also hold nodes: checked for rclpy at import too
ROS_FREE_MODULES = (
    "mm_msgs_py.topics",
    "mm_msgs_py.marker_cdr",
    "mm_control.viewer.command",
    "mm_control.viewer.snapshot",
    "mm_msgs_py.units",
    "mm_msgs_py.validation",
    "mm_msgs_py.metrics",
    "mm_control.runs.closed_loop",
    "mm_control.runs.scenarios",
    "mm_control.runs.scenario_file",
    "mm_control.runs.scenario_run",
    "mm_control.bags.reader",
)


def room_of(module: str) -> str | None:
    """The longest room prefix of a module name (None: not one of the project's)."""
    matches = [r for r in ROOMS if module == r or module.startswith(r + ".")]
    return max(matches, key=len) if matches else None


def modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def imports_of(module: str, path: Path) -> list[tuple[int, str]]:
    """(line, imported module) of every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            # "from pkg import sub" imports the submodule when there is one
            out += [(node.lineno, f"{base}.{alias.name}") for alias in node.names]
            out.append((node.lineno, base))
    return out


ALL = modules()


def test_every_module_of_the_project_sits_in_a_room():
    assert len(ALL) > 60  # (the walk found the project)
    homeless = [m for m in ALL if room_of(m) is None]
    assert homeless == []


@pytest.mark.parametrize("module", sorted(ALL))
def test_a_module_imports_only_from_its_own_layer_or_below(module: str):
    own = ROOMS[room_of(module)]
    upward = []
    for line, name in imports_of(module, ALL[module]):
        room = room_of(name)
        if room is not None and ROOMS[room] > own and not name.startswith(module + "."):
            upward.append(f"{ALL[module].relative_to(ROOT)}:{line} imports {name} ({room})")
    assert upward == []


@pytest.mark.parametrize("module", sorted(m for m in ALL if room_of(m) in ROS_FREE))
def test_a_ros_free_room_has_no_ros_import_anywhere(module: str):
    ros = [
        f"{ALL[module].relative_to(ROOT)}:{line} imports {name}"
        for line, name in imports_of(module, ALL[module])
        if name.split(".")[0] in ROS_PACKAGES
    ]
    assert ros == []


def test_importing_the_ros_free_modules_loads_no_rclpy():
    names = sorted(m for m in ALL if room_of(m) in ROS_FREE) + list(ROS_FREE_MODULES)
    code = (
        "import importlib, sys\n"
        f"for name in {names!r}:\n"
        "    importlib.import_module(name)\n"
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {ROS_PACKAGES!r}))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_the_checker_sees_an_upward_import_and_a_lazy_ros_import(tmp_path: Path):
    # (the checks above must be able to fail: a law that imports a node, lazily, and rclpy)
    source = tmp_path / "bad_law.py"
    source.write_text(
        "def f():\n    from mm_control.nodes import tracking_node\n    import rclpy.node\n"
    )
    found = imports_of("mm_control.laws.bad_law", source)
    assert (2, "mm_control.nodes.tracking_node") in found and (3, "rclpy.node") in found
    assert ROOMS[room_of("mm_control.nodes.tracking_node")] > ROOMS["mm_control.laws"]


def project_module(name: str) -> str | None:
    """The project module an imported name lands in: its longest prefix that is a module
    ("from pkg.mod import func" imports pkg.mod)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in ALL:
            return ".".join(parts[:k])
    return None


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative): each
    is a set of modules that import one another, directly or around a loop."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))
    return cycles


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports (every import statement, lazy ones too)."""
    graph = {}
    for module, path in ALL.items():
        targets = {project_module(name) for _, name in imports_of(module, path)}
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


def test_no_module_imports_itself_around_a_loop():
    # a lazy import inside a function is still a cycle: the modules cannot be understood
    # (or moved) one without the other
    assert import_cycles(import_graph()) == []


def test_the_cycle_finder_sees_a_loop_of_three_and_a_pair():
    graph = {
        "a": {"b"},
        "b": {"c"},
        "c": {"a", "d"},
        "d": set(),
        "e": {"f"},
        "f": {"e", "d"},
    }
    assert sorted(import_cycles(graph)) == [["a", "b", "c"], ["e", "f"]]
    assert import_cycles({"a": {"b"}, "b": set()}) == []
