# libFuzzer targets (clang: -fsanitize=fuzzer with ASan + UBSan), one per entry point of the
# core. Built by `make fuzz` into build/cpp-fuzz, run for a bounded time each (docs/robustness.md).
# With another compiler, each target links standalone_main.cpp instead: it replays the seed
# corpus and random inputs for the same time, under the same sanitizers.
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  set(HSR_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  set(HSR_FUZZ_DRIVER "")
else()
  set(HSR_FUZZ_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  set(HSR_FUZZ_DRIVER standalone_main.cpp)
endif()

# The core itself, rebuilt with the sanitizers (and coverage for libFuzzer).
add_library(hsr_core_fuzz STATIC ${HSR_CORE_SOURCES})
target_include_directories(hsr_core_fuzz PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/../include)
target_link_libraries(hsr_core_fuzz PUBLIC Eigen3::Eigen Threads::Threads)
string(REPLACE "fuzzer," "fuzzer-no-link," HSR_FUZZ_LIB_FLAGS "${HSR_FUZZ_FLAGS}")
target_compile_options(hsr_core_fuzz PRIVATE ${HSR_FUZZ_LIB_FLAGS} -fno-math-errno -fno-trapping-math)

foreach(name fuzz_homogenize fuzz_estimator fuzz_sync)
  add_executable(${name} ${name}.cpp ${HSR_FUZZ_DRIVER})
  target_link_libraries(${name} PRIVATE hsr_core_fuzz)
  target_compile_options(${name} PRIVATE ${HSR_FUZZ_FLAGS})
  target_link_options(${name} PRIVATE ${HSR_FUZZ_FLAGS})
endforeach()
