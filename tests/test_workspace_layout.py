"""The colcon-installed workspace, checked the way ros2 run and a Jazzy user see it."""

from __future__ import annotations

import os

import pytest
from rosutil import REPO, ros_available

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

PACKAGES = {
    "tog_msgs": "ament_cmake",
    "tog_ros": "ament_python",
    "tog_sim": "ament_python",
    "tog_synergy": "ament_python",
    "tog_policy": "ament_python",
    "tog_bringup": "ament_python",
}


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_package_is_in_the_ament_index(package):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = get_package_prefix(package)
    assert prefix.startswith(str(REPO / "ros2_ws" / "install")), prefix
    assert os.path.isfile(os.path.join(get_package_share_directory(package), "package.xml"))


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_package_xml_is_format_3_with_real_dependencies(package):
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(REPO / "ros2_ws" / "src" / package / "package.xml"))
    assert pkg.package_format == 3
    assert pkg.get_build_type() == PACKAGES[package]
    deps = {d.name for d in pkg.build_depends + pkg.exec_depends + pkg.buildtool_depends}
    if package == "tog_msgs":
        assert {"rosidl_default_generators", "std_msgs", "geometry_msgs"} <= deps
    elif package == "tog_ros":  # the plumbing below the nodes: no messages of ours
        assert "rclpy" in deps and not any(d.startswith("tog_") for d in deps), deps
        marker = REPO / "ros2_ws" / "src" / package / "resource" / package
        assert marker.is_file()
    else:
        assert {"rclpy", "tog_msgs", "tog_ros"} <= deps
        marker = REPO / "ros2_ws" / "src" / package / "resource" / package
        assert marker.is_file()


@pytest.mark.parametrize(("package", "executable"), [("tog_sim", "describe"), ("tog_policy", "doctor"),
                                                        ("tog_bringup", "bringup")])
def test_executables_land_in_lib_pkg(package, executable):
    from ament_index_python.packages import get_package_prefix

    path = os.path.join(get_package_prefix(package), "lib", package, executable)
    assert os.access(path, os.X_OK), f"{path} missing: check setup.cfg's lib/<pkg> script dirs"


def test_core_imports_without_rclpy():
    """The ROS-free core must not pull rclpy in (style: thin nodes over a plain-Python core)."""
    import subprocess
    import sys

    code = ("import sys; import tog_sim.config, tog_sim.constants, tog_sim.objects; "
            "assert 'rclpy' not in sys.modules, 'rclpy imported by the core'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_bringup_declares_every_package_it_starts():
    """tog_bringup is the one package that knows every node: it says so in its package.xml."""
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(REPO / "ros2_ws" / "src" / "tog_bringup" / "package.xml"))
    assert {"tog_sim", "tog_synergy", "tog_policy"} <= {d.name for d in pkg.exec_depends}


# ---------------------------------------------------------------- launch/tog.launch.py
# The launch package is not on the package index here, so the file is read, not run: it must
# parse, and every executable, node name, parameter and launch argument it names must exist.

LAUNCH_FILE = REPO / "ros2_ws" / "src" / "tog_bringup" / "launch" / "tog.launch.py"


def _launch_nodes() -> list[dict]:
    """Each ``Node(...)`` of the launch file: its keyword arguments as AST nodes."""
    import ast

    tree = ast.parse(LAUNCH_FILE.read_text(), str(LAUNCH_FILE))
    return [{k.arg: k.value for k in call.keywords if k.arg}
            for call in ast.walk(tree)
            if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "Node"]


def _launch_arguments() -> tuple[set[str], set[str]]:
    """(names declared by DeclareLaunchArgument, names read by LaunchConfiguration)."""
    import ast

    declared, used = set(), set()
    for call in ast.walk(ast.parse(LAUNCH_FILE.read_text())):
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.args:
            if call.func.id == "DeclareLaunchArgument":
                declared.add(call.args[0].value)
            elif call.func.id == "LaunchConfiguration":
                used.add(call.args[0].value)
    return declared, used


