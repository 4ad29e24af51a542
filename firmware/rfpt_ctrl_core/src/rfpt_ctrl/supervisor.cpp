// The loop's supervisor on the controller core's block hook (rfpt_sup.h): a line-by-line port of
// rfpt_controller/supervisor.py (Supervisor.configure/reset/block and the detectors) and of the hook
// of rfpt_controller/native.py (NativeRfptController._supervise).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <new>

#include "rfpt_ctrl/rfpt_sup.h"

namespace {

constexpr double kBlockS = 0.01;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInterruptionMinS = 0.01;
constexpr double kAtLimitMarginPwm = 0.5;
constexpr int kGradeOk = 0, kGradeDegraded = 1, kGradeStopped = 2;
constexpr int kStall = 16, kDivergence = 17, kPositiveFeedback = 18, kSaturation = 19, kModelUnhealthy = 20,
              kIterationDiverging = 21;

/// Boxcar sum of the last n <= N block values: S_m = S_{m-1} + v_m - v_{m-n}.
template <std::size_t N>
struct Window {
  double ring[N];
  int n = 1, i = 0;
  double total = 0.0;
  void start(int len) {
    n = len;
    i = 0;
    total = 0.0;
    for (int k = 0; k < n; ++k) ring[static_cast<std::size_t>(k)] = 0.0;
  }
  double push(double v) {
    const std::size_t at = static_cast<std::size_t>(i);
    total += v - ring[at];
    ring[at] = v;
    i = i + 1 < n ? i + 1 : 0;
    return total;
  }
};

/// Python's int(round(x)) for the window lengths: round half to even.
int py_round(double x) { return static_cast<int>(std::nearbyint(x)); }

}  // namespace

struct rfpt_sup {
  // configuration
  double dt_s = 0.001, block_s = 0.01;
  bool multi_step = false;
  double model_from_s = 0.0, stall_time_s = 0.0, stall_motion_rad = 0.0, reverse_velocity_rad_s = 0.0,
         reverse_time_s = 0.0, saturation_share_max = 0.0, error_degrade_rad = 0.0, error_stop_rad = 0.0,
         error_grace_s = 0.0, recovery_time_s = 0.0, qd_ref_max = 0.0, model_error_ratio_max = 0.0,
         forecast_trust_ratio = 0.0, contraction_share_max = 0.0, degrade_hold_s = 0.0, trace_max = 0.0;
  double pwm_limit = 255.0;
  int sat_n = 0, stop_n = 0, model_n = 0;
  // state
  int grade = kGradeOk;
  bool forecast_off = false;
  double not_contracting = 0.0;
  double t_end = -kInf;
  bool have_t_last = false;
  double t_last = 0.0, samples_last = 0.0;
  double sat = 0.0, sat_sign = 0.0;
  double pause_until = -1.0;
  bool sticky_off = false, gated = false;
  Window<RFPT_SUP_MAX_BLOCKS> sat_win, err_win, y_win, nc_win, steps_win;
  Window<RFPT_SUP_MAX_STOP_BLOCKS> stop_win;
  double stall_s = 0.0, stall_q = kNan, rev_s = 0.0, rev_v0 = 0.0;
  int rev_sign = 0;
  bool sat_degraded = false, err_degraded = false;
  double recover_until = -kInf, allowance0 = 0.0;
  double trace_p = 0.0;
  bool reset_requested = false;
  int n_events = 0;
  rfpt_sup_event events[RFPT_SUP_MAX_EVENTS];

  bool stopped() const { return grade == kGradeStopped; }
  void new_windows() {
    sat_win.start(sat_n);
    stop_win.start(stop_n);
    err_win.start(model_n);
    y_win.start(model_n);
    nc_win.start(model_n);
    steps_win.start(model_n);
  }
  int configure(const rfpt_ctrl_params& p);
  void reset();
  bool block(double t_s, double samples, double e_rad, double q_rad, double qd_rad_s, double model_error,
             double model_y);
  void check_stall(double t_s, double q_rad, bool full, double dur);
  void check_reverse(double t_s, double qd_rad_s, bool one_sign_full, double dur);
  void check_saturation(double t_s, double block_share);
  void check_interruption(double t_s, double dur, double n, double e);
  double allowance(double t_s) const;
  void check_error(double t_s, double e);
  void check_model(double t_s, double steps, double err2, double y2);
  void degrade(double t_s, int fault, bool sticky, double value);
  void stop(double t_s, int fault, double value);
  void add_event(int kind, int fault, double t_s, double value) {
    if (n_events < RFPT_SUP_MAX_EVENTS) events[n_events++] = {kind, fault, t_s, value};
  }
};

