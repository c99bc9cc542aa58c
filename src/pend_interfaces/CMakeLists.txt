cmake_minimum_required(VERSION 3.8)
project(pend_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development)

rosidl_generate_interfaces(${PROJECT_NAME} "action/Diagnose.action")

# The ROS 2 wheels on PyPI were built in a manylinux image, and the CMake targets they export name
# that image's Python headers and numpy (/opt/python/cp311-cp311/...), which do not exist here
# (CMake's generate step fails on them: "includes non-existent path"). Point them at this Python's.
execute_process(COMMAND "${Python3_EXECUTABLE}" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])"
  OUTPUT_VARIABLE _site OUTPUT_STRIP_TRAILING_WHITESPACE)
get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_t IN LISTS _targets)
  foreach(_prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_LINK_LIBRARIES)
    get_target_property(_val ${_t} ${_prop})
    if(_val AND _val MATCHES "/opt/python/")
      list(TRANSFORM _val REPLACE "^/opt/python/[^/]+/lib/python3\\.[0-9]+/site-packages" "${_site}")
      list(TRANSFORM _val REPLACE "^/opt/python/[^/]+/include/python3\\.[0-9]+$" "${Python3_INCLUDE_DIRS}")
      set_target_properties(${_t} PROPERTIES ${_prop} "${_val}")
    endif()
  endforeach()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
