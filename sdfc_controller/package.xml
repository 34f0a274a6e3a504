<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sdfc_controller</name>
  <version>0.1.0</version>
  <description>Robot controller: trajectory generator, kinematics (M_k/G_k at 50 Hz), joint states, robot_description, tools</description>
  <maintainer email="sdfc@example.org">sdfc developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>sdfc_msgs</exec_depend>
  <exec_depend>sdfc_description</exec_depend>
  <exec_depend>sdfc_driver</exec_depend>  <!-- node_container hosts driver nodes -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
