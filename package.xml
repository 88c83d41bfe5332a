<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tiltrotor_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 Jazzy simulation of the ETH Zurich OMAV omnidirectional tiltrotor (6 tilting arms,
    12 rotors): MuJoCo plant, EKF estimator, jerk-level LQRI/PID controller, differential actuator
    allocation, trajectory publisher, MCAP logging, and the morphology and FAST-Hex analyses.</description>
  <maintainer email="tiltrotor-ros@example.org">tiltrotor_ros developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tiltrotor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Also needed, from PyPI (pinned in scripts/requirements.txt, installed by scripts/setup.sh):
       mujoco, mcap, mcap-ros2-support. They have no rosdep key we could verify, so none is named here. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
