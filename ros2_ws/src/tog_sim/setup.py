"""ament_python package: the ROS-free simulation core (tog_sim.*) and its thin ROS nodes."""

from setuptools import find_packages, setup

PACKAGE = "tog_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["model/*.xml", "config/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="tog developers",
    maintainer_email="dev@tog.invalid",
    description="MuJoCo Gen3 + RH8D simulation core and nodes for task-oriented grasping",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "describe = tog_sim.describe:main",
            "sim = tog_sim.nodes.sim:main",
            "osc = tog_sim.nodes.osc:main",
            "foxglove = tog_sim.nodes.foxglove:main",
            "perceive = tog_sim.nodes.perceive:main",
            "replay = tog_sim.replay:main",
            "bag_summary = tog_sim.bag_summary:main",
            "bag_reindex = tog_sim.bag_reindex:main",
        ],
    },
)
