// The controller on the board (rfpt_fw/board_controller.hpp) and the firmware's on-board mode
// (Firmware::start_onboard): configuration validated by the controller's parameter spec, the tick's
// sample in joint units, the command as the H-bridge takes it, the watchdog and the cuts to 0.
#include <cmath>
#include <cstring>

#include "rfpt_fw/board_controller.hpp"
#include "test_util.hpp"

using rfpt_fw::BoardController;
using rfpt_fw::FrameType;
using rfpt_fw::McuState;
using rfpt_test::Bytes;

namespace {

constexpr double kCpr = 8384.0;
constexpr double kTwoPi = 6.283185307179586;

int row_of(const char* name) {
  int n = 0;
  const rfpt_param_spec* rows = rfpt_ctrl_param_specs(&n);
  for (int i = 0; i < n; ++i) {
    if (std::strcmp(rows[i].name, name) == 0) return i;
  }
  return -1;
}

/// The vectors' schedule: deformation and virtual iterations early.
rfpt_ctrl_params quick_params() {
  rfpt_ctrl_params p = RFPT_CTRL_PARAMS_DEFAULT;
  p.deformation_start_step = 50;
  p.multistep_start_step = 100;
  return p;
}

/// A rough motor for closed-loop ticks: acceleration proportional to the PWM, encoder counts.
struct ToyMotor {
  double q_rad = 0.0, w_rad_s = 0.0;
  std::int32_t counts() const { return static_cast<std::int32_t>(std::floor(q_rad * kCpr / kTwoPi)); }
  void advance(std::int16_t pwm) {
    // dw/dt = 0.2 pwm - 5 w, 1 ms Euler (top speed 10 rad/s: within the controller's plausibility guard)
    w_rad_s += 1e-3 * (0.2 * pwm - 5.0 * w_rad_s);
    q_rad += 1e-3 * w_rad_s;
  }
};

}  // namespace

TEST_CASE("BoardController.ConfigureValidatesByTheControllersSpec") {
  static BoardController bc;
  rfpt_ctrl_params p = RFPT_CTRL_PARAMS_DEFAULT;
  rfpt_param_error err{};
  p.lambda_per_s = 0.0;  // (0, 200]
  CHECK_EQ(bc.configure(p, kCpr, 0.0, &err), RFPT_PARAM_OUT_OF_RANGE);
  CHECK_EQ(err.index, row_of("lambda_per_s"));
  CHECK_FALSE(bc.configured());
  p = RFPT_CTRL_PARAMS_DEFAULT;
  p.error_stop_rad = 0.5 * p.error_degrade_rad;  // a cross check
  CHECK_EQ(bc.configure(p, kCpr, 0.0, &err), RFPT_PARAM_CROSS_CHECK);
  CHECK_FALSE(bc.configured());
  CHECK_EQ(bc.configure(RFPT_CTRL_PARAMS_DEFAULT, 0.0, 0.0, &err), -1);  // no encoder scale
  p = RFPT_CTRL_PARAMS_DEFAULT;
  p.lambda_per_s = 12.0;
  REQUIRE_EQ(bc.configure(p, kCpr, 0.0, &err), 0);
  CHECK(bc.configured());
  // a refused configuration or retune keeps the one in force
  rfpt_ctrl_params bad = p;
  bad.virtual_step_gain = 2.0;
  CHECK_EQ(bc.configure(bad, kCpr, 0.0, &err), RFPT_PARAM_OUT_OF_RANGE);
  CHECK_EQ(bc.retune(bad, &err), RFPT_PARAM_OUT_OF_RANGE);
  CHECK_EQ(err.index, row_of("virtual_step_gain"));
  bad = p;
  bad.hammerstein_na = 2;  // read-only
  CHECK_EQ(bc.retune(bad, &err), RFPT_PARAM_READ_ONLY_CHANGED);
  CHECK_EQ(rfpt_ctrl_get_params(bc.controller())->lambda_per_s, 12.0);
  rfpt_ctrl_params good = p;
  good.lambda_per_s = 18.0;
  CHECK_EQ(bc.retune(good, &err), 0);
  CHECK_EQ(rfpt_ctrl_get_params(bc.controller())->lambda_per_s, 18.0);
}

