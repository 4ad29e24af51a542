# The firmware tests and the fuzz corpus on an emulated Cortex-M7: QEMU's mps2-an500 (AN500, Cortex-M7
# with FPv5-D16), the Teensy 4.0's instruction set and FPU, with the toolchain file
# ../cmake/arm-none-eabi-cortex-m7.cmake. Built and run by scripts/test-firmware-qemu.sh into
# build/firmware-qemu: fw_tests.elf (the host's test files, tests/sources.cmake), fuzz_parser.elf.
# The firmware core is compiled as for the Teensy (-O2, no exceptions, no RTTI, warnings as errors);
# the test files use exceptions (doctest, nlohmann-json) and newlib's semihosting (rdimon).
cmake_minimum_required(VERSION 3.18)
project(rfpt_fw_qemu LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(FW_DIR ${CMAKE_CURRENT_SOURCE_DIR}/..)
set(RFPT_VECTORS ${FW_DIR}/../test/vectors/frames.json CACHE FILEPATH "the shared frame vectors")

# doctest and nlohmann-json are header-only and need nothing of the host's C library: they are taken
# from the host's packages (doctest-dev, nlohmann-json3-dev) through a folder of their own, so the
# host's /usr/include (glibc) never shadows newlib's headers.
find_path(DOCTEST_INCLUDE doctest/doctest.h PATHS /usr/include /usr/local/include NO_CMAKE_FIND_ROOT_PATH)
find_path(NLOHMANN_INCLUDE nlohmann/json.hpp PATHS /usr/include /usr/local/include NO_CMAKE_FIND_ROOT_PATH)
if(NOT DOCTEST_INCLUDE OR NOT NLOHMANN_INCLUDE)
  message(FATAL_ERROR "doctest or nlohmann-json not found (scripts/apt-install.sh setup host-tests)")
endif()
set(HEADERS_DIR ${CMAKE_BINARY_DIR}/test-headers)
file(MAKE_DIRECTORY ${HEADERS_DIR})
file(CREATE_LINK ${DOCTEST_INCLUDE}/doctest ${HEADERS_DIR}/doctest SYMBOLIC)
file(CREATE_LINK ${NLOHMANN_INCLUDE}/nlohmann ${HEADERS_DIR}/nlohmann SYMBOLIC)

set(RFPT_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Wnull-dereference -Wdouble-promotion -Werror)
set(COMMON -O2 -g -ffunction-sections -fdata-sections)

file(GLOB RFPT_CORE_SOURCES CONFIGURE_DEPENDS ${FW_DIR}/rfpt_fw_core/src/rfpt_fw/*.cpp)
add_library(rfpt_fw_core STATIC ${RFPT_CORE_SOURCES})
target_include_directories(rfpt_fw_core PUBLIC ${FW_DIR}/rfpt_fw_core/src)
target_compile_options(rfpt_fw_core PRIVATE ${COMMON} ${RFPT_WARNINGS} -fno-exceptions -fno-rtti -ffp-contract=off)
target_link_libraries(rfpt_fw_core PUBLIC rfpt_ctrl_core)  # the controller on the board (below)

# start-up (vector table, FPU on, semihosting command line and exit) and the memory map
add_library(qemu_startup OBJECT startup.c)
target_compile_options(qemu_startup PRIVATE ${COMMON} -Wall -Wextra -Werror)
set(QEMU_LINK -T${CMAKE_CURRENT_SOURCE_DIR}/mps2_an500.ld -specs=rdimon.specs -Wl,--gc-sections)

function(qemu_executable name)
  add_executable(${name} ${ARGN} $<TARGET_OBJECTS:qemu_startup>)
  set_target_properties(${name} PROPERTIES SUFFIX ".elf")
  target_link_libraries(${name} PRIVATE rfpt_fw_core)
  target_include_directories(${name} PRIVATE ${FW_DIR}/host ${FW_DIR}/tests)
  target_include_directories(${name} SYSTEM PRIVATE ${HEADERS_DIR})
  # -ffp-contract=off: the tests compare with the cores bit for bit, so they round as the cores do
  target_compile_options(${name} PRIVATE ${COMMON} -Wall -Wextra -Werror -ffp-contract=off)
  target_link_options(${name} PRIVATE ${QEMU_LINK} -Wl,-Map=${CMAKE_BINARY_DIR}/${name}.map)
  set_property(TARGET ${name} APPEND PROPERTY LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mps2_an500.ld)
endfunction()

include(${FW_DIR}/tests/sources.cmake)  # RFPT_TEST_SOURCES, the host's list
qemu_executable(fw_tests ${RFPT_TEST_SOURCES})
# newlib has no threads and no POSIX signals
target_compile_definitions(fw_tests PRIVATE RFPT_VECTORS_PATH="${RFPT_VECTORS}"
    DOCTEST_CONFIG_NO_MULTITHREADING DOCTEST_CONFIG_NO_POSIX_SIGNALS)
qemu_executable(fuzz_parser ${FW_DIR}/tests/fuzz_parser.cpp)

# The controller core as the firmware image gets it (-O2, no exceptions, no RTTI, no fused
# multiply-add: -ffp-contract=off as in the host library, so both round each expression alike) and
# the shared open-loop input vectors stepped by it (tests/ctrl_vectors.cpp), compared with the host
# core's records by scripts/test-firmware-qemu.sh; the same run times each step (-icount, SysTick).
file(GLOB RFPT_CTRL_SOURCES CONFIGURE_DEPENDS ${FW_DIR}/rfpt_ctrl_core/src/rfpt_ctrl/*.cpp)
add_library(rfpt_ctrl_core STATIC ${RFPT_CTRL_SOURCES})
target_include_directories(rfpt_ctrl_core PUBLIC ${FW_DIR}/rfpt_ctrl_core/src)
# the board's supervisor windows (rfpt_sup.h): saturation_stop_window_s up to 30 s, the others 10 s
target_compile_definitions(rfpt_ctrl_core PUBLIC RFPT_SUP_MAX_STOP_BLOCKS=3000 RFPT_SUP_MAX_BLOCKS=1000)
target_compile_options(rfpt_ctrl_core PRIVATE ${COMMON} ${RFPT_WARNINGS} -fno-exceptions -fno-rtti
    -ffp-contract=off -fno-fast-math)
qemu_executable(ctrl_vectors ${FW_DIR}/tests/ctrl_vectors.cpp)
target_link_libraries(ctrl_vectors PRIVATE rfpt_ctrl_core)
