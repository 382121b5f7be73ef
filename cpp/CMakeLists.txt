add_library(hsr_core STATIC
  src/scan_spec.cpp
  src/homogenize.cpp
  src/thread_pool.cpp
  src/layout.cpp
  src/sync.cpp
  src/estimator.cpp
  src/estimator_paper.cpp
  src/estimator_reproject.cpp
  src/estimator_memoryless.cpp
)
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

if(HSR_SANITIZE)
  # GCC's -fsanitize=undefined leaves out float -> integer casts; a NaN or an out-of-range value
  # cast to an index (issue 16's segfault) must fail the sanitizer build.
  target_compile_options(hsr_core PUBLIC -fsanitize=float-cast-overflow)
  target_link_options(hsr_core PUBLIC -fsanitize=float-cast-overflow)
endif()
