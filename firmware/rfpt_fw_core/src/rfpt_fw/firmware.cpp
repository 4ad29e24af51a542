// MCU logic, PROTOCOL §3-§7.
#include "rfpt_fw/firmware.hpp"

namespace rfpt_fw {

Firmware::Firmware(Hal& hal, const Config& cfg) : hal_(hal), cfg_(cfg) {
  if (cfg_.pwm_max < 0 || cfg_.pwm_max > kPwmMax) {
    cfg_.pwm_max = kPwmMax;  // never drive beyond the 8-bit range
  }
  if (check_limits(cfg_.default_limits, cfg_.pwm_max) != LimitsStatus::kAccepted) {
    // PROTOCOL §7.1: the built-in defaults, saturation at the clamp
    cfg_.default_limits = Limits{};
    cfg_.default_limits.sat_pwm = static_cast<std::uint16_t>(cfg_.pwm_max > 1 ? cfg_.pwm_max : 1);
  }
  limits_ = cfg_.default_limits;
}

void Firmware::begin() {
  // PROTOCOL §6: outputs LOW at boot.
  set_output(0);
  state_ = McuState::kDisarmed;
  faults_ = 0;
  session_ = 0;
  cmd_valid_ = false;
  cmd_clamped_ = false;
  interval_area_ = 0;
  interval_flags_ = 0;
  have_prev_tick_ = false;
  edge_velocity_.reset();
  was_connected_ = false;
  ack_pending_ = false;
  pong_pending_ = false;
  limits_ack_pending_ = false;
  limits_ = cfg_.default_limits;
  trips_.reset();
  asm_.reset();
}

void Firmware::accumulate(std::uint32_t now) {
  // PROTOCOL §6: integral of the output over the running interval, A += u * (now - t_set)
  interval_area_ += static_cast<std::int64_t>(pwm_out_) *
                    static_cast<std::int64_t>(now - seg_start_us_);  // wrap-safe difference
  seg_start_us_ = now;
}

void Firmware::set_output(std::int16_t pwm) {
  const std::uint32_t now = hal_.micros();
  accumulate(now);
  pwm_out_ = pwm;
  hal_.set_pwm(pwm);
  trips_.on_output(limits_, pwm, now);  // PROTOCOL §7.1: saturated stretches
}

std::int16_t Firmware::clamp_pwm(std::int16_t pwm, bool* clamped) const {
  // PROTOCOL §4.1: any i16 is legal on the wire, the MCU clamps to +-pwm_max (integer arithmetic).
  const std::int16_t hi = cfg_.pwm_max;
  const std::int16_t lo = static_cast<std::int16_t>(-cfg_.pwm_max);
  *clamped = pwm > hi || pwm < lo;
  return pwm > hi ? hi : (pwm < lo ? lo : pwm);
}

void Firmware::disarm_now() {
  cmd_valid_ = false;
  set_output(0);
}

void Firmware::enter_fault(std::uint16_t bit) {
  // PROTOCOL §7: latched, output 0 at once.
  faults_ = static_cast<std::uint16_t>(faults_ | bit);
  state_ = McuState::kFault;
  disarm_now();
}

void Firmware::attach_controller(BoardController* c) {
  ctrl_ = c;
  onboard_ = onboard_ && c != nullptr && c->configured();
}

bool Firmware::start_onboard() {
  onboard_ = ctrl_ != nullptr && ctrl_->configured();
  if (onboard_ && state_ == McuState::kArmed) {
    ctrl_->start();
  }
  return onboard_;
}

void Firmware::step_controller(std::uint32_t now, std::int32_t enc, const TlmPayload& t, bool edge_timing) {
  // on-board mode: the controller's command for the next interval, from the sample of this tick and
  // the mean PWM of the interval that ended (the TLM's report value)
  const std::int16_t pwm =
      ctrl_->step(now, enc, t.pwm_applied, edge_timing, t.edge_velocity_mcps, cfg_.pwm_max);
  if (pwm != pwm_out_) {
    set_output(pwm);
  }
}

void Firmware::link_lost() {
  // PROTOCOL §7 HOST_LINK_LOST: ARMED -> DISARMED, session dropped, FAULT stays.
  onboard_ = false;
  faults_ = static_cast<std::uint16_t>(faults_ | fault::kHostLinkLost);
  if (state_ == McuState::kArmed) {
    state_ = McuState::kDisarmed;
  }
  disarm_now();
  session_ = 0;
  ack_pending_ = false;
  pong_pending_ = false;
  limits_ack_pending_ = false;
  asm_.reset();  // drop a half-received frame of the old connection
}

void Firmware::on_rx(const std::uint8_t* data, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    switch (asm_.push(data[i])) {
      case FrameAssembler::Event::kFrame:
        handle_encoded(asm_.data(), asm_.size());
        break;
      case FrameAssembler::Event::kOversize:
        count_bad_frame(ParseStatus::kOversize);
        break;
      case FrameAssembler::Event::kNone:
        break;
    }
  }
}

