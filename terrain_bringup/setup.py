"""ament_python package terrain_bringup (built by colcon from ros2_ws).

No Python modules: it installs the suite launch file and the parameter files.
``params`` here is a symlink to the repository's params/ (the one copy), so
share/terrain_bringup/params/ gets a copy of each file with a plain
``colcon build`` and a link to it with ``--symlink-install``.
"""

from glob import glob
from pathlib import Path

from setuptools import setup

PACKAGE = "terrain_bringup"

# A package copied without the repository's params/ (a dangling link) would
# otherwise install no parameter files and fail only at launch. (An exception,
# not SystemExit: colcon reads setup.py through run_setup, which swallows that.)
if not Path("params/robot.yaml").is_file():
    raise FileNotFoundError(
        f"{PACKAGE}: params/robot.yaml not found in {Path.cwd()}: params/ must link to "
        "the repository's params/ directory (robot.yaml, terrains/, one file per node)"
    )

# params/*.yaml (robot.yaml, one file per node), then each subdirectory's files
# (terrains/, mismatch/, ...), each into the same place under share/.
PARAMS_FILES = [(f"share/{PACKAGE}/params", sorted(glob("params/*.yaml")))] + [
    (f"share/{PACKAGE}/params/{sub.name}", sorted(glob(f"params/{sub.name}/*.yaml")))
    for sub in sorted(Path("params").iterdir()) if sub.is_dir()
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        *PARAMS_FILES,
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="terrain_jump maintainers",
    maintainer_email="lab@example.org",
    description="Suite launch file and parameter files of terrain_jump",
    license="Apache-2.0",
)