namespace {

/// Supervisor.configure's block length and window lengths [blocks]; false if one does not fit.
bool window_lengths(const rfpt_ctrl_params& p, double* block_s, int lengths[3]) {
  const double dt = p.dt_s;
  const int block_steps = std::max(py_round(kBlockS / dt), 1);
  *block_s = block_steps * dt;
  lengths[0] = std::max(py_round(p.saturation_window_s / *block_s), 1);
  lengths[1] = std::max(py_round(p.saturation_stop_window_s / *block_s), 1);
  lengths[2] = std::max(py_round(p.model_window_s / *block_s), 1);
  return lengths[0] <= RFPT_SUP_MAX_BLOCKS && lengths[1] <= RFPT_SUP_MAX_STOP_BLOCKS &&
         lengths[2] <= RFPT_SUP_MAX_BLOCKS;
}

}  // namespace

int rfpt_sup::configure(const rfpt_ctrl_params& p) {
  const double dt = p.dt_s;
  double bs = 0.0;
  int lengths[3];
  if (!window_lengths(p, &bs, lengths)) return -1;
  dt_s = dt;
  block_s = bs;
  pwm_limit = p.pwm_limit;
  multi_step = p.steps > 1;
  model_from_s = static_cast<double>(p.multistep_start_step) * dt + p.model_window_s - 0.5 * dt;
  stall_time_s = p.stall_time_s;
  stall_motion_rad = p.stall_motion_rad;
  reverse_velocity_rad_s = p.reverse_velocity_rad_s;
  reverse_time_s = p.reverse_time_s;
  saturation_share_max = p.saturation_share_max;
  error_degrade_rad = p.error_degrade_rad;
  error_stop_rad = p.error_stop_rad;
  error_grace_s = p.error_grace_s;
  recovery_time_s = p.recovery_time_s;
  // the reference's peak speed, eq 34: qd^N_max = A_t w_t
  qd_ref_max = std::fabs(p.trajectory_amplitude_rad) * 2.0 * 3.141592653589793 * p.trajectory_frequency_hz;
  model_error_ratio_max = p.model_error_ratio_max;
  forecast_trust_ratio = p.forecast_trust_ratio;
  contraction_share_max = p.contraction_share_max;
  degrade_hold_s = p.degrade_hold_s;
  trace_max = p.rls_p0 * static_cast<double>(p.hammerstein_na + p.hammerstein_n * (p.hammerstein_nb + 1));
  if (lengths[0] != sat_n || lengths[1] != stop_n || lengths[2] != model_n) {
    sat_n = lengths[0];
    stop_n = lengths[1];
    model_n = lengths[2];
    new_windows();
  }
  return 0;
}

void rfpt_sup::reset() {
  grade = kGradeOk;
  n_events = 0;
  forecast_off = false;
  not_contracting = 0.0;
  t_end = -kInf;
  have_t_last = false;
  samples_last = 0.0;
  sat = sat_sign = 0.0;
  pause_until = -1.0;
  sticky_off = gated = false;
  new_windows();
  stall_s = 0.0;
  stall_q = kNan;
  rev_s = rev_v0 = 0.0;
  rev_sign = 0;
  sat_degraded = err_degraded = false;
  recover_until = -kInf;
  allowance0 = 0.0;
}