void Firmware::count_bad_frame(ParseStatus s) {
  switch (s) {
    case ParseStatus::kOversize: ++stats_.oversize_errors; break;
    case ParseStatus::kCobs: ++stats_.cobs_errors; break;
    case ParseStatus::kShort: ++stats_.short_errors; break;
    case ParseStatus::kCrc: ++stats_.crc_errors; break;
    case ParseStatus::kVersion: ++stats_.version_errors; break;
    case ParseStatus::kType: ++stats_.type_errors; break;
    case ParseStatus::kLength: ++stats_.length_errors; break;
    case ParseStatus::kOk: return;
  }
  // PROTOCOL §7 RX_STORM: >= threshold bad frames within one window while ARMED.
  const std::uint32_t now = hal_.micros();
  if (storm_count_ == 0 || now - storm_start_us_ >= cfg_.storm_window_us) {
    storm_start_us_ = now;
    storm_count_ = 0;
  }
  if (storm_count_ < 0xFFFFu) {
    ++storm_count_;
  }
  if (state_ == McuState::kArmed && storm_count_ >= cfg_.storm_threshold) {
    enter_fault(fault::kRxStorm);
  }
}

void Firmware::handle_encoded(const std::uint8_t* enc, std::size_t n) {
  std::uint8_t scratch[kMaxFrameSize];
  FrameView f;
  const ParseStatus s = parse_encoded(enc, n, Direction::kToMcu, scratch, &f);
  if (s != ParseStatus::kOk) {
    count_bad_frame(s);
    return;
  }
  handle_frame(f);
}

void Firmware::handle_frame(const FrameView& f) {
  const std::uint32_t now = hal_.micros();
  // PROTOCOL §5: session and sequence rules.
  if (f.type == FrameType::kHello) {
    if (f.session == 0) {
      ++stats_.no_session;
      return;
    }
    if (f.session == session_ && !seq_newer(f.seq, rx_last_seq_)) {
      if (f.seq == rx_last_seq_) {
        ++stats_.duplicates;
      } else {
        ++stats_.old_seq;
      }
      return;
    }
  } else {
    if (session_ == 0) {
      ++stats_.no_session;
      return;
    }
    if (f.session != session_) {
      ++stats_.wrong_session;
      return;
    }
    const std::uint16_t d = seq_delta(f.seq, rx_last_seq_);
    if (d == 0) {
      ++stats_.duplicates;
      return;
    }
    if (d >= 0x8000u) {
      ++stats_.old_seq;
      return;
    }
    stats_.seq_gaps += static_cast<std::uint32_t>(d - 1u);
  }
  rx_last_seq_ = f.seq;
  ++stats_.rx_ok;
  if (onboard_ && f.type != FrameType::kHello) {
    last_cmd_us_ = now;  // on-board mode: any accepted frame of the session feeds the watchdog
  }

  switch (f.type) {
    case FrameType::kHello: {
      // PROTOCOL §5 HELLO rule: (re)start the session, ARMED -> DISARMED, FAULT stays.
      session_ = f.session;
      onboard_ = false;
      if (state_ == McuState::kArmed) {
        state_ = McuState::kDisarmed;
      }
      disarm_now();
      ack_nonce_ = unpack_hello(f.payload).nonce;
      ack_pending_ = true;
      pong_pending_ = false;
      limits_ = cfg_.default_limits;  // PROTOCOL §7.1: a new session starts with the board's defaults
      limits_ack_pending_ = false;
      break;
    }
    case FrameType::kArm:
      if (!hal_.host_connected()) {
        ++stats_.arms_refused;
        break;
      }
      if (state_ != McuState::kArmed) {  // PROTOCOL §6: ARM while ARMED is a no-op
        state_ = McuState::kArmed;
        faults_ = 0;
        cmd_valid_ = false;
        cmd_pwm_ = 0;
        last_cmd_us_ = now;  // the watchdog starts at ARM
        storm_count_ = 0;
        trips_.reset();      // PROTOCOL §7.1: the output is 0 here
        if (onboard_) {
          ctrl_->start();    // on-board mode: step 0 at the next tick
        }
      }
      break;
    case FrameType::kDisarm:
      if (state_ == McuState::kArmed) {
        state_ = McuState::kDisarmed;
      }
      disarm_now();
      break;
    case FrameType::kCmd: {
      last_cmd_seq_ = f.seq;
      if (state_ != McuState::kArmed || onboard_) {
        ++stats_.cmds_ignored;
        break;
      }
      const CmdPayload c = unpack_cmd(f.payload);
      cmd_pwm_ = c.pwm;
      cmd_answers_seq_ = c.answers_seq;
      cmd_valid_ = true;
      last_cmd_us_ = now;  // feeds the watchdog
      // PROTOCOL §6: applied on arrival, held until the next accepted CMD (or a cut to 0)
      bool clamped = false;
      const std::int16_t pwm = clamp_pwm(c.pwm, &clamped);
      cmd_clamped_ = clamped;
      set_output(pwm);
      interval_answers_seq_ = c.answers_seq;
      interval_flags_ = static_cast<std::uint8_t>(
          interval_flags_ | tlm_flag::kCmdValid | (clamped ? tlm_flag::kPwmClamped : 0u));
      break;
    }
    case FrameType::kPing:
      for (std::size_t i = 0; i < f.payload_len; ++i) {
        pong_data_[i] = f.payload[i];
      }
      pong_len_ = f.payload_len;
      pong_pending_ = true;
      break;
    case FrameType::kLimits:
      handle_limits(f);
      break;
    case FrameType::kTlm:
    case FrameType::kHelloAck:
    case FrameType::kPong:
    case FrameType::kLimitsAck:
      break;  // unreachable: parse_encoded(kToMcu) rejects MCU->host types
  }
}

