// The controller on the board (board_controller.hpp).
#include "rfpt_fw/board_controller.hpp"

#include <cmath>
#include <limits>

namespace rfpt_fw {

namespace {
constexpr double kTwoPi = 6.283185307179586;
}  // namespace

int BoardController::configure(const rfpt_ctrl_params& p, double counts_per_rev, double q0_rad,
                               rfpt_param_error* err) {
  if (!(std::isfinite(counts_per_rev) && counts_per_rev > 0.0 && std::isfinite(q0_rad))) return -1;
  const int reason = rfpt_ctrl_validate(&p, err);
  if (reason != RFPT_PARAM_OK) return reason;
  if (rfpt_sup_fits(&p) == 0) return kWindowTooLong;
  rfpt_ctrl* c = rfpt_ctrl_init(storage_, sizeof storage_, &p, err);
  rfpt_sup* s = c != nullptr ? rfpt_sup_init(sup_storage_, sizeof sup_storage_, &p) : nullptr;
  if (s == nullptr) {  // validated and checked above: only the storage can refuse
    ctrl_ = nullptr;
    sup_ = nullptr;
    return -1;
  }
  ctrl_ = c;
  sup_ = s;
  rfpt_sup_attach(sup_, ctrl_);
  // rad per count = 2π / counts_per_rev
  rad_per_count_ = kTwoPi / counts_per_rev;
  q0_rad_ = q0_rad;
  start();
  return 0;
}

int BoardController::retune(const rfpt_ctrl_params& p, rfpt_param_error* err) {
  if (ctrl_ == nullptr) return -1;
  if (rfpt_sup_fits(&p) == 0) return kWindowTooLong;
  const int reason = rfpt_ctrl_set_params(ctrl_, &p, err);
  if (reason != RFPT_PARAM_OK) return reason;
  rfpt_sup_configure(sup_, &p);  // fits: checked above
  rfpt_sup_attach(sup_, ctrl_);  // the saturation level follows pwm_limit
  return 0;
}

void BoardController::start() {
  if (ctrl_ != nullptr) {
    rfpt_ctrl_reset(ctrl_, 0, 0.0);
    rfpt_sup_reset(sup_);
  }
  have_t0_ = false;
  t_s_ = 0.0;
  command_pwm_ = 0.0;
}

std::int16_t BoardController::step(std::uint32_t t_us, std::int32_t counts, std::int16_t applied_pwm,
                                   bool has_velocity, std::int32_t velocity_mcps, std::int16_t pwm_max) {
  if (ctrl_ == nullptr) return 0;
  // t_s advances by the wrap-safe difference of the micros() clock
  if (have_t0_) t_s_ += static_cast<double>(t_us - last_t_us_) * 1e-6;
  have_t0_ = true;
  last_t_us_ = t_us;
  // q = q0 + n·2π/cpr; v = (mcps/1000)·2π/cpr
  const double q_rad = q0_rad_ + static_cast<double>(counts) * rad_per_count_;
  const double v_rad_s = has_velocity ? static_cast<double>(velocity_mcps) * 1e-3 * rad_per_count_
                                       : std::numeric_limits<double>::quiet_NaN();
  const double u = rfpt_ctrl_step(ctrl_, t_s_, q_rad, static_cast<double>(applied_pwm), v_rad_s);
  command_pwm_ = u;
  if (!std::isfinite(u) || rfpt_ctrl_get_view(ctrl_)->status != RFPT_CTRL_STATUS_OK) return 0;
  const double lim = static_cast<double>(pwm_max);
  // round half away from zero, then clamp (protocol.pwm_to_wire)
  const double r = u >= 0.0 ? std::floor(u + 0.5) : -std::floor(-u + 0.5);
  return static_cast<std::int16_t>(r > lim ? lim : (r < -lim ? -lim : r));
}

}  // namespace rfpt_fw
