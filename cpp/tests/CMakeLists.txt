foreach(name test_scan_spec test_homogenize test_layout test_sync test_estimator test_estimator_map)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE hsr::core)
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  add_test(NAME ${name} COMMAND ${name})
endforeach()
# The same checks on the baseline (non-AVX2) kernel.
add_test(NAME test_homogenize_baseline COMMAND test_homogenize)
set_tests_properties(test_homogenize_baseline PROPERTIES ENVIRONMENT "HSR_NO_AVX2=1")