void Firmware::handle_limits(const FrameView& f) {
  // PROTOCOL §7.1: accepted only while not ARMED and if valid; answered with the limits in force.
  const Limits l = unpack_limits(f.payload);
  const LimitsStatus st = state_ == McuState::kArmed ? LimitsStatus::kArmed : check_limits(l, cfg_.pwm_max);
  if (st == LimitsStatus::kAccepted) {
    limits_ = l;
  } else {
    ++stats_.limits_refused;
  }
  limits_ack_.answers_seq = f.seq;
  limits_ack_.status = static_cast<std::uint8_t>(st);
  limits_ack_.limits = limits_;
  limits_ack_pending_ = true;
}

void Firmware::check_trips(std::uint32_t now, std::int32_t enc, std::uint32_t interval_us) {
  // PROTOCOL §7.1: the board's own trips, while ARMED
  const std::uint16_t bits = trips_.check(limits_, now, enc, prev_encoder_, interval_us, have_prev_tick_);
  if (bits != 0u) {
    enter_fault(bits);
  }
}

void Firmware::send(FrameType type, const std::uint8_t* payload, std::size_t len) {
  std::uint8_t wire[kMaxWireSize];
  const std::size_t n = build_wire(type, session_, tx_seq_, payload, len, wire, sizeof wire);
  if (n == 0) {
    return;
  }
  tx_seq_ = static_cast<std::uint16_t>(tx_seq_ + 1u);  // PROTOCOL §5: +1 per frame sent
  if (hal_.write(wire, n) == n) {
    ++stats_.tx_frames;
  } else {
    ++stats_.tx_dropped;
    faults_ = static_cast<std::uint16_t>(faults_ | fault::kTxOverrun);
  }
}

void Firmware::send_pending() {
  // PROTOCOL §6 step 6: the answers due, before the TLM
  if (ack_pending_) {
    HelloAckPayload a;
    a.nonce = ack_nonce_;
    a.fw_version = kFwVersion;
    a.watchdog_ms = static_cast<std::uint16_t>(cfg_.watchdog_us / 1000u);
    a.tick_period_us = static_cast<std::uint16_t>(cfg_.tick_period_us);
    a.pwm_max = static_cast<std::uint16_t>(cfg_.pwm_max);
    std::uint8_t p[kHelloAckPayloadSize];
    pack_hello_ack(a, p);
    send(FrameType::kHelloAck, p, sizeof p);
    ack_pending_ = false;
  }
  if (limits_ack_pending_) {
    std::uint8_t p[kLimitsAckPayloadSize];
    pack_limits_ack(limits_ack_, p);
    send(FrameType::kLimitsAck, p, sizeof p);
    limits_ack_pending_ = false;
  }
  if (pong_pending_) {
    send(FrameType::kPong, pong_data_, pong_len_);
    pong_pending_ = false;
  }
}

