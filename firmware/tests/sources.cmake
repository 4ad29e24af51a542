# The firmware test files, shared by the host build (firmware/CMakeLists.txt) and the QEMU build
# (firmware/qemu/CMakeLists.txt): a new test file is added here once and runs on both.
set(RFPT_TEST_SOURCES
    ${CMAKE_CURRENT_LIST_DIR}/doctest_main.cpp
    ${CMAKE_CURRENT_LIST_DIR}/test_codec.cpp
    ${CMAKE_CURRENT_LIST_DIR}/test_vectors.cpp
    ${CMAKE_CURRENT_LIST_DIR}/test_firmware.cpp
    ${CMAKE_CURRENT_LIST_DIR}/test_edge_velocity.cpp
    ${CMAKE_CURRENT_LIST_DIR}/test_clock_wrap.cpp
    ${CMAKE_CURRENT_LIST_DIR}/test_trips.cpp
    ${CMAKE_CURRENT_LIST_DIR}/test_board_controller.cpp)
