"""ament_python package: the ROS-free synergy pipeline (tog_synergy.*) and its thin ROS nodes."""

from setuptools import find_packages, setup

PACKAGE = "tog_synergy"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["config/*.yaml", "artifacts/*", "artifacts/**/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="tog developers",
    maintainer_email="dev@tog.invalid",
    description="RH8D hand synergies (VAE, PCA) from human grasps, and the decoder node",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "decoder = tog_synergy.nodes.decoder:main",
        ],
    },
)
