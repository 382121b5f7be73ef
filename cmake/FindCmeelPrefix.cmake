# Add every <dir>/cmeel.prefix found under CMAKE_PREFIX_PATH (and the site-packages of the
# Python interpreter, if one is known or on PATH) to CMAKE_PREFIX_PATH, so that
# find_package(Eigen3 CONFIG) finds the copy shipped by the PyPI package cmeel-eigen.
set(_hsr_candidates ${CMAKE_PREFIX_PATH} $ENV{CMAKE_PREFIX_PATH})
if(NOT Python_EXECUTABLE)
  find_program(_hsr_python NAMES python3 python)
  set(_hsr_py "${_hsr_python}")
else()
  set(_hsr_py "${Python_EXECUTABLE}")
endif()
if(_hsr_py)
  execute_process(
    COMMAND "${_hsr_py}" -c "import site, sysconfig; print(';'.join([sysconfig.get_paths()['purelib'], sysconfig.get_paths()['platlib']] + list(getattr(site, 'getsitepackages', lambda: [])())))"
    OUTPUT_VARIABLE _hsr_site OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  list(APPEND _hsr_candidates ${_hsr_site})
endif()
foreach(_dir IN LISTS _hsr_candidates)
  if(EXISTS "${_dir}/cmeel.prefix")
    list(APPEND CMAKE_PREFIX_PATH "${_dir}/cmeel.prefix")
  endif()
endforeach()
list(REMOVE_DUPLICATES CMAKE_PREFIX_PATH)
