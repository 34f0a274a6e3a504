<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>sdfc_description</name>
  <version>0.1.0</version>
  <description>URDF, MJCF (scene, keyframes) and YAML of the SDFC paper's tables 2, 3, 5, 6 and 8.</description>
  <maintainer email="sdfc@example.org">sdfc developers</maintainer>
  <license>Apache-2.0</license>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
