cmake_minimum_required(VERSION 3.16)
project(viscover_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(rcl_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Observation.msg"
  "msg/ObservationAck.msg"
  "msg/RobotStats.msg"
  "msg/CoverageStats.msg"
  "msg/NavStatus.msg"
  "msg/Signature.msg"
  "msg/ExplorerState.msg"
  "msg/StorageError.msg"
  "msg/PeerMessage.msg"
  "srv/NextGoal.srv"
  "srv/Observe.srv"
  "srv/Stop.srv"
  "srv/SignedChangeState.srv"
  "srv/SignedSetParameters.srv"
  DEPENDENCIES std_msgs geometry_msgs sensor_msgs rcl_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

# The ROS 2 PyPI wheels export *__rosidl_generator_py targets whose include paths point at the
# wheel builder's Python (/opt/python/...). Replace those with this machine's Python and NumPy
# headers (see README, "Building the interfaces"); a no-op on a regular ROS 2 install.
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_t IN LISTS _imported)
  get_target_property(_inc ${_t} INTERFACE_INCLUDE_DIRECTORIES)
  if(_inc AND "${_inc}" MATCHES "/opt/python/")
    list(FILTER _inc EXCLUDE REGEX "^/opt/python/")
    list(APPEND _inc ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
    set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_inc}")
  endif()
endforeach()
