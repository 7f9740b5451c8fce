find_package(GTest REQUIRED)
include(GoogleTest)

# One test binary per library folder: tests/<module>/*.cpp -> test_<module>.
# Plain modules link tulip_base only; torch modules link tulip.
set(PLAIN_MODULES util lidar sim data eval)
# The slow tier per module, as gtest filters: training runs, data parallel
# ranks, signals, the demo and whole-scan end-to-end runs.
set(SLOW_TESTS_train "Train.*")
set(SLOW_TESTS_cli "*")
set(SLOW_TESTS_infer "EndToEnd.*")
set(SLOW_TESTS_model "Presets.ParameterCountsMatchSpec:CliInfo.*")
set(TORCH_MODULES model train infer cli)
foreach(m ${PLAIN_MODULES} ${TORCH_MODULES})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${m}/*.cpp)
  if(NOT srcs)
    continue()
  endif()
  add_executable(test_${m} ${srcs})
  target_compile_definitions(test_${m} PRIVATE
    TULIP_FIXTURES="${TULIP_FIXTURES}"
    TULIP_BINARY="$<TARGET_FILE:tulip_front>"
    TULIP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  if(m IN_LIST TORCH_MODULES)
    target_link_libraries(test_${m} PRIVATE tulip GTest::gtest_main)
    tulip_reuse_torch_pch(test_${m})
    tulip_unity(test_${m} 3)
  else()
    target_link_libraries(test_${m} PRIVATE tulip_base GTest::gtest_main)
  endif()
  # Tests across the modules run the CLI binary: building a test binary builds it too.
  add_dependencies(test_${m} tulip_front)
  # Two tiers: `fast` (ctest -L fast, a couple of minutes) and `slow`.
  if(SLOW_TESTS_${m})
    gtest_discover_tests(test_${m} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${SLOW_TESTS_${m}}" PROPERTIES LABELS fast)
    gtest_discover_tests(test_${m} DISCOVERY_TIMEOUT 60 TEST_FILTER "${SLOW_TESTS_${m}}" PROPERTIES LABELS slow)
  else()
    gtest_discover_tests(test_${m} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS fast)
  endif()
endforeach()
