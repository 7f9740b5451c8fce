# libFuzzer harnesses, one per reader of user bytes. A project of its own,
# configured with clang (`make fuzz`): the readers are compiled with the
# fuzzer's coverage and ASan + UBSan; LibTorch stays uninstrumented.
cmake_minimum_required(VERSION 3.18)
project(tulip_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "fuzz/ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
get_filename_component(ROOT "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)
set(SAN -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g -O1)
add_compile_options(${SAN} -fsanitize=fuzzer-no-link)
add_link_options(-fsanitize=address,undefined)

find_package(Threads REQUIRED)
find_package(PNG REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Torch REQUIRED)
find_library(PCAP_LIBRARY pcap REQUIRED)

# The torch-free library, as the main build's tulip_base.
file(GLOB BASE_SRC CONFIGURE_DEPENDS ${ROOT}/util/*.cpp ${ROOT}/lidar/*.cpp ${ROOT}/lidar/formats/*.cpp
     ${ROOT}/sim/*.cpp ${ROOT}/data/*.cpp ${ROOT}/eval/*.cpp)
include(${ROOT}/cmake/EmbedReportAssets.cmake)
tulip_embed_report_assets(${ROOT} ${CMAKE_BINARY_DIR}/generated)
add_library(fuzz_base STATIC ${BASE_SRC} ${REPORT_ASSETS_SRC})
target_include_directories(fuzz_base PUBLIC ${ROOT})
target_compile_definitions(fuzz_base PUBLIC TULIP_VERSION="fuzz")
target_link_libraries(fuzz_base PUBLIC Threads::Threads PNG::PNG nlohmann_json::nlohmann_json yaml-cpp ${PCAP_LIBRARY})

# Checkpoint readers: pickle and zip archive (they hold torch tensors).
file(GLOB SERIALIZE_SRC CONFIGURE_DEPENDS ${ROOT}/serialize/*.cpp)
add_library(fuzz_serialize STATIC ${SERIALIZE_SRC})
target_link_libraries(fuzz_serialize PUBLIC fuzz_base ${TORCH_LIBRARIES})
# Records of 64 bytes and more read as large ones are (fuzz inputs stay under 64 KiB).
target_compile_definitions(fuzz_serialize PRIVATE TULIP_FUZZ_BUILD)
include(${ROOT}/cmake/TorchSystemIncludes.cmake)

file(GLOB HARNESSES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(src ${HARNESSES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  file(READ ${src} text)
  if(text MATCHES "serialize/")
    target_link_libraries(${name} PRIVATE fuzz_serialize)
  else()
    target_link_libraries(${name} PRIVATE fuzz_base)
  endif()
endforeach()

# Seed captures for fuzz_capture, encoded as the tests encode them.
add_executable(capture_seeds capture_seeds.cpp)
target_link_libraries(capture_seeds PRIVATE fuzz_base)
