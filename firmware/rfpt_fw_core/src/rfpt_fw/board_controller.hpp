// The controller on the board: the RFPT controller core (firmware/rfpt_ctrl_core, rfpt_ctrl.h) stepped
// by the firmware's control tick on the board's own samples, without the host in the loop.
//
// Storage is static (kStorageBytes inside the object, no heap); the configuration is validated by the
// controller's parameter spec (rfpt_ctrl_validate: the rows generated from rfpt_controller/params.py,
// the node's spec), and a refused one leaves the configuration in force unchanged. Each step turns the
// tick's sample into the controller's units — t_s from the wrap-safe micros() differences since
// start(), q = q0 + counts·2π/counts_per_rev, the edge velocity in mcps to rad/s (NaN without edge
// timing), the applied PWM the interval's time-weighted mean (PROTOCOL §6) — and the command back
// into a PWM the H-bridge takes: rounded half away from zero, clamped to ±pwm_max, 0 when not finite.
// A status other than ok (refused sample, disabled, the supervisor's latched safe stop) commands 0.
// The supervisor is the host's (rfpt_ctrl/rfpt_sup.h, the port of rfpt_controller/supervisor.py)
// on the core's block hook: its degrades turn the forecast off, its safe stops latch PWM 0 until
// start(); a configuration whose supervisor windows the board cannot hold is refused.
#pragma once

#include <cstddef>
#include <cstdint>

#include "rfpt_ctrl/rfpt_ctrl.h"
#include "rfpt_ctrl/rfpt_sup.h"

namespace rfpt_fw {

class BoardController {
 public:
  /// Bytes reserved for the controller (rfpt_ctrl_sizeof() is 19272 on the Cortex-M7).
  static constexpr std::size_t kStorageBytes = 20480;
  /// configure/retune: a supervisor window longer than RFPT_SUP_MAX_*_BLOCKS blocks.
  static constexpr int kWindowTooLong = -3;

  /// Validate `p` (rfpt_ctrl_validate) and construct the controller; the encoder scale and the joint
  /// position at count 0. Returns 0, or the rfpt_param_reason (err says which row) with the earlier
  /// configuration kept; -1 for a scale that is not finite and positive or storage too small;
  /// kWindowTooLong for a supervisor window longer than the board holds.
  int configure(const rfpt_ctrl_params& p, double counts_per_rev, double q0_rad, rfpt_param_error* err);
  /// A run-time retune (rfpt_ctrl_set_params: validated as a whole, read-only fields kept).
  int retune(const rfpt_ctrl_params& p, rfpt_param_error* err);
  bool configured() const { return ctrl_ != nullptr; }

  /// Step 0 from the next sample (the estimator starts at that sample's position).
  void start();
  /// One tick: the PWM for the next interval.
  std::int16_t step(std::uint32_t t_us, std::int32_t counts, std::int16_t applied_pwm, bool has_velocity,
                    std::int32_t velocity_mcps, std::int16_t pwm_max);

  /// The controller's state after the last step (nullptr before configure).
  const rfpt_ctrl_view* view() const { return ctrl_ != nullptr ? rfpt_ctrl_get_view(ctrl_) : nullptr; }
  const rfpt_ctrl* controller() const { return ctrl_; }
  const rfpt_sup* supervisor() const { return sup_; }
  /// The last command as the controller computed it, before rounding [PWM].
  double command_pwm() const { return command_pwm_; }

 private:
  alignas(16) unsigned char storage_[kStorageBytes] = {};
  rfpt_ctrl* ctrl_ = nullptr;
  alignas(16) unsigned char sup_storage_[RFPT_SUP_STORAGE_BYTES] = {};
  rfpt_sup* sup_ = nullptr;
  double rad_per_count_ = 0.0;
  double q0_rad_ = 0.0;
  bool have_t0_ = false;
  std::uint32_t last_t_us_ = 0;
  double t_s_ = 0.0;
  double command_pwm_ = 0.0;
};

}  // namespace rfpt_fw
