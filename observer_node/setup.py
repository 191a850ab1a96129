"""ament_python package observer_node (built by colcon from ros2_ws)."""

from glob import glob

from setuptools import setup

PACKAGE = "observer_node"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        # params/*.yaml here are symlinks to the repository's params/.
        (f"share/{PACKAGE}/params", glob("params/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="terrain_jump maintainers",
    maintainer_email="lab@example.org",
    description="ROS 2 node observing the apex and recording jumps",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["observer_node = observer_node.observer_node:main"],
    },
)
