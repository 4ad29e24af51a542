# The native controller and plant cores (firmware/rfpt_ctrl_core, firmware/rfpt_sim_core) and their
# host library librfpt_native.so (ctypes: rfpt_controller/native.py, rfpt_sim/native.py).
# Included by CMakeLists.txt. -ffp-contract=off: no fused multiply-add, so each expression rounds
# where the Python reference's does (the equivalence tests compare them to 1e-9, and they agree
# to the last bit on the same machine).
set(RFPT_NATIVE_FP_FLAGS -ffp-contract=off -fno-fast-math)

set(CTRL_DIR ${CMAKE_CURRENT_SOURCE_DIR}/rfpt_ctrl_core/src)
set(SIMC_DIR ${CMAKE_CURRENT_SOURCE_DIR}/rfpt_sim_core/src)

# --- the controller core, as the MCU gets it: no exceptions, no RTTI, no heap ----------------
add_library(rfpt_ctrl_obj OBJECT
    ${CTRL_DIR}/rfpt_ctrl/param_spec.cpp
    ${CTRL_DIR}/rfpt_ctrl/hammerstein.cpp
    ${CTRL_DIR}/rfpt_ctrl/controller.cpp
    ${CTRL_DIR}/rfpt_ctrl/capi.cpp
    ${CTRL_DIR}/rfpt_ctrl/supervisor.cpp)
target_include_directories(rfpt_ctrl_obj PUBLIC ${CTRL_DIR})
target_compile_options(rfpt_ctrl_obj PRIVATE ${RFPT_WARNINGS} ${RFPT_NATIVE_FP_FLAGS} -fno-exceptions -fno-rtti)
add_library(rfpt_ctrl_core STATIC $<TARGET_OBJECTS:rfpt_ctrl_obj>)
target_include_directories(rfpt_ctrl_core PUBLIC ${CTRL_DIR})

# --- the plant core (host only) ---------------------------------------------------------------
add_library(rfpt_sim_obj OBJECT ${SIMC_DIR}/rfpt_sim/plant.cpp ${SIMC_DIR}/rfpt_sim/capi.cpp)
target_include_directories(rfpt_sim_obj PUBLIC ${SIMC_DIR} ${CTRL_DIR})
target_compile_options(rfpt_sim_obj PRIVATE ${RFPT_WARNINGS} ${RFPT_NATIVE_FP_FLAGS} -fno-exceptions -fno-rtti)

# --- C ABI shared library for ctypes: both cores ----------------------------------------------
add_library(rfpt_native SHARED $<TARGET_OBJECTS:rfpt_ctrl_obj> $<TARGET_OBJECTS:rfpt_sim_obj>)
