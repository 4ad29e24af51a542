# Host build of the firmware core: library, C ABI shared library (librfpt_fw.so), tests, fuzzer.
# Built by scripts/build-firmware-host.sh into build/firmware-host; tests run with ctest.
cmake_minimum_required(VERSION 3.18)
project(rfpt_fw_host LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
# librfpt_fw.so and the executables land in the build root (rfpt_bridge/fw_core.py looks there).
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

option(RFPT_SANITIZE "Build the test binaries with -fsanitize=address,undefined" ON)
option(RFPT_WERROR "Treat warnings in the core as errors" ON)

set(RFPT_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Wnull-dereference)
if(RFPT_WERROR)
  list(APPEND RFPT_WARNINGS -Werror)
endif()

set(CORE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/rfpt_fw_core/src)
set(CORE_SOURCES
    ${CORE_DIR}/rfpt_fw/cobs.cpp
    ${CORE_DIR}/rfpt_fw/crc32.cpp
    ${CORE_DIR}/rfpt_fw/frame.cpp
    ${CORE_DIR}/rfpt_fw/firmware.cpp
    ${CORE_DIR}/rfpt_fw/board_controller.cpp)

# --- the core, as the MCU gets it: no exceptions, no RTTI -----------------------------------
add_library(rfpt_fw_core STATIC ${CORE_SOURCES})
target_include_directories(rfpt_fw_core PUBLIC ${CORE_DIR})
target_compile_options(rfpt_fw_core PRIVATE ${RFPT_WARNINGS} -fno-exceptions -fno-rtti -ffp-contract=off)
target_link_libraries(rfpt_fw_core PUBLIC rfpt_ctrl_core)  # the controller on the board

# --- C ABI shared library for ctypes (rfpt_bridge/fw_core.py) ---------------------------------
add_library(rfpt_fw SHARED host/rfpt_fw_capi.cpp)
target_include_directories(rfpt_fw PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/host)
target_link_libraries(rfpt_fw PRIVATE rfpt_fw_core)
target_compile_options(rfpt_fw PRIVATE ${RFPT_WARNINGS})
# the controller core's symbols stay inside (librfpt_native.so exports them for the host)
target_link_options(rfpt_fw PRIVATE -Wl,--exclude-libs,ALL)

# --- the native controller and plant cores and librfpt_native.so (native.cmake) ----------------
include(${CMAKE_CURRENT_SOURCE_DIR}/native.cmake)

# --- sanitizers for the test binaries, if this toolchain links them ---------------------------
set(SAN_FLAGS "")
if(RFPT_SANITIZE)
  include(CheckCXXSourceCompiles)
  set(CMAKE_REQUIRED_FLAGS "-fsanitize=address,undefined")
  set(CMAKE_REQUIRED_LINK_OPTIONS "-fsanitize=address,undefined")
  check_cxx_source_compiles("int main() { return 0; }" RFPT_HAVE_ASAN_UBSAN)
  unset(CMAKE_REQUIRED_FLAGS)
  unset(CMAKE_REQUIRED_LINK_OPTIONS)
  if(RFPT_HAVE_ASAN_UBSAN)
    set(SAN_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  endif()
endif()

add_library(rfpt_fw_core_test STATIC ${CORE_SOURCES})
target_include_directories(rfpt_fw_core_test PUBLIC ${CORE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/host)
target_compile_options(rfpt_fw_core_test PUBLIC ${SAN_FLAGS} PRIVATE ${RFPT_WARNINGS} -ffp-contract=off)
target_link_libraries(rfpt_fw_core_test PUBLIC rfpt_ctrl_core)
target_link_options(rfpt_fw_core_test PUBLIC ${SAN_FLAGS})

# --- tests: doctest (Debian doctest-dev) and nlohmann-json (nlohmann-json3-dev), header-only; the same
# test files run on QEMU's Cortex-M7 (qemu/CMakeLists.txt, scripts/test-firmware-qemu.sh) ---------
enable_testing()
set(RFPT_VECTORS ${CMAKE_CURRENT_SOURCE_DIR}/../test/vectors/frames.json)
include(${CMAKE_CURRENT_SOURCE_DIR}/tests/sources.cmake)  # RFPT_TEST_SOURCES

find_package(doctest QUIET)
find_package(nlohmann_json 3 QUIET)
if(doctest_FOUND AND nlohmann_json_FOUND)
  add_executable(fw_tests ${RFPT_TEST_SOURCES})
  target_link_libraries(fw_tests PRIVATE rfpt_fw_core_test doctest::doctest nlohmann_json::nlohmann_json)
  target_compile_definitions(fw_tests PRIVATE RFPT_VECTORS_PATH="${RFPT_VECTORS}")
  target_compile_options(fw_tests PRIVATE -Wall -Wextra)
  include(doctest)
  doctest_discover_tests(fw_tests)
else()
  # scripts/setup.sh installs both (scripts/apt-install.sh setup host-tests); without them only the fuzzer runs
  message(WARNING "doctest or nlohmann-json not found (as root: scripts/apt-install.sh setup host-tests): "
                  "the firmware tests (fw_tests) are not built")
endif()

# Fuzzer: optimised build for throughput (`fuzz_parser 1000000`), sanitized build for ctest.
add_executable(fuzz_parser tests/fuzz_parser.cpp)
target_link_libraries(fuzz_parser PRIVATE rfpt_fw_core)
target_include_directories(fuzz_parser PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/host)
target_compile_options(fuzz_parser PRIVATE -O2)
add_test(NAME fuzz_parser_short COMMAND fuzz_parser 10000)

add_executable(fuzz_parser_san tests/fuzz_parser.cpp)
target_link_libraries(fuzz_parser_san PRIVATE rfpt_fw_core_test)
add_test(NAME fuzz_parser_sanitized COMMAND fuzz_parser_san 10000)

# The controller core over the shared open-loop input vectors (tests/ctrl_vectors.cpp): the host's
# records, the reference the QEMU lane compares the Cortex-M7 build with (scripts/test-firmware-qemu.sh).
if(nlohmann_json_FOUND)
  add_executable(ctrl_vectors tests/ctrl_vectors.cpp)
  target_link_libraries(ctrl_vectors PRIVATE rfpt_fw_core rfpt_ctrl_core nlohmann_json::nlohmann_json)
  target_include_directories(ctrl_vectors PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/host)
  target_compile_options(ctrl_vectors PRIVATE ${RFPT_NATIVE_FP_FLAGS} -Wall -Wextra)
  set(RFPT_NATIVE_VECTORS ${CMAKE_CURRENT_SOURCE_DIR}/../test/vectors/native_vectors)
  add_test(NAME ctrl_vectors_write COMMAND ctrl_vectors ${RFPT_NATIVE_VECTORS}.json
           ${RFPT_NATIVE_VECTORS}.f64 --write ${CMAKE_BINARY_DIR}/ctrl_vectors_host.f64)
  add_test(NAME ctrl_vectors_compare COMMAND ctrl_vectors ${RFPT_NATIVE_VECTORS}.json
           ${RFPT_NATIVE_VECTORS}.f64 --compare ${CMAKE_BINARY_DIR}/ctrl_vectors_host.f64)
  set_tests_properties(ctrl_vectors_compare PROPERTIES DEPENDS ctrl_vectors_write)
endif()
