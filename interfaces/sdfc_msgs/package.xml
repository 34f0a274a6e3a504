<?xml version="1.0"?>
<!-- The sdfc project's own interfaces: the bus messages that cross DDS (docs/INTERFACES.md).
     Built by tools/build_interfaces.py at set-up (no colcon needed); in a colcon workspace of a full ROS 2
     install it builds as an ordinary interface package (CMakeLists.txt). -->
<package format="3">
  <name>sdfc_msgs</name>
  <version>0.1.0</version>
  <description>sdfc bus messages: driver state, M_k/G_k dynamics, simulator ground truth, plan acknowledgements.</description>
  <maintainer email="sdfc@example.org">sdfc developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
