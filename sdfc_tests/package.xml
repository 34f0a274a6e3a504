<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sdfc_tests</name>
  <version>0.1.0</version>
  <description>Integration and paper-reproduction tests of the sdfc graph</description>
  <maintainer email="sdfc@example.org">sdfc developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>sdfc_sim</exec_depend>
  <exec_depend>sdfc_driver</exec_depend>
  <exec_depend>sdfc_controller</exec_depend>
  <exec_depend>sdfc_description</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
