<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gate_perception</name>
  <version>0.1.0</version>
  <description>ArUco gate detection and PnP: the pose of the chosen gate's opening (the nearest, or the expected marker id) from the camera image.</description>
  <!-- The project has no public contact address yet; ament requires one, so this names the
       maintainers' role at a reserved .invalid domain (RFC 2606: it can never reach a stranger).
       Replace it when the project has an address. -->
  <maintainer email="maintainers@tello-racing.invalid">tello-racing maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- every package the code imports (test/unit/test_package_dependencies.py checks) -->
  <exec_depend>tello_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