bool rfpt_sup::block(double t_s, double samples, double e_rad, double q_rad, double qd_rad_s, double model_error,
                     double model_y) {
  if (grade == kGradeStopped) {
    sat = sat_sign = 0.0;
    return true;
  }
  if (!have_t_last) {
    // the first sample: the first block began one sample period before it
    have_t_last = true;
    t_last = t_s - dt_s;
    samples_last = samples - 1.0;
    t_end = t_last + block_s - 0.5 * dt_s;
    if (t_s < t_end) return false;
  }
  const double n = std::max(samples - samples_last, 1.0), s = sat;
  const double dur = t_s - t_last;
  t_last = t_s;
  samples_last = samples;
  t_end = t_s + block_s - 0.5 * dt_s;
  const bool full = s >= n;
  check_stall(t_s, q_rad, full, dur);
  check_reverse(t_s, qd_rad_s, full && std::fabs(sat_sign) >= n, dur);
  check_saturation(t_s, std::min(s / n, 1.0));
  const double e_abs = e_rad >= 0.0 ? e_rad : -e_rad;
  check_interruption(t_s, dur, n, e_abs);
  check_error(t_s, e_abs);
  check_model(t_s, n, model_error * model_error, model_y * model_y);
  if (0.0 <= pause_until && pause_until <= t_s) pause_until = -1.0;
  const bool held = sticky_off || pause_until >= 0.0;
  forecast_off = held || gated || stopped();
  sat = sat_sign = 0.0;
  if (stopped()) {
    t_end = -kInf;  // every sample from now on: block() answers the latch
    return true;
  }
  return false;
}

void rfpt_sup::check_stall(double t_s, double q_rad, bool full, double dur) {
  if (!full) {
    stall_s = 0.0;
    return;
  }
  if (stall_s == 0.0 || std::fabs(q_rad - stall_q) > stall_motion_rad) {
    stall_s = dur;
    stall_q = q_rad;
    return;
  }
  stall_s += dur;
  if (stall_s >= stall_time_s - 1e-9) stop(t_s, kStall, stall_s);
}

void rfpt_sup::check_reverse(double t_s, double qd_rad_s, bool one_sign_full, double dur) {
  const int sign = sat_sign > 0.0 ? 1 : -1;
  const double v = sign * qd_rad_s;  // < 0: moving against the command
  if (!one_sign_full || v > -reverse_velocity_rad_s) {
    rev_s = 0.0;
    return;
  }
  if (rev_s == 0.0 || sign != rev_sign) {
    rev_s = dur;
    rev_sign = sign;
    rev_v0 = v;
    return;
  }
  rev_s += dur;
  if (rev_s >= reverse_time_s - 1e-9) {
    if (v < rev_v0 - reverse_velocity_rad_s) {
      stop(t_s, kPositiveFeedback, qd_rad_s);
    } else {
      rev_s = dur;
      rev_v0 = v;
    }
  }
}

void rfpt_sup::check_saturation(double t_s, double block_share) {
  const double share = sat_win.push(block_share) / sat_win.n;
  const double long_share = stop_win.push(block_share) / stop_win.n;
  const double limit = saturation_share_max;
  if (long_share > limit) {
    stop(t_s, kSaturation, long_share);
  } else if (share > limit && !sat_degraded) {
    sat_degraded = true;
    degrade(t_s, kSaturation, true, share);
  } else if (share > 2.0 * limit && sat_degraded) {
    stop(t_s, kSaturation, share);
  }
}

void rfpt_sup::check_interruption(double t_s, double dur, double n, double e) {
  if (dur - block_s < kInterruptionMinS - 0.5 * dt_s) return;
  const double lost_s = dur - n * dt_s;
  // a_0 = max(a(t), |e_r| + qd^N_max (T_block - n dt))
  allowance0 = std::max(allowance(t_s), e + qd_ref_max * lost_s);
  recover_until = t_s + recovery_time_s;
}

double rfpt_sup::allowance(double t_s) const {
  if (!(t_s < recover_until)) return 0.0;
  // a(t) = a_0 (1 - (t - t_r) / T_rec)
  return allowance0 * (recover_until - t_s) / recovery_time_s;
}

void rfpt_sup::check_error(double t_s, double e) {
  const double a = allowance(t_s);
  if (a == 0.0 && recover_until > -kInf) recover_until = -kInf;
  if (t_s <= error_grace_s) return;
  if (e > error_stop_rad + a) {
    stop(t_s, kDivergence, e);
  } else if (e > error_degrade_rad + a && !err_degraded) {
    err_degraded = true;
    degrade(t_s, kDivergence, true, e);
  }
}

