"""ament_python package: starts the tog graph (bringup, processes or composed; launch/tog.launch.py)."""

from setuptools import find_packages, setup

PACKAGE = "tog_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        # the graph composition grasp --composed builds (tog_ros.composition), found without importing this package
        ("share/ament_index/resource_index/tog_graph_composition", [f"resource/tog_graph_composition/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", ["launch/tog.launch.py"]),
        (f"share/{PACKAGE}/config", ["config/graph.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="tog developers",
    maintainer_email="dev@tog.invalid",
    description="Bringup of the tog node graph: sim, osc, synergy decoder (and the serving policy)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bringup = tog_bringup.bringup:main",
        ],
    },
)
