"""ROS 2 helpers shared by the ISP nodes (the only place besides the nodes using rclpy).

Modules: :mod:`params` (declare parameters from isp_core ParamSpecs), :mod:`qos`,
:mod:`topics` (names, frames), :mod:`convert` (core objects <-> messages),
:mod:`diagnostics` (/diagnostics reporter), :mod:`spin` (process main loop).
"""

__all__ = ["convert", "diagnostics", "params", "qos", "spin", "topics"]
