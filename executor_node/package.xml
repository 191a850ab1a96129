<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>executor_node</name>
  <version>0.1.0</version>
  <description>
    ROS 2 node serving the /execute_jump action (terrain_msgs/action/ExecuteJump):
    checks a plan, streams its z_d(t) through a hardware plugin (lifecycle-managed)
    and publishes /actuator_state (and /rod_track from a plugin that is a camera).
    Thin rclpy glue around terrain_jump.execution.Executor.
  </description>
  <maintainer email="lab@example.org">terrain_jump maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>terrain_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <!-- Also needs the terrain_jump core library (pip-installed into the same
       Python as rclpy; see the repository README). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
