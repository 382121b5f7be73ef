set(HSR_CORE_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/src/scan_spec.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/homogenize.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/binner.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/depth_tables.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/sweep_tables.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/depth_exact.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/depth_sweep.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/depth_rows.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/thread_pool.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/layout.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/sync.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/estimator.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/estimator_paper.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/estimator_reproject.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/estimator_memoryless.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/estimator_map.cpp
)
add_library(hsr_core STATIC ${HSR_CORE_SOURCES})
add_library(hsr::core ALIAS hsr_core)
target_include_directories(hsr_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hsr_core PUBLIC Eigen3::Eigen)
find_package(Threads REQUIRED)
target_link_libraries(hsr_core PUBLIC Threads::Threads)
# sqrt without errno, and selects that may be computed on both sides (no FP traps), let the
# compiler vectorize the binning loop. No other fast-math: the NaN checks must hold.
target_compile_options(hsr_core PRIVATE -fno-math-errno -fno-trapping-math -Wall -Wextra)

if(HSR_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(HSR_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()

if(HSR_SANITIZE)
  # GCC's -fsanitize=undefined leaves out float -> integer casts; a NaN or an out-of-range value
  # cast to an index (a segfault in release) must fail the sanitizer build.
  target_compile_options(hsr_core PUBLIC -fsanitize=float-cast-overflow)
  target_link_options(hsr_core PUBLIC -fsanitize=float-cast-overflow)
endif()
