"""ament_python package: the ROS-free policy network and checkpoint code (tog_policy.*) and its thin ROS nodes."""

from setuptools import find_packages, setup

PACKAGE = "tog_policy"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["config/*.yaml", "policies/*/*.json", "policies/*/*.safetensors",
                           "policies/*/configs/*.yaml", "policies/*/evaluation/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="tog developers",
    maintainer_email="dev@tog.invalid",
    description="Intention-conditioned recurrent grasp policy and the grasp node",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "doctor = tog_policy.doctor:main",
            "grasp = tog_policy.nodes.grasp:main",
        ],
    },
)
