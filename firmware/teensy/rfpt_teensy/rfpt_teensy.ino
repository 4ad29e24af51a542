// RFPT testbench motor firmware for Teensy 4.0 (Teensyduino). Protocol: docs/PROTOCOL.md.
//
// All logic (codec, state machine, watchdog, control tick) lives in the hardware-independent core
// library firmware/rfpt_fw_core, the same code that is built and tested on the host; this sketch
// only provides TeensyHal and the scheduling:
//   - IntervalTimer ISR at 1 kHz: Firmware::tick() (encoder sample and edge velocity, watchdog,
//     PWM echo, TLM into a ring); pin-change ISRs on the encoder pins time-stamp every edge
//   - loop(): USB serial RX -> Firmware::on_rx() (with the tick masked; a CMD drives the PWM at once),
//     TX ring -> USB serial.
// Build: scripts/build-firmware.sh (or the Arduino IDE, arduino-cli, PlatformIO): firmware/README.md.
#include <Arduino.h>
#include <IntervalTimer.h>

#include <rfpt_fw_core.h>

#include "teensy_hal.h"

namespace {

rfpt_teensy::TeensyHal g_hal;
rfpt_fw::Firmware g_fw(g_hal);  // default Config: PROTOCOL §7 values
// The controller on the board (rfpt_fw/board_controller.hpp): static storage, configured at boot with
// the parameter spec's defaults and the FIT0185's 8384 counts/rev; driven by the tick only in
// on-board mode (Firmware::start_onboard).
rfpt_fw::BoardController g_ctrl;
constexpr double kCountsPerRev = 8384.0;
IntervalTimer g_tick_timer;

void tick_isr() { g_fw.tick(); }  // PROTOCOL §6, 1 kHz

void update_led() {
  // ARMED: on; FAULT: 4 Hz blink; DISARMED: 1 Hz short blip.
  const uint32_t ms = millis();
  bool on = false;
  noInterrupts();
  const rfpt_fw::McuState st = g_fw.state();
  interrupts();
  switch (st) {
    case rfpt_fw::McuState::kArmed: on = true; break;
    case rfpt_fw::McuState::kFault: on = (ms / 125u) & 1u; break;
    case rfpt_fw::McuState::kDisarmed: on = (ms % 1000u) < 50u; break;
  }
  digitalWriteFast(rfpt_teensy::pins::kLed, on ? HIGH : LOW);
}

}  // namespace

void setup() {
  // Outputs LOW before anything else (PROTOCOL §6). Pull-downs on the H-bridge inputs keep the
  // motor off during reset, before this line runs (firmware/README.md, wiring).
  g_hal.begin_outputs_low();
  g_fw.begin();
  rfpt_param_error err;
  if (g_ctrl.configure(RFPT_CTRL_PARAMS_DEFAULT, kCountsPerRev, 0.0, &err) == 0) {
    g_fw.attach_controller(&g_ctrl);
  }
  pinMode(rfpt_teensy::pins::kLed, OUTPUT);
  Serial.begin(115200);  // USB CDC: the rate is ignored; do not wait for the host
  g_hal.begin_encoder();
  g_tick_timer.priority(128);
  g_tick_timer.begin(tick_isr, rfpt_fw::Config{}.tick_period_us);
}

void loop() {
  // RX: feed received bytes to the core in small chunks, each with the tick ISR masked
  // (the core is not re-entrant; a 64-byte chunk takes a few microseconds).
  uint8_t buf[64];
  int avail = Serial.available();
  while (avail > 0) {
    const size_t want = avail < 64 ? static_cast<size_t>(avail) : sizeof buf;
    const size_t n = Serial.readBytes(reinterpret_cast<char*>(buf), want);
    if (n == 0) break;
    noInterrupts();
    g_fw.on_rx(buf, n);
    interrupts();
    avail = Serial.available();
  }
  // TX: drain what the ticks queued, never blocking.
  g_hal.service_tx();
  update_led();
}