void rfpt_sup::check_model(double t_s, double steps, double err2, double y2) {
  const double e2 = err_win.push(err2);
  const double yy = y_win.push(y2);
  const double nc = nc_win.push(not_contracting);
  const double n_steps = steps_win.push(steps);
  not_contracting = 0.0;
  if (!multi_step || t_s < model_from_s) return;
  // r = sqrt(sum e^2 / sum y^2) over the window
  const double ratio = yy > 0.0 ? std::sqrt(e2 / yy) : 0.0;
  const double nc_share = nc / n_steps;
  gated = ratio > forecast_trust_ratio && forecast_trust_ratio > 0.0;
  if (sticky_off || pause_until >= 0.0) return;
  if (ratio > model_error_ratio_max || trace_p > trace_max) {
    reset_requested = true;  // re-learn from what comes now (Theta kept)
    degrade(t_s, kModelUnhealthy, false, ratio);
  } else if (nc_share > contraction_share_max) {
    degrade(t_s, kIterationDiverging, false, nc_share);
  }
}

void rfpt_sup::degrade(double t_s, int fault, bool sticky, double value) {
  if (sticky) {
    sticky_off = true;
  } else {
    pause_until = t_s + degrade_hold_s;
  }
  forecast_off = multi_step ? true : forecast_off;
  if (grade == kGradeOk) grade = kGradeDegraded;
  add_event(1, fault, t_s, value);
}

void rfpt_sup::stop(double t_s, int fault, double value) {
  grade = kGradeStopped;
  forecast_off = true;
  add_event(2, fault, t_s, value);
}

namespace {

/// NativeRfptController._supervise: the counts, then block() on this sample; the answer.
void hook(void* user, const rfpt_ctrl_block* b, rfpt_ctrl_block_answer* a) {
  rfpt_sup* s = static_cast<rfpt_sup*>(user);
  s->sat += b->saturated;
  s->sat_sign += b->saturated_sign;
  s->not_contracting += b->not_contracting;
  s->trace_p = b->trace_p;
  s->reset_requested = false;
  const bool stopped = s->block(b->t_s, b->samples, b->e_rad, b->q_rad, b->qd_rad_s, b->model_error, b->model_y);
  a->t_end_s = s->t_end;
  a->forecast_off = s->forecast_off ? 1 : 0;
  a->safe_stop = stopped ? 1 : 0;
  a->reset_covariance = s->reset_requested ? 1 : 0;
  a->grade = s->grade;
}

}  // namespace

extern "C" {

static_assert(sizeof(rfpt_sup) <= RFPT_SUP_STORAGE_BYTES, "RFPT_SUP_STORAGE_BYTES holds an rfpt_sup");

size_t rfpt_sup_sizeof(void) { return sizeof(rfpt_sup); }
int rfpt_sup_fits(const rfpt_ctrl_params* p) {
  double bs = 0.0;
  int lengths[3];
  return window_lengths(*p, &bs, lengths) ? 1 : 0;
}
size_t rfpt_sup_alignof(void) { return alignof(rfpt_sup); }

rfpt_sup* rfpt_sup_init(void* storage, size_t size, const rfpt_ctrl_params* p) {
  if (storage == nullptr || size < sizeof(rfpt_sup) || reinterpret_cast<uintptr_t>(storage) % alignof(rfpt_sup) != 0) {
    return nullptr;
  }
  rfpt_sup* s = new (storage) rfpt_sup();
  if (s->configure(*p) != 0) return nullptr;
  s->reset();
  return s;
}

int rfpt_sup_configure(rfpt_sup* s, const rfpt_ctrl_params* p) { return s->configure(*p); }
void rfpt_sup_reset(rfpt_sup* s) { s->reset(); }
int rfpt_sup_attach(rfpt_sup* s, rfpt_ctrl* c) {
  return rfpt_ctrl_set_supervision(c, s->pwm_limit - kAtLimitMarginPwm, hook, s);
}
int rfpt_sup_grade(const rfpt_sup* s) { return s->grade; }
int rfpt_sup_event_count(const rfpt_sup* s) { return s->n_events; }
int rfpt_sup_get_event(const rfpt_sup* s, int i, rfpt_sup_event* out) {
  if (i < 0 || i >= s->n_events) return -1;
  *out = s->events[i];
  return 0;
}

}  // extern "C"
