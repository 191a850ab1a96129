<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>terrain_bringup</name>
  <version>0.1.0</version>
  <description>
    Bring-up of the terrain_jump suite: the launch file (launch/suite.launch.py,
    the nodes of a terrain-jump launch profile) and the suite's parameter files
    (robot, terrains, one file per node) installed in share/terrain_bringup/params/,
    where the nodes find them when no source checkout is there.
  </description>
  <maintainer email="lab@example.org">terrain_jump maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- The nodes the launch profiles start (terrain_jump/terrain_jump/suite/profiles.py;
       tests/test_bringup.py checks that every package a profile names is here). -->
  <exec_depend>planner_node</exec_depend>
  <exec_depend>executor_node</exec_depend>
  <exec_depend>observer_node</exec_depend>
  <!-- launch/suite.launch.py: ROS 2 launch, and the terrain_jump core (pip-installed
       into the same Python as rclpy; see the repository README) for the profiles. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
