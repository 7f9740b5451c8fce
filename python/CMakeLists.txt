# The Python module `tulip` (build/python/tulip.*.so) and its pytest suite.
# NO_EXTRAS: no link-time optimisation (a serial LTO pass that only warns here).
pybind11_add_module(tulip_py NO_EXTRAS tulip_module.cpp)
set_target_properties(tulip_py PROPERTIES OUTPUT_NAME tulip LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(tulip_py PRIVATE tulip)
if(TULIP_BUILD_TESTS)
  add_test(NAME python.pytest COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  # A skipped pytest is a failed test, as everywhere in `make test`.
  set_tests_properties(python.pytest PROPERTIES LABELS fast FAIL_REGULAR_EXPRESSION "[0-9]+ skipped"
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;TULIP_FIXTURES=${TULIP_FIXTURES};TULIP_BINARY=$<TARGET_FILE:tulip_front>")
  add_dependencies(tulip_py tulip_front)
endif()
