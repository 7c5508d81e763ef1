<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rdja_description</name>
  <version>0.1.0</version>
  <description>URDF models of the RDJ-DA joint bench and the two-link 1m2b arm, the nagai2011 and salvucci2013 parameter sets, their loaders (Pinocchio), and the ROS-free mechanics of both mechanisms.</description>
  <maintainer email="maintainers@rdja-robotics.org">rdja maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rdja_msgs_py</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
