"""ament_python package executor_node (built by colcon from ros2_ws)."""

from glob import glob

from setuptools import setup

PACKAGE = "executor_node"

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
    description="ROS 2 node serving the /execute_jump action through a hardware plugin",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"executor_node = {PACKAGE}.executor_node:main",
            # the lab drivers' simulated counterparts (profiles sim-copley-*, sim-ros2-control)
            f"copley_drive_sim = {PACKAGE}.rig_sims:copley_drive_sim",
            f"sim_controller = {PACKAGE}.rig_sims:sim_controller",
        ],
    },
)