TEST_CASE("BoardController.StepsTheCoreInJointUnits") {
  static BoardController bc;
  alignas(16) static unsigned char mem[BoardController::kStorageBytes];
  const rfpt_ctrl_params p = quick_params();
  rfpt_param_error err{};
  const double q0 = 4.0 * 3.141592653589793;
  REQUIRE_EQ(bc.configure(p, kCpr, q0, &err), 0);
  rfpt_ctrl* ref = rfpt_ctrl_init(mem, sizeof mem, &p, &err);
  REQUIRE(ref != nullptr);
  ToyMotor m;
  m.q_rad = 0.0;
  std::uint32_t t_us = 0xFFFFFFFFu - 150000u;  // the micros() clock wraps during the run
  std::int16_t applied = 0;
  double t_s = 0.0;
  int saturated = 0, commanded = 0;
  for (int k = 0; k < 400; ++k) {
    const std::int32_t n = m.counts();
    const std::int32_t v_mcps = static_cast<std::int32_t>(std::lround(m.w_rad_s * kCpr / kTwoPi * 1000.0));
    const bool has_v = (k % 7) != 3;  // some samples without a velocity
    const std::int16_t pwm = bc.step(t_us, n, applied, has_v, v_mcps, 255);
    const double want = rfpt_ctrl_step(ref, t_s, q0 + static_cast<double>(n) * (kTwoPi / kCpr),
                                       static_cast<double>(applied),
                                       has_v ? static_cast<double>(v_mcps) * 1e-3 * (kTwoPi / kCpr) : NAN);
    REQUIRE_EQ(bc.command_pwm(), want);  // the same bits
    const double r = std::fmax(-255.0, std::fmin(255.0, want >= 0 ? std::floor(want + 0.5) : -std::floor(-want + 0.5)));
    REQUIRE_EQ(pwm, static_cast<std::int16_t>(r));
    saturated += std::abs(pwm) == 255;
    commanded += pwm != 0;
    m.advance(pwm);
    applied = pwm;
    t_us += 1000u;
    t_s += 1e-3;
  }
  CHECK_GT(commanded, 300);
  CHECK_EQ(rfpt_ctrl_get_view(bc.controller())->status, RFPT_CTRL_STATUS_OK);
  CHECK_GE(rfpt_ctrl_get_view(bc.controller())->iterations, 2.0);  // the virtual iterations ran
  (void)saturated;
}

namespace {

BoardController& shared_controller() {
  static BoardController c;
  return c;
}

class OnBoardTest {
 protected:
  OnBoardTest() {
    fw.begin();
    hal.connected = true;
    hal.edge_timing = false;
    rfpt_param_error err{};
    // count 0 at q^N(0) = A_t (eq 34: the trajectory starts at its amplitude, as the bench's
    // initial_position_rad)
    REQUIRE_EQ(ctrl.configure(quick_params(), kCpr, RFPT_CTRL_PARAMS_DEFAULT.trajectory_amplitude_rad, &err), 0);
    fw.attach_controller(&ctrl);
    send(hello());
    tick();
  }
  void send(const Bytes& b) { fw.on_rx(b.data(), b.size()); }
  Bytes frame(FrameType t, const std::uint8_t* p = nullptr, std::size_t n = 0) {
    return rfpt_test::wire(t, session, seq++, p, n);
  }
  Bytes hello() {
    std::uint8_t p[rfpt_fw::kHelloPayloadSize];
    rfpt_fw::pack_hello({7}, p);
    return frame(FrameType::kHello, p, sizeof p);
  }
  Bytes cmd(int pwm) {
    std::uint8_t p[rfpt_fw::kCmdPayloadSize];
    rfpt_fw::pack_cmd({static_cast<std::int16_t>(pwm), 0}, p);
    return frame(FrameType::kCmd, p, sizeof p);
  }
  Bytes ping() {
    const std::uint8_t d[2] = {1, 2};
    return frame(FrameType::kPing, d, sizeof d);
  }
  void tick() {
    hal.now_us += 1000;
    hal.encoder = motor.counts();
    fw.tick();
    motor.advance(hal.pwm_out);
    hal.tx.clear();
  }

  rfpt_fw::HostHal hal;
  rfpt_fw::Firmware fw{hal};
  BoardController& ctrl = shared_controller();  // static: its storage is large on the host
  ToyMotor motor;
  std::uint16_t session = 0x4444;
  std::uint16_t seq = 0;
};

}  // namespace

TEST_CASE_FIXTURE(OnBoardTest, "OnBoard.TheTickDrivesTheControllersCommand") {
  REQUIRE(fw.start_onboard());
  send(frame(FrameType::kArm));
  REQUIRE_EQ(fw.state(), McuState::kArmed);
  int driven = 0;
  for (int k = 0; k < 300; ++k) {
    if (k % 50 == 0) send(ping());  // the host's frames feed the watchdog
    if (k == 120) send(cmd(-200));  // a CMD does not drive the output in on-board mode
    tick();
    const rfpt_ctrl_view* v = ctrl.view();
    REQUIRE_EQ(v->k, static_cast<double>(k + 1));  // stepped once per tick, from step 0 at the ARM
    const double u = v->command_pwm;
    const double r = std::fmax(-255.0, std::fmin(255.0, u >= 0 ? std::floor(u + 0.5) : -std::floor(-u + 0.5)));
    REQUIRE_EQ(hal.pwm_out, static_cast<std::int16_t>(r));
    driven += hal.pwm_out != 0;
  }
  CHECK_EQ(fw.state(), McuState::kArmed);
  CHECK_GT(driven, 250);
  CHECK_EQ(fw.stats().cmds_ignored, 1u);
  // the tracking error of a loop the board closes: the toy motor follows q^N (measured: e = 2.2 mrad
  // after 300 ticks, against 10.9 rad with the wrong q0)
  CHECK_LT(std::fabs(ctrl.view()->e_rad), 0.05);
}

