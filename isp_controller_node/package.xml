<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>isp_controller_node</name>
  <version>0.1.0</version>
  <description>ISP emulation: any isp_core controller (BSMC-NN by default) fed by the gyro, encoder and reference topics.</description>
  <maintainer email="isp-maintainers@example.com">ISP emulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>isp_core</exec_depend>
  <exec_depend>isp_ros_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