void Firmware::tick() {
  // PROTOCOL §6 step 1: sample.
  const std::uint32_t now = hal_.micros();
  const std::int32_t enc = hal_.encoder_counts();
  EncoderEdges edges;
  const bool edge_timing = hal_.encoder_edges(&edges);
  const bool connected = hal_.host_connected();
  const bool had_prev_tick = have_prev_tick_;
  const std::uint32_t interval_us = now - prev_tick_us_;  // wrap-safe; used if had_prev_tick
  ++stats_.ticks;

  if (have_prev_tick_ && now - prev_tick_us_ > 2u * cfg_.tick_period_us) {
    faults_ = static_cast<std::uint16_t>(faults_ | fault::kTickOverrun);
  }

  // step 2: DTR drop (PROTOCOL §7 HOST_LINK_LOST).
  if (was_connected_ && !connected) {
    link_lost();
  }
  was_connected_ = connected;

  // step 3: watchdog, encoder jump, the board's trips (PROTOCOL §7, §7.1).
  if (state_ == McuState::kArmed) {
    if (now - last_cmd_us_ >= cfg_.watchdog_us) {
      enter_fault(fault::kWatchdog);
    } else if (cfg_.encoder_jump_max_counts != 0 && have_prev_tick_) {
      // wrap-safe difference of the 32-bit counter
      const std::uint32_t ud = static_cast<std::uint32_t>(enc) - static_cast<std::uint32_t>(prev_encoder_);
      const std::uint32_t mag = (ud & 0x80000000u) ? (0u - ud) : ud;
      if (mag > cfg_.encoder_jump_max_counts) {
        enter_fault(fault::kEncoderJump);
      }
    }
    if (state_ == McuState::kArmed) {
      check_trips(now, enc, interval_us);
    }
  }
  have_prev_tick_ = true;
  prev_tick_us_ = now;
  prev_encoder_ = enc;

  // step 4: the time-weighted mean of the output over the interval that just ended,
  // u_bar = (1 / T) * sum_i u_i * dt_i, rounded half away from zero (PROTOCOL §6).
  accumulate(now);
  TlmPayload t;
  t.t_us = now;
  t.encoder_counts = enc;
  t.pwm_applied = pwm_out_;  // first tick since boot: no interval yet, the output now
  if (had_prev_tick && interval_us != 0) {
    const std::int64_t d = static_cast<std::int64_t>(interval_us);
    const std::int64_t a = interval_area_;
    const std::int64_t q = a >= 0 ? (a + d / 2) / d : -((-a + d / 2) / d);
    t.pwm_applied = static_cast<std::int16_t>(q);  // |q| <= pwm_max: a mean of clamped values
  }
  t.applied_answers_seq = interval_answers_seq_;
  t.flags = interval_flags_;
  // PROTOCOL §6.1: period-measurement velocity from the last two encoder edges
  if (edge_timing) {
    t.edge_velocity_mcps = edge_velocity_.update(edges, now);
    t.flags = static_cast<std::uint8_t>(t.flags | tlm_flag::kEdgeVelocity);
  }

  // step 5: the next interval starts with the output as it is (a CMD holds until the next one).
  interval_area_ = 0;
  const bool cmd_in_effect = state_ == McuState::kArmed && cmd_valid_;
  interval_flags_ = cmd_in_effect ? static_cast<std::uint8_t>(
                                        tlm_flag::kCmdValid | (cmd_clamped_ ? tlm_flag::kPwmClamped : 0u))
                                  : 0u;
  if (onboard_ && state_ == McuState::kArmed) {
    step_controller(now, enc, t, edge_timing);
  }

  // step 6: send.
  if (!connected) {
    return;
  }
  send_pending();
  t.last_cmd_seq = last_cmd_seq_;
  t.state = static_cast<std::uint8_t>(state_);
  t.fault_bits = faults_;
  t.crc_errors = static_cast<std::uint16_t>(stats_.crc_errors & 0xFFFFu);
  t.frame_errors = static_cast<std::uint16_t>(stats_.frame_errors() & 0xFFFFu);
  t.seq_rejects = static_cast<std::uint16_t>(stats_.seq_rejects() & 0xFFFFu);
  t.rx_ok = static_cast<std::uint16_t>(stats_.rx_ok & 0xFFFFu);
  std::uint8_t p[kTlmPayloadSize];
  pack_tlm(t, p);
  send(FrameType::kTlm, p, sizeof p);
}

}  // namespace rfpt_fw
