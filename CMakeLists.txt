cmake_minimum_required(VERSION 3.18)
project(tulip VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
add_compile_options(-Wall -Wextra)

option(TULIP_BUILD_TESTS "Build the test suite" ON)
# `make test SANITIZE=1 BUILD=build-san`: our code under ASan and UBSan
# (LibTorch itself stays uninstrumented).
option(TULIP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(TULIP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  # GCC 12 under ASan warns of uninitialized members inside std::regex and
  # c10 headers: false positives (the members are set) in code we do not own.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    add_compile_options(-Wno-maybe-uninitialized)
  endif()
endif()
set(TULIP_FIXTURES "${CMAKE_SOURCE_DIR}/tests/fixtures" CACHE PATH "Reference fixtures (produced by the reference implementation)")

find_package(Threads REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Torch REQUIRED)
find_package(CLI11 CONFIG QUIET)
# `import tulip` (python/): on when pybind11 is installed (`make deps` installs
# it), off under the sanitizers (the interpreter is not instrumented). The
# libraries are then compiled position-independent so that the module links them.
if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)  # the system's, with Debian's numpy and pytest
endif()
find_package(Python3 COMPONENTS Interpreter Development QUIET)
find_package(pybind11 CONFIG QUIET)
if(pybind11_FOUND AND Python3_FOUND AND NOT TULIP_SANITIZE)
  set(_python_default ON)
else()
  set(_python_default OFF)
endif()
option(TULIP_PYTHON "Build the Python module into build/python" ${_python_default})
if(TULIP_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()

include(${CMAKE_SOURCE_DIR}/cmake/TorchSystemIncludes.cmake)

# The torch precompiled header is ~0.5 GB and takes seconds to load: sources
# that include nothing of LibTorch (directly or through model/ train/ infer/
# headers) compile without it.
# A target reusing tulip's precompiled header: its compile flags must match
# the library's, position-independence included (the Python module's PIC).
function(tulip_reuse_torch_pch target)
  target_precompile_headers(${target} REUSE_FROM tulip)
  tulip_skip_pch_without_torch(${target})
  if(CMAKE_POSITION_INDEPENDENT_CODE)
    target_compile_options(${target} PRIVATE -fPIC)
  endif()
endfunction()

function(tulip_skip_pch_without_torch target)
  get_target_property(srcs ${target} SOURCES)
  foreach(src ${srcs})
    file(READ ${src} text)
    if(NOT text MATCHES "#include [<\"](torch/|serialize/|model/|train/|infer/|tests/infer/|tests/train/|train_fixture|infer_test_util)")
      set_source_files_properties(${src} TARGET_DIRECTORY ${target} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
    endif()
  endforeach()
endfunction()

# Every LibTorch source pays ~10 s to load the precompiled header, even an
# empty one: compiling them in a few batches (unity build) saves most of that,
# a large part of a fresh build on a small machine.
option(TULIP_UNITY_BUILD "Compile LibTorch sources in batches" ON)
function(tulip_unity target batch)
  if(TULIP_UNITY_BUILD)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${batch})
  endif()
endfunction()

# tulip_base: plain C++ (no LibTorch): util, lidar, sim, data, eval.
file(GLOB TULIP_BASE_SRC CONFIGURE_DEPENDS
  util/*.cpp lidar/*.cpp lidar/formats/*.cpp sim/*.cpp data/*.cpp eval/*.cpp)
include(${CMAKE_SOURCE_DIR}/cmake/EmbedReportAssets.cmake)
tulip_embed_report_assets(${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR}/generated)
add_library(tulip_base STATIC ${TULIP_BASE_SRC} ${REPORT_ASSETS_SRC})
target_include_directories(tulip_base PUBLIC ${CMAKE_SOURCE_DIR})
# libpcap reads sensor captures (lidar/formats/pcap.cpp; Debian: libpcap-dev).
find_library(PCAP_LIBRARY pcap REQUIRED)
find_path(PCAP_INCLUDE_DIR pcap/pcap.h REQUIRED)
target_include_directories(tulip_base PRIVATE ${PCAP_INCLUDE_DIR})
target_link_libraries(tulip_base PUBLIC Threads::Threads PNG::PNG nlohmann_json::nlohmann_json yaml-cpp ${PCAP_LIBRARY})
target_compile_definitions(tulip_base PUBLIC TULIP_VERSION="${PROJECT_VERSION}")
# Projection and metrics round every float32 product as the reference's numpy
# does: no fused multiply-add, also in the vectorized clones (target_clones)
# and in builds for a newer -march. Math without errno or trapping changes no
# value; it lets loops with sqrt, floor and selects vectorize.
target_compile_options(tulip_base PRIVATE -ffp-contract=off -fno-math-errno -fno-trapping-math)

# tulip: the network, training and inference (LibTorch).
file(GLOB TULIP_TORCH_SRC CONFIGURE_DEPENDS serialize/*.cpp model/*.cpp train/*.cpp infer/*.cpp infer/kernels/*.cpp)
add_library(tulip STATIC ${TULIP_TORCH_SRC})
target_link_libraries(tulip PUBLIC tulip_base ${TORCH_LIBRARIES} ZLIB::ZLIB)
# at::parallel_for is an inline template whose `omp parallel` compiles in our
# own sources: without OpenMP there, every loop it splits runs on one thread.
find_package(OpenMP REQUIRED)
target_link_libraries(tulip PUBLIC OpenMP::OpenMP_CXX)
target_precompile_headers(tulip PRIVATE <torch/torch.h>)
tulip_unity(tulip 9)
# oneDNN's sgemm and bf16 matmul for the fast CPU path (Debian: libdnnl-dev;
# LibTorch links the same libdnnl). Without it the fast path uses LibTorch's
# GEMM and has no bf16.
option(TULIP_WITH_DNNL "Fast CPU inference through oneDNN (sgemm, bf16 matmul)" ON)
if(TULIP_WITH_DNNL)
  find_path(DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.h)
  find_library(DNNL_LIBRARY dnnl)
  if(NOT DNNL_INCLUDE_DIR OR NOT DNNL_LIBRARY)
    message(FATAL_ERROR "oneDNN not found (Debian: libdnnl-dev); configure with -DTULIP_WITH_DNNL=OFF to build without it")
  endif()
  # On the one source that uses it: a target-wide definition would differ from
  # the targets that reuse tulip's precompiled header.
  set_source_files_properties(infer/kernels/gemm.cpp PROPERTIES COMPILE_DEFINITIONS TULIP_HAVE_DNNL=1)
  if(NOT DNNL_INCLUDE_DIR STREQUAL "/usr/include")
    set_source_files_properties(infer/kernels/gemm.cpp PROPERTIES INCLUDE_DIRECTORIES ${DNNL_INCLUDE_DIR})
  endif()
  target_link_libraries(tulip PUBLIC ${DNNL_LIBRARY})
else()
  message(STATUS "TULIP_WITH_DNNL=OFF: fast CPU inference uses LibTorch's GEMM")
endif()
# The fast engine and its GEMM compile on their own, with or without oneDNN:
# their private types belong to their own files.
set_source_files_properties(infer/fast_tulip.cpp infer/fast_iln.cpp infer/kernels/gemm.cpp infer/kernels/attention.cpp infer/kernels/norm.cpp
  infer/kernels/dropout.cpp
  PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
# Shipped models and the demo's real scan are found in the source tree too
# (tests, examples, programs built against this tree); on this file only, as above.
set_source_files_properties(infer/shipped_models.cpp PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON
  COMPILE_DEFINITIONS TULIP_SOURCE_ROOT="${CMAKE_SOURCE_DIR}")
# CUDA builds of LibTorch carry c10d's NCCL process group.
if(TORCH_CUDA_LIBRARIES OR TARGET torch_cuda)
  target_compile_definitions(tulip PRIVATE TULIP_HAVE_NCCL)
endif()

# The CLI: tulip-torch has every command; `tulip` (apps/tulip/main.cpp) runs
# the ones below, which need no LibTorch, itself and hands the others to it.
file(GLOB TULIP_CLI_SRC CONFIGURE_DEPENDS apps/tulip/*.cpp bench/*.cpp)
add_executable(tulip_cli ${TULIP_CLI_SRC})
set_target_properties(tulip_cli PROPERTIES OUTPUT_NAME tulip-torch RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_link_libraries(tulip_cli PRIVATE tulip)
tulip_reuse_torch_pch(tulip_cli)
tulip_unity(tulip_cli 9)
set(TULIP_FRONT_SRC apps/tulip/main.cpp apps/tulip/cmd_convert.cpp apps/tulip/convert_capture.cpp
  apps/tulip/cmd_metrics.cpp apps/tulip/cmd_prepare.cpp apps/tulip/cmd_realism.cpp apps/tulip/cmd_simulate.cpp
  apps/tulip/cmd_version.cpp apps/tulip/scan_folder.cpp)
add_executable(tulip_front ${TULIP_FRONT_SRC})
set_target_properties(tulip_front PROPERTIES OUTPUT_NAME tulip RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_compile_definitions(tulip_front PRIVATE TULIP_CLI_FRONT)
target_link_libraries(tulip_front PRIVATE tulip_base)
add_dependencies(tulip_front tulip_cli)
if(TARGET CLI11::CLI11)
  target_link_libraries(tulip_cli PRIVATE CLI11::CLI11)
  target_link_libraries(tulip_front PRIVATE CLI11::CLI11)
endif()

file(GLOB TULIP_EXAMPLES CONFIGURE_DEPENDS examples/*.cpp)
foreach(src ${TULIP_EXAMPLES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE tulip)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/examples)
endforeach()

install(TARGETS tulip_front tulip_cli RUNTIME DESTINATION bin)
install(DIRECTORY models/ DESTINATION share/tulip/models FILES_MATCHING PATTERN "*.pth" PATTERN "*.md")
install(DIRECTORY examples/real/ DESTINATION share/tulip/examples/real)

if(TULIP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(TULIP_PYTHON)
  add_subdirectory(python)
endif()
