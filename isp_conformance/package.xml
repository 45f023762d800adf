<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>isp_conformance</name>
  <version>0.1.0</version>
  <description>ISP emulation: conformance check of a node claiming the hardware side of docs/INTERFACES.md (gyro, encoders, torque drive).</description>
  <maintainer email="isp-maintainers@example.com">ISP emulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>isp_core</exec_depend>
  <exec_depend>isp_ros_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
