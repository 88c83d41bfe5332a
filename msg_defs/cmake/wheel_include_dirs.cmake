# Work-around for the ROS 2 PyPI wheels (see the shared notes): the exported
# <pkg>__rosidl_generator_py targets carry the wheel build machine's Python
# include directory, which does not exist here, and CMake's generate step then
# fails. prune_missing_include_dirs(PKG...) drops include directories that do not
# exist from those imported targets. In a regular colcon/apt workspace every
# listed path exists and it changes nothing.
function(prune_missing_include_dirs)
  foreach(_dep IN LISTS ARGN)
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
endfunction()
