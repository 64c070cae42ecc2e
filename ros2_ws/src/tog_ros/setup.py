"""ament_python package: the rclpy helpers the tog nodes share (tog_ros.*)."""

from setuptools import find_packages, setup

PACKAGE = "tog_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="tog developers",
    maintainer_email="dev@tog.invalid",
    description="rclpy plumbing of the tog nodes: executors, spin threads, the intra-process bus, the stamp join",
    license="Apache-2.0",
)