def test_launch_file_is_installed_and_parses():
    from ament_index_python.packages import get_package_share_directory

    installed = os.path.join(get_package_share_directory("tog_bringup"), "launch", "tog.launch.py")
    assert os.path.isfile(installed), "colcon did not install launch/tog.launch.py (setup.py data_files)"
    assert os.path.isfile(os.path.join(get_package_share_directory("tog_bringup"), "config", "graph.yaml"))
    import ast

    functions = {f.name for f in ast.walk(ast.parse(LAUNCH_FILE.read_text())) if isinstance(f, ast.FunctionDef)}
    assert "generate_launch_description" in functions


def test_launch_file_starts_the_bringup_nodes_and_only_installed_executables():
    from ament_index_python.packages import get_package_prefix
    from tog_bringup.bringup import NODES, POLICY

    started = []
    for node in _launch_nodes():
        package, executable = node["package"].value, node["executable"].value
        path = os.path.join(get_package_prefix(package), "lib", package, executable)
        assert os.access(path, os.X_OK), f"the launch file starts {package}/{executable}, which is not installed"
        started.append((package, executable))
    assert sorted(started) == sorted([*NODES, POLICY]), "the launch file and bringup start different nodes"


def test_launch_arguments_are_declared_before_use():
    declared, used = _launch_arguments()
    assert used <= declared, f"LaunchConfiguration of undeclared arguments: {sorted(used - declared)}"
    assert {"params_file", "mode", "serve", "intention"} <= declared


def _declared_parameters(executable: str) -> set[str]:
    """The parameters a graph node really declares: the node built in this process, then destroyed."""
    import rclpy

    from tog_sim.nodes.osc import OSCNode
    from tog_sim.nodes.sim import SimNode
    from tog_synergy.nodes.decoder import SynergyDecoderNode

    make = {"sim": SimNode, "osc": OSCNode, "decoder": SynergyDecoderNode}[executable]
    own = not rclpy.ok()
    if own:
        rclpy.init()
    try:
        node = make()
        try:
            return set(node._parameters)
        finally:
            node.destroy_node()
    finally:
        if own:
            rclpy.try_shutdown()


def test_launch_parameters_and_graph_yaml_name_only_declared_parameters():
    """Every parameter the launch file sets, and every key of graph.yaml, is one its node declares
    (a misspelled parameter would otherwise be ignored without a word)."""
    import ast

    import yaml

    graph = yaml.safe_load((REPO / "ros2_ws" / "src" / "tog_bringup" / "config" / "graph.yaml").read_text())
    shared = set(graph.get("/**", {}).get("ros__parameters", {}))
    for node in _launch_nodes():
        if node["package"].value == "tog_policy":
            assert "parameters" not in node  # the policy takes CLI arguments (checked below)
            continue
        executable, name = node["executable"].value, node["name"].value
        declared = _declared_parameters(executable)
        assert name in graph, f"graph.yaml has no section for node {name!r}"
        from_yaml = set(graph[name]["ros__parameters"]) | shared
        assert from_yaml <= declared, f"{name}: graph.yaml sets undeclared {sorted(from_yaml - declared)}"
        dicts = [d for d in node["parameters"].elts if isinstance(d, ast.Dict)]
        from_launch = {k.value for d in dicts for k in d.keys}
        assert from_launch <= declared, f"{name}: the launch file sets undeclared {sorted(from_launch - declared)}"
        assert "use_sim_time" in from_launch


def test_launch_policy_arguments_are_grasp_options():
    import subprocess

    node = next(n for n in _launch_nodes() if n["package"].value == "tog_policy")
    options = [a.value for a in node["arguments"].elts if hasattr(a, "value") and str(a.value).startswith("--")]
    usage = subprocess.run(["ros2", "run", "tog_policy", "grasp", "--help"], capture_output=True, text=True,
                           timeout=60, check=True).stdout
    assert options and all(o in usage for o in options), (options, usage)


def test_the_graph_composition_is_registered_by_bringup_in_the_ament_index():
    """``grasp --composed`` finds the graph's nodes through the ament index (tog_ros.composition),
    registered by tog_bringup, the one package that knows them; it never imports tog_bringup."""
    from ament_index_python.resources import get_resources
    from tog_bringup.composition import composed_graph

    from tog_ros.composition import RESOURCE_TYPE, registered_composition

    assert set(get_resources(RESOURCE_TYPE)) == {"tog_bringup"}
    assert registered_composition() is composed_graph
