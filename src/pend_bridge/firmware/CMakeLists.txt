# Host build of the firmware's portable C++ (the Arduino IDE builds the sketch itself):
#   cmake -S src/pend_bridge/firmware -B build/firmware && cmake --build build/firmware
# src/pend_bridge/test/test_firmware.py does this from `make test` and runs the binary.
cmake_minimum_required(VERSION 3.10)
project(pend_firmware_host CXX)
set(CMAKE_CXX_STANDARD 11)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra -Werror -Wno-missing-field-initializers)
add_executable(firmware_test test/firmware_test.cpp pend_protocol.cpp)
target_include_directories(firmware_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
