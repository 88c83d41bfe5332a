<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>se3_controller</name>
  <version>0.1.0</version>
  <description>A geometric SE(3) wrench controller for the OMAV graph of tiltrotor_ros, flown in place of its
    built-in controller (scripts/run.sh --node controller=...): an example of the node contract.</description>
  <maintainer email="tiltrotor-ros@example.org">tiltrotor_ros developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>tiltrotor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
