# tf2_msgs, messages only, built into a Python venv that holds ROS 2 Jazzy as PyPI wheels (the venv is the ROS
# prefix). Configure with CMAKE_PREFIX_PATH and CMAKE_INSTALL_PREFIX = the venv, Python3_EXECUTABLE = its python,
# BUILD_TESTING=OFF: scripts/build-tf2-msgs.sh does.
cmake_minimum_required(VERSION 3.21)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

# The message wheels were built in a manylinux container, and their exported *__rosidl_generator_py targets name
# that container's Python and NumPy include folders (/opt/python/...). CMake refuses imported targets whose include
# folders do not exist, so keep only those that exist here; the Python generator adds this interpreter's own.
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  if(NOT _target MATCHES "__rosidl_generator_py$")
    continue()
  endif()
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _dirs)
    continue()
  endif()
  set(_kept "")
  foreach(_dir IN LISTS _dirs)
    if(EXISTS "${_dir}")
      list(APPEND _kept "${_dir}")
    endif()
  endforeach()
  set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_package()
