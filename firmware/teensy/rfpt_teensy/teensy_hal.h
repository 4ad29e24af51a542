// Teensy 4.0 implementation of rfpt_fw::Hal: PJRC Encoder, analogWrite PWM + direction pin(s),
// USB serial with DTR, and an interrupt-safe TX ring (ISR producer, loop consumer).
#pragma once

#include <Arduino.h>
#include <Encoder.h>

#include <rfpt_fw_core.h>

namespace rfpt_teensy {

// ---- pin assignment (firmware/README.md has the wiring) ----
namespace pins {
constexpr uint8_t kEncA = 2;     // encoder channel A (3.3 V logic!)
constexpr uint8_t kEncB = 3;     // encoder channel B
constexpr uint8_t kPwm = 5;      // H-bridge PWM / EN / PWMA
constexpr uint8_t kDir = 6;      // H-bridge DIR / IN1 / AIN1
constexpr uint8_t kDirN = 7;     // IN2 / AIN2 = !DIR (L298N, TB6612); unused on a PWM+DIR driver
constexpr uint8_t kEnable = 8;   // TB6612 STBY (high while driving); unused otherwise
constexpr uint8_t kLed = 13;     // on-board LED: state
}  // namespace pins

// 20 kHz: inaudible, fine for TB6612 (<= 100 kHz) and Cytron MD10C (<= 20 kHz). For an L298N
// (slow bipolar bridge) use 1..5 kHz.
constexpr float kPwmFrequencyHz = 20000.0f;
constexpr uint8_t kPwmResolutionBits = 8;  // +-255, PROTOCOL §4.1

class TeensyHal final : public rfpt_fw::Hal {
 public:
  TeensyHal() : enc_(pins::kEncA, pins::kEncB) {}

  /// First thing in setup(): every H-bridge input an output driven LOW.
  void begin_outputs_low() {
    const uint8_t outs[] = {pins::kPwm, pins::kDir, pins::kDirN, pins::kEnable};
    for (uint8_t p : outs) {
      digitalWriteFast(p, LOW);
      pinMode(p, OUTPUT);
      digitalWriteFast(p, LOW);
    }
    analogWriteResolution(kPwmResolutionBits);
    analogWriteFrequency(pins::kPwm, kPwmFrequencyHz);
    analogWrite(pins::kPwm, 0);
  }

  void begin_encoder() { enc_.write(0); }

  // ---- rfpt_fw::Hal ----
  uint32_t micros() override { return ::micros(); }

  int32_t encoder_counts() override { return enc_.read(); }

  void set_pwm(int16_t pwm) override {
    // sign-magnitude drive: direction pin(s), then duty; 0 = everything LOW (PROTOCOL §6)
    const int duty = pwm < 0 ? -pwm : pwm;  // the core clamps to 255
    if (duty == 0) {
      analogWrite(pins::kPwm, 0);
      digitalWriteFast(pins::kDir, LOW);
      digitalWriteFast(pins::kDirN, LOW);
      digitalWriteFast(pins::kEnable, LOW);
      return;
    }
    const bool reverse = pwm < 0;
    if (reverse != reverse_) {
      analogWrite(pins::kPwm, 0);  // duty off while the direction pins change
      reverse_ = reverse;
    }
    digitalWriteFast(pins::kDir, reverse ? HIGH : LOW);
    digitalWriteFast(pins::kDirN, reverse ? LOW : HIGH);
    digitalWriteFast(pins::kEnable, HIGH);
    analogWrite(pins::kPwm, duty);
  }

  bool host_connected() override { return Serial.dtr(); }  // PROTOCOL §7: DTR = host present

  size_t write(const uint8_t* data, size_t n) override {
    // called from the tick ISR only: single producer
    const uint32_t head = head_;
    const uint32_t tail = tail_;
    const uint32_t used = head - tail;
    if (n > kRingSize - used) {
      return 0;  // all-or-nothing (Hal contract); the core flags TX_OVERRUN
    }
    for (size_t i = 0; i < n; ++i) ring_[(head + i) & kRingMask] = data[i];
    __asm__ volatile("dmb" ::: "memory");  // bytes visible before the index
    head_ = head + static_cast<uint32_t>(n);
    return n;
  }

  /// From loop(): move queued bytes to USB without blocking (single consumer).
  void service_tx() {
    bool wrote = false;
    for (;;) {
      const uint32_t head = head_;
      uint32_t tail = tail_;
      if (head == tail) break;
      int space = Serial.availableForWrite();
      if (space <= 0) break;
      uint32_t n = head - tail;
      const uint32_t contiguous = kRingSize - (tail & kRingMask);
      if (n > contiguous) n = contiguous;
      if (n > static_cast<uint32_t>(space)) n = static_cast<uint32_t>(space);
      Serial.write(&ring_[tail & kRingMask], n);
      __asm__ volatile("dmb" ::: "memory");
      tail_ = tail + n;
      wrote = true;
    }
    if (wrote) Serial.send_now();  // low latency for the 1 kHz loop
  }

 private:
  static constexpr uint32_t kRingSize = 4096;  // ~100 ms of telemetry
  static constexpr uint32_t kRingMask = kRingSize - 1;
  Encoder enc_;
  bool reverse_ = false;
  uint8_t ring_[kRingSize];
  volatile uint32_t head_ = 0;  // written by the ISR
  volatile uint32_t tail_ = 0;  // written by loop()
};

}  // namespace rfpt_teensy
