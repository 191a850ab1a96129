<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>planner_node</name>
  <version>0.1.0</version>
  <description>
    ROS 2 node serving /plan_jump (terrain_msgs/srv/PlanJump) and latching the
    latest plan on /jump_plan: thin rclpy glue around the terrain_jump core
    planner. Its launch/suite.launch.py includes terrain_bringup's suite launch file.
  </description>
  <maintainer email="lab@example.org">terrain_jump maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>terrain_msgs</exec_depend>
  <!-- Also needs the terrain_jump core library (pip-installed into the same
       Python as rclpy; see the repository README). -->
  <!-- Only for launch/suite.launch.py on machines with ROS 2 from apt. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
