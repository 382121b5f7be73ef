cmake_minimum_required(VERSION 3.18)
project(hsr VERSION 0.1.0 LANGUAGES CXX)

option(HSR_BUILD_PYTHON "Build the pybind11 module hsr._core" ON)
option(HSR_BUILD_TESTS "Build the C++ unit tests (ctest)" OFF)
option(HSR_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(HSR_BUILD_FUZZ "Build the fuzz targets of cpp/fuzz (make fuzz)" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Eigen comes from the PyPI package cmeel-eigen, which installs its CMake config under
# <site-packages>/cmeel.prefix. scikit-build-core puts site-packages on CMAKE_PREFIX_PATH;
# a standalone build (ctest) passes it, or we ask the Python interpreter found on PATH.
include(cmake/FindCmeelPrefix.cmake)
find_package(Eigen3 3.4 CONFIG REQUIRED)
message(STATUS "hsr: Eigen ${Eigen3_VERSION} from ${Eigen3_DIR}")

if(HSR_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

if(HSR_BUILD_TESTS)
  enable_testing()
endif()
add_subdirectory(cpp)

if(HSR_BUILD_PYTHON)
  add_subdirectory(python)
endif()
