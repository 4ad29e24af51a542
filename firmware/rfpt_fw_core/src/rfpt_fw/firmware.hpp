// MCU logic: receive path, state machine, watchdog, 1 kHz control tick, PROTOCOL §3-§7.
// A CMD drives the output when it arrives; the tick reports the time-weighted mean (PROTOCOL §6).
#pragma once

#include <cstddef>
#include <cstdint>

#include "rfpt_fw/board_controller.hpp"
#include "rfpt_fw/edge_velocity.hpp"
#include "rfpt_fw/frame.hpp"
#include "rfpt_fw/hal.hpp"
#include "rfpt_fw/trips.hpp"

namespace rfpt_fw {

constexpr std::uint16_t kFwVersion = 0x0400;  // 4.0 (board trips, LIMITS), PROTOCOL §9 (independent of the wire ver)

/// Tunables; defaults are the PROTOCOL §7/§9 values (the host learns them from HELLO_ACK).
struct Config {
  std::uint32_t watchdog_us = 100000;        // command watchdog
  std::uint32_t tick_period_us = 1000;       // 1 kHz
  std::int16_t pwm_max = kPwmMax;            // clamp, 8-bit PWM
  std::uint16_t storm_threshold = 20;        // bad frames per window while ARMED -> FAULT
  std::uint32_t storm_window_us = 100000;
  std::uint32_t encoder_jump_max_counts = 1000;  // per tick while ARMED; 0 disables the check
  Limits default_limits{};  // in force from each HELLO until a LIMITS is accepted (PROTOCOL §7.1)
};

/// Receive-side and transmit-side counters (TLM carries the u16 aggregates, PROTOCOL §8).
struct Stats {
  std::uint32_t crc_errors = 0;
  std::uint32_t oversize_errors = 0;
  std::uint32_t cobs_errors = 0;
  std::uint32_t short_errors = 0;
  std::uint32_t version_errors = 0;
  std::uint32_t type_errors = 0;
  std::uint32_t length_errors = 0;
  std::uint32_t no_session = 0;
  std::uint32_t wrong_session = 0;
  std::uint32_t duplicates = 0;
  std::uint32_t old_seq = 0;
  std::uint32_t seq_gaps = 0;        // frames lost between accepted ones (not an error)
  std::uint32_t rx_ok = 0;
  std::uint32_t cmds_ignored = 0;    // valid CMD while not ARMED
  std::uint32_t arms_refused = 0;    // valid ARM while the host is not connected
  std::uint32_t limits_refused = 0;  // valid LIMITS frame refused (LIMITS_ACK status != 0)
  std::uint32_t tx_frames = 0;
  std::uint32_t tx_dropped = 0;
  std::uint32_t ticks = 0;

  std::uint32_t frame_errors() const {
    return oversize_errors + cobs_errors + short_errors + version_errors + type_errors +
           length_errors;
  }
  std::uint32_t seq_rejects() const { return no_session + wrong_session + duplicates + old_seq; }
};

/// The firmware core. Not thread-safe: on the MCU, call on_rx() with the tick interrupt masked.
class Firmware {
 public:
  Firmware(Hal& hal, const Config& cfg);
  explicit Firmware(Hal& hal) : Firmware(hal, Config{}) {}

  /// Boot: outputs LOW, DISARMED, no session. Call once before the first tick.
  void begin();

  /// Feed received bytes (any chunking). Frames are handled as their delimiter arrives, stamped
  /// with hal.micros(); an accepted CMD drives the output at once (PROTOCOL §6).
  void on_rx(const std::uint8_t* data, std::size_t n);

  /// The 1 kHz control tick, PROTOCOL §6.
  void tick();

  McuState state() const { return state_; }
  std::uint16_t faults() const { return faults_; }
  std::uint16_t session() const { return session_; }
  std::int16_t pwm_output() const { return pwm_out_; }
  const Stats& stats() const { return stats_; }
  const Config& config() const { return cfg_; }
  /// The limits in force (PROTOCOL §7.1).
  const Limits& limits() const { return limits_; }

  /// The controller on the board (board_controller.hpp; storage owned by the caller, nullptr: none).
  void attach_controller(BoardController* c);
  /// On-board mode: while ARMED the tick steps the attached, configured controller on its own sample
  /// and drives its command (after the report value of the interval that ended, so the next TLM
  /// echoes it); CMDs are ignored and any accepted frame of the session feeds the watchdog. ARM starts
  /// the controller at step 0; a HELLO or a link loss ends the mode. The serial protocol (version 4)
  /// has no frame that selects it: this is its entry. False (mode off) without a configured controller.
  bool start_onboard();
  void stop_onboard() { onboard_ = false; }
  bool onboard() const { return onboard_; }
  const BoardController* controller() const { return ctrl_; }

 private:
  void handle_encoded(const std::uint8_t* enc, std::size_t n);
  void handle_frame(const FrameView& f);
  void handle_limits(const FrameView& f);
  void step_controller(std::uint32_t now, std::int32_t enc, const TlmPayload& t, bool edge_timing);
  void check_trips(std::uint32_t now, std::int32_t enc, std::uint32_t interval_us);
  void send_pending();
  void count_bad_frame(ParseStatus s);
  void enter_fault(std::uint16_t bit);
  void disarm_now();
  void set_output(std::int16_t pwm);
  void accumulate(std::uint32_t now);
  void link_lost();
  void send(FrameType type, const std::uint8_t* payload, std::size_t len);
  std::int16_t clamp_pwm(std::int16_t pwm, bool* clamped) const;

  Hal& hal_;
  Config cfg_;
  FrameAssembler asm_;
  Stats stats_;

  McuState state_ = McuState::kDisarmed;
  std::uint16_t faults_ = 0;
  std::uint16_t session_ = 0;  // 0 = none
  std::uint16_t rx_last_seq_ = 0;
  std::uint16_t tx_seq_ = 0;

  // latest command (PROTOCOL §6)
  bool cmd_valid_ = false;
  std::int16_t cmd_pwm_ = 0;
  std::uint16_t cmd_answers_seq_ = 0;
  std::uint16_t last_cmd_seq_ = 0;
  std::uint32_t last_cmd_us_ = 0;

  // the output now, and what the running interval saw (reported by the next TLM, PROTOCOL §6)
  std::int16_t pwm_out_ = 0;
  std::uint32_t seg_start_us_ = 0;     // when pwm_out_ was set (or the interval began)
  std::int64_t interval_area_ = 0;     // integral of the output over the interval so far [PWM*us]
  std::uint16_t interval_answers_seq_ = 0;
  std::uint8_t interval_flags_ = 0;
  bool cmd_clamped_ = false;           // the CMD in effect was clamped

  bool have_prev_tick_ = false;
  std::uint32_t prev_tick_us_ = 0;
  std::int32_t prev_encoder_ = 0;
  EdgeVelocity edge_velocity_;
  bool was_connected_ = false;

  std::uint32_t storm_start_us_ = 0;
  std::uint16_t storm_count_ = 0;

  bool ack_pending_ = false;
  std::uint32_t ack_nonce_ = 0;

  // the session's trip limits and their monitor (PROTOCOL §7.1)
  Limits limits_{};
  TripMonitor trips_;
  bool limits_ack_pending_ = false;
  LimitsAckPayload limits_ack_{};
  bool pong_pending_ = false;
  std::uint8_t pong_data_[kMaxPayloadSize] = {};
  std::size_t pong_len_ = 0;

  BoardController* ctrl_ = nullptr;
  bool onboard_ = false;
};

}  // namespace rfpt_fw
