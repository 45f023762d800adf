<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>isp_core</name>
  <version>0.1.0</version>
  <description>Numpy core (plant and controller steps compiled with numba) of the two-axis ISP emulation: gimbal physics, sensors, controllers (SMC, BSMC, BSMC-NN, PID, ADRC), trajectories, disturbances and metrics. Imports no rclpy.</description>
  <maintainer email="isp-maintainers@example.com">ISP emulation maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
