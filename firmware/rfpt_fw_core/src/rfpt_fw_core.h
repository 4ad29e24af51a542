// Umbrella header of the RFPT firmware core (Arduino library entry point).
// The core is plain C++17 without Arduino headers; see docs/PROTOCOL.md.
#pragma once

#include "rfpt_fw/board_controller.hpp"
#include "rfpt_fw/cobs.hpp"
#include "rfpt_fw/crc32.hpp"
#include "rfpt_fw/edge_velocity.hpp"
#include "rfpt_fw/firmware.hpp"
#include "rfpt_fw/frame.hpp"
#include "rfpt_fw/hal.hpp"
