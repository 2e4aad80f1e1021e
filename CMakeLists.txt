cmake_minimum_required(VERSION 3.18...3.30)
project(dreamer_drake_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)

# Eigen from PyPI's cmeel-eigen: its CMake config lives under `python -m cmeel cmake`.
execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(nanobind CONFIG REQUIRED)

nanobind_add_module(_core NB_STATIC
  cpp/bindings.cpp
  cpp/constrained_dynamics.cpp
  cpp/estimator.cpp
  cpp/estimator_bindings.cpp
  cpp/estimator_map.cpp
  cpp/estimator_odometry.cpp
  cpp/hierarchy.cpp
  cpp/linalg.cpp
  cpp/tick_finish.cpp
  cpp/wheel_contact.cpp)
target_include_directories(_core PRIVATE cpp)
target_link_libraries(_core PRIVATE Eigen3::Eigen)
# Deterministic arithmetic the reference can be compared with: no fast-math.
target_compile_options(_core PRIVATE -O2 -Wall -Wextra)
install(TARGETS _core LIBRARY DESTINATION dreamer_drake)

install(FILES models/dreamer.urdf DESTINATION "${SKBUILD_DATA_DIR}/share/dreamer_drake/models")
