# Teensy 4.0 image of the sketch (teensy/rfpt_teensy), the firmware core (rfpt_fw_core) and a Teensy 4
# core (TEENSY_CORE_DIR, a teensy4/ folder as Teensyduino, arduino-cli or PlatformIO install it; the
# core is the user's, never copied into the project). Built by scripts/build-firmware.sh into
# build/firmware-teensy40 with the toolchain file cmake/arm-none-eabi-cortex-m7.cmake:
#   rfpt_teensy.elf, rfpt_teensy.hex (what teensy_loader_cli flashes), rfpt_teensy.map, *.su
# Flags: Teensyduino's for a Teensy 4.0 at 600 MHz, USB type Serial, "Faster" (-O2) — the core's own
# files exactly as Teensyduino compiles them, the project's files with strict warnings as errors.
cmake_minimum_required(VERSION 3.18)
project(rfpt_teensy40 LANGUAGES C CXX ASM)

set(TEENSY_CORE_DIR "" CACHE PATH "A Teensy 4 core folder (teensy4/: Arduino.h, imxrt1062.ld, ...)")
if(NOT EXISTS "${TEENSY_CORE_DIR}/imxrt1062.ld" OR NOT EXISTS "${TEENSY_CORE_DIR}/Arduino.h")
  message(FATAL_ERROR "TEENSY_CORE_DIR='${TEENSY_CORE_DIR}' is not a Teensy 4 core folder "
                      "(no imxrt1062.ld / Arduino.h)")
endif()
set(FW_DIR ${CMAKE_CURRENT_SOURCE_DIR}/..)

# Teensyduino's boards.txt for teensy40 (usb=serial, speed=600, opt=o2std); the core's Makefile adds
# USING_MAKEFILE, which replaces setup()/loop() by a blink loop: not for a sketch.
set(TEENSY_DEFS __IMXRT1062__ ARDUINO_TEENSY40 F_CPU=600000000 USB_SERIAL LAYOUT_US_ENGLISH
    ARDUINO=10813 TEENSYDUINO=159)
set(TEENSY_COMMON -O2 -g -Wall -ffunction-sections -fdata-sections -nostdlib -fstack-usage)
set(TEENSY_CXX -std=gnu++17 -fno-exceptions -fpermissive -fno-rtti -fno-threadsafe-statics
    -felide-constructors -Wno-error=narrowing)
# the project's own files: the host build's warnings (firmware/CMakeLists.txt) plus the MCU's
set(RFPT_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wsign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Wnull-dereference -Wdouble-promotion -Werror)

# --- the Teensy 4 core, as Teensyduino builds it (every .c/.cpp/.S of the folder, one archive) ---
file(GLOB TEENSY_CORE_SOURCES CONFIGURE_DEPENDS
     ${TEENSY_CORE_DIR}/*.c ${TEENSY_CORE_DIR}/*.cpp ${TEENSY_CORE_DIR}/*.S)
add_library(teensy4_core STATIC ${TEENSY_CORE_SOURCES})
target_compile_definitions(teensy4_core PUBLIC ${TEENSY_DEFS})
# SYSTEM: the core's headers do not speak for the project's warnings
target_include_directories(teensy4_core SYSTEM PUBLIC ${TEENSY_CORE_DIR})
target_compile_options(teensy4_core PUBLIC ${TEENSY_COMMON}
    $<$<COMPILE_LANGUAGE:CXX>:${TEENSY_CXX}> $<$<COMPILE_LANGUAGE:ASM>:-x assembler-with-cpp>)

# --- the controller core (firmware/rfpt_ctrl_core/src): the controller on the board; no fused
# multiply-add (-ffp-contract=off), as the host library rounds, so both give the same digits ------
file(GLOB RFPT_CTRL_SOURCES CONFIGURE_DEPENDS ${FW_DIR}/rfpt_ctrl_core/src/rfpt_ctrl/*.cpp)
add_library(rfpt_ctrl_core STATIC ${RFPT_CTRL_SOURCES})
target_include_directories(rfpt_ctrl_core PUBLIC ${FW_DIR}/rfpt_ctrl_core/src)
# the board's supervisor windows (rfpt_sup.h): saturation_stop_window_s up to 30 s, the others 10 s
target_compile_definitions(rfpt_ctrl_core PUBLIC RFPT_SUP_MAX_STOP_BLOCKS=3000 RFPT_SUP_MAX_BLOCKS=1000)
target_compile_options(rfpt_ctrl_core PRIVATE ${TEENSY_COMMON} ${TEENSY_CXX} ${RFPT_WARNINGS}
    -ffp-contract=off -fno-fast-math)

# --- the firmware core (an Arduino library: firmware/rfpt_fw_core/src) -------------------------
file(GLOB RFPT_CORE_SOURCES CONFIGURE_DEPENDS ${FW_DIR}/rfpt_fw_core/src/rfpt_fw/*.cpp)
add_library(rfpt_fw_core STATIC ${RFPT_CORE_SOURCES})
target_include_directories(rfpt_fw_core PUBLIC ${FW_DIR}/rfpt_fw_core/src)
target_compile_options(rfpt_fw_core PRIVATE ${TEENSY_COMMON} ${TEENSY_CXX} ${RFPT_WARNINGS} -ffp-contract=off)
target_link_libraries(rfpt_fw_core PUBLIC rfpt_ctrl_core)

# --- the sketch: the .ino is C++ (it includes Arduino.h itself and declares before use, so the
# Arduino builder's prototype generation adds nothing) --------------------------------------------
set(SKETCH ${CMAKE_CURRENT_SOURCE_DIR}/rfpt_teensy/rfpt_teensy.ino)
set_source_files_properties(${SKETCH} PROPERTIES LANGUAGE CXX COMPILE_OPTIONS "-xc++")
add_executable(rfpt_teensy.elf ${SKETCH})
set_target_properties(rfpt_teensy.elf PROPERTIES SUFFIX "" LINKER_LANGUAGE CXX)
target_include_directories(rfpt_teensy.elf PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/rfpt_teensy)
target_compile_options(rfpt_teensy.elf PRIVATE ${TEENSY_COMMON} ${TEENSY_CXX} ${RFPT_WARNINGS})
# Teensyduino's link: -O2 -Wl,--gc-sections,--relax -T imxrt1062.ld ... -lm -lstdc++
# (its -larm_cortexM7lfsp_math is CMSIS-DSP, which the sketch does not use)
target_link_options(rfpt_teensy.elf PRIVATE -O2 -Wl,--gc-sections,--relax
    -T${TEENSY_CORE_DIR}/imxrt1062.ld -Wl,-Map=${CMAKE_BINARY_DIR}/rfpt_teensy.map)
target_link_libraries(rfpt_teensy.elf PRIVATE rfpt_fw_core rfpt_ctrl_core teensy4_core m stdc++)
set_property(TARGET rfpt_teensy.elf APPEND PROPERTY LINK_DEPENDS ${TEENSY_CORE_DIR}/imxrt1062.ld)

# the core Makefile's objcopy: Intel HEX without the EEPROM emulation section
add_custom_command(OUTPUT ${CMAKE_BINARY_DIR}/rfpt_teensy.hex
    COMMAND ${CMAKE_OBJCOPY} -O ihex -R .eeprom $<TARGET_FILE:rfpt_teensy.elf> ${CMAKE_BINARY_DIR}/rfpt_teensy.hex
    DEPENDS rfpt_teensy.elf VERBATIM)
add_custom_target(hex ALL DEPENDS ${CMAKE_BINARY_DIR}/rfpt_teensy.hex)
