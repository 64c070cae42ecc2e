"""The colcon-installed workspace, checked the way ros2 run and a Jazzy user see it."""

from __future__ import annotations

import os

import pytest
from rosutil import REPO, ros_available

pytestmark = pytest.mark.skipif(not ros_available(), reason="needs the sourced workspace (make test)")

PACKAGES = {
    "tog_msgs": "ament_cmake",
    "tog_sim": "ament_python",
    "tog_synergy": "ament_python",
    "tog_policy": "ament_python",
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
    else:
        assert {"rclpy", "tog_msgs"} <= deps
        marker = REPO / "ros2_ws" / "src" / package / "resource" / package
        assert marker.is_file()


@pytest.mark.parametrize(("package", "executable"), [("tog_sim", "describe"), ("tog_policy", "doctor")])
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
    subprocess.run([sys.executable, "-c", code], check=True)
