cmake_minimum_required(VERSION 3.16)
project(tiltrotor_msgs NONE)
# The generators need C and C++ (typesupport libraries); Python for the bindings.
enable_language(C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# Work-around for the ROS 2 PyPI wheels (see shared notes): the exported
# <pkg>__rosidl_generator_py targets carry the wheel build machine's Python
# include directory, which does not exist here, and CMake's generate step then
# fails. Drop include directories that do not exist from those imported
# targets. In a regular colcon/apt workspace every listed path exists and this
# loop changes nothing.
foreach(_dep builtin_interfaces std_msgs geometry_msgs service_msgs)
  set(_tgt "${_dep}::${_dep}__rosidl_generator_py")
  if(TARGET ${_tgt})
    get_target_property(_dirs ${_tgt} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs)
      set(_kept "")
      foreach(_d IN LISTS _dirs)
        if(EXISTS "${_d}" OR _d MATCHES "^\\$<")
          list(APPEND _kept "${_d}")
        endif()
      endforeach()
      set_target_properties(${_tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ActuatorCommand.msg"
  "msg/ActuatorState.msg"
  "msg/BodyJerk.msg"
  "msg/FullStateReference.msg"
  "msg/AccelerationEstimate.msg"
  "msg/AllocationStatus.msg"
  "msg/FailsafeEvent.msg"
  "msg/EstimatorStatus.msg"
  "msg/PlantStatus.msg"
  "msg/ControllerStatus.msg"
  "msg/ScenarioEvent.msg"
  "msg/LockstepTick.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