TEST_CASE_FIXTURE(OnBoardTest, "OnBoard.WatchdogDisarmAndHelloCutTheOutput") {
  REQUIRE(fw.start_onboard());
  send(frame(FrameType::kArm));
  for (int k = 0; k < 60; ++k) tick();
  REQUIRE_NE(hal.pwm_out, 0);
  for (int k = 0; k < 60 && fw.state() == McuState::kArmed; ++k) tick();  // no frame for 100 ms
  CHECK_EQ(fw.state(), McuState::kFault);
  CHECK_EQ(fw.faults() & rfpt_fw::fault::kWatchdog, rfpt_fw::fault::kWatchdog);
  CHECK_EQ(hal.pwm_out, 0);
  const double k_at_fault = ctrl.view()->k;
  for (int k = 0; k < 10; ++k) tick();
  CHECK_EQ(ctrl.view()->k, k_at_fault);  // not stepped outside ARMED
  CHECK_EQ(hal.pwm_out, 0);
  // ARM again: step 0 at the next tick
  send(frame(FrameType::kArm));
  tick();
  CHECK_EQ(ctrl.view()->k, 1.0);
  send(frame(FrameType::kDisarm));
  CHECK_EQ(hal.pwm_out, 0);
  tick();
  CHECK_EQ(hal.pwm_out, 0);
  // a HELLO ends the mode: CMDs drive the output again
  CHECK(fw.onboard());
  send(hello());
  CHECK_FALSE(fw.onboard());
  send(frame(FrameType::kArm));
  send(cmd(42));
  CHECK_EQ(hal.pwm_out, 42);
}

TEST_CASE("OnBoard.NeedsAConfiguredController") {
  rfpt_fw::HostHal hal;
  rfpt_fw::Firmware fw(hal);
  fw.begin();
  CHECK_FALSE(fw.start_onboard());
  static BoardController unconfigured;
  fw.attach_controller(&unconfigured);
  CHECK_FALSE(fw.start_onboard());
  CHECK_FALSE(fw.onboard());
}

TEST_CASE_FIXTURE(OnBoardTest, "OnBoard.TheSupervisorLatchesAStallAtPwm0") {
  // the shaft held (the encoder does not move) while the controller drives it: after stall_time_s
  // (0.5 s) of PWM at its limit without motion the board's supervisor latches STALL, PWM 0
  REQUIRE(fw.start_onboard());
  send(frame(FrameType::kArm));
  int at_limit = 0, k = 0;
  for (; k < 3000 && rfpt_sup_grade(ctrl.supervisor()) != 2; ++k) {
    if (k % 50 == 0) send(ping());
    hal.now_us += 1000;
    hal.encoder = 0;  // held
    fw.tick();
    hal.tx.clear();
    at_limit += std::abs(hal.pwm_out) == 255;
  }
  REQUIRE_EQ(rfpt_sup_grade(ctrl.supervisor()), 2);
  rfpt_sup_event ev{};
  REQUIRE_EQ(rfpt_sup_get_event(ctrl.supervisor(), rfpt_sup_event_count(ctrl.supervisor()) - 1, &ev), 0);
  CHECK_EQ(ev.kind, 2);
  CHECK_EQ(ev.fault, 16);  // STALL (rfpt_common/faults.py)
  CHECK_GT(at_limit, 400);
  CHECK_EQ(ctrl.view()->status, RFPT_CTRL_STATUS_SAFE_STOP);
  CHECK_EQ(hal.pwm_out, 0);
  for (int i = 0; i < 100; ++i) {
    if (i % 50 == 0) send(ping());
    tick();
    CHECK_EQ(hal.pwm_out, 0);  // latched
  }
  CHECK_EQ(fw.state(), McuState::kArmed);
  // ARM again (after a DISARM) starts controller and supervisor afresh
  send(frame(FrameType::kDisarm));
  send(frame(FrameType::kArm));
  tick();
  CHECK_EQ(rfpt_sup_grade(ctrl.supervisor()), 0);
  CHECK_EQ(ctrl.view()->status, RFPT_CTRL_STATUS_OK);
}

TEST_CASE("BoardController.RefusesASupervisorWindowItCannotHold") {
  static BoardController bc;
  rfpt_param_error err{};
  rfpt_ctrl_params p = RFPT_CTRL_PARAMS_DEFAULT;
  p.saturation_stop_window_s = 600.0;  // the spec's longest: 60 000 blocks
  const int got = bc.configure(p, kCpr, 0.0, &err);
  if (RFPT_SUP_MAX_STOP_BLOCKS < 60000) {
    CHECK_EQ(got, BoardController::kWindowTooLong);
    CHECK_FALSE(bc.configured());
  } else {
    CHECK_EQ(got, 0);  // the host build holds the spec's windows
    CHECK(bc.configured());
  }
}
