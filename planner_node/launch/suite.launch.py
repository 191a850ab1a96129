"""Moved: the suite launch file is terrain_bringup's (launch/suite.launch.py).

    ros2 launch terrain_bringup suite.launch.py [profile:=sim] [params_file:=FILE]

This file stays so that ``ros2 launch planner_node suite.launch.py [params_file:=FILE]``
keeps working: it includes terrain_bringup's file, which sees the same
launch arguments. planner_node does not declare terrain_bringup as a
dependency (terrain_bringup depends on planner_node; the reverse would be a
cycle), so a workspace without terrain_bringup fails here with "package
'terrain_bringup' not found".
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

from launch import LaunchDescription


def generate_launch_description():
    suite = os.path.join(
        get_package_share_directory("terrain_bringup"), "launch", "suite.launch.py"
    )
    return LaunchDescription([IncludeLaunchDescription(PythonLaunchDescriptionSource(suite))])
