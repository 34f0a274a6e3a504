<?xml version="1.0"?>
<!-- Vendored subset of tf2_msgs, jazzy branch of https://github.com/ros2/geometry2 (BSD-3-Clause).
     Only the interface file; built by tools/build_interfaces.py. See README.md. -->
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>Subset of tf2_msgs (TFMessage, the type of /tf and /tf_static) generated at set-up.</description>
  <maintainer email="sdfc@localhost">sdfc project (vendored copy)</maintainer>
  <license>BSD-3-Clause</license>
  <url type="repository">https://github.com/ros2/geometry2</url>
  <author>Eitan Marder-Eppstein</author>

  <depend>geometry_msgs</depend>

  <member_of_group>rosidl_interface_packages</member_of_group>
</package>
