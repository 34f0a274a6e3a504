<?xml version="1.0"?>
<!-- Vendored subset of control_msgs, jazzy branch (5.x) of https://github.com/ros-controls/control_msgs
     (BSD-3-Clause). Only the interface files; built by tools/build_interfaces.py. See README.md. -->
<package format="3">
  <name>control_msgs</name>
  <version>5.10.0</version>
  <description>Subset of control_msgs (FollowJointTrajectory and what it needs, the JTC state message) generated at set-up.</description>
  <maintainer email="sdfc@localhost">sdfc project (vendored copy)</maintainer>
  <license>BSD-3-Clause</license>
  <url type="repository">https://github.com/ros-controls/control_msgs</url>
  <author>Stuart Glaser</author>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <member_of_group>rosidl_interface_packages</member_of_group>
</package>
