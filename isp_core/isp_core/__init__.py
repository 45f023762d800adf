"""Pure-numpy core of the two-axis ISP (gimbal) emulation.

Nothing in this package imports rclpy: physics, sensors, controllers,
trajectories, disturbances and metrics are plain numpy, testable offline.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
