"""tiltrotor_ros: a ROS 2 Jazzy simulation of the ETH Zurich OMAV tiltrotor and its analyses.

Layout: ``core`` is pure numpy/scipy (no rclpy), ``nodes`` are thin rclpy wrappers.
"""

__version__ = "0.1.0"
