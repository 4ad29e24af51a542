// The controller core (firmware/rfpt_ctrl_core) over the shared open-loop input vectors
// (test/vectors/native_vectors.json + .f64, rfpt_tools/native_vectors.py): every case stepped with
// its events (retunes, enable windows, resets), each step's command, rfpt_ctrl_view and
// internal_values() recorded. Built for the host (firmware/CMakeLists.txt, the objects of
// librfpt_native.so) and for QEMU's Cortex-M7 (firmware/qemu, the compile flags of the firmware image).
//
//   ctrl_vectors MANIFEST F64 --write OUT        the records, little-endian float64, one after another
//   ctrl_vectors MANIFEST F64 --compare REF      step again and compare with REF (another build's
//                                                --write): every value within 1e-9 relative
//                                                (|a - b| <= 1e-9 max(|a|, |b|), NaN agrees with NaN)
//   ... --icount-shift S                         (Cortex-M7 under qemu-system-arm -icount shift=S) also
//                                                time each rfpt_ctrl_step on SysTick and print the
//                                                instruction counts (scripts/test-firmware-qemu.sh)
// Ends on `ctrl_vectors: OK` (exit 0) or the first differences (exit 1); 2: bad input.
//
// Instruction count: under -icount shift=S QEMU advances its virtual clock by 2^S ns per executed
// instruction, and the mps2-an500's SysTick counts its 25 MHz system clock on that virtual clock, so
// one instruction is 2^S / 40 SysTick ticks (S = 6: 1.6). QEMU has no DWT cycle counter.
#include <cinttypes>
#include <cstddef>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "host_hal.hpp"
#include "rfpt_ctrl/rfpt_ctrl.h"
#include "rfpt_fw/board_controller.hpp"
#include "rfpt_fw/firmware.hpp"

namespace {

using Json = nlohmann::json;
constexpr double kRtol = 1e-9;

/// a and b agree to kRtol relative to `scale` (at least max(|a|, |b|)); NaN agrees with NaN.
bool close(double a, double b, double scale) {
  if (a == b || (std::isnan(a) && std::isnan(b))) return true;
  return std::fabs(a - b) <= kRtol * std::fmax(scale, std::fmax(std::fabs(a), std::fabs(b)));
}

// ---- SysTick as the instruction counter under QEMU -icount ------------------------------------
#if defined(__arm__)
volatile std::uint32_t* const kSystCsr = reinterpret_cast<volatile std::uint32_t*>(0xE000E010u);
volatile std::uint32_t* const kSystRvr = reinterpret_cast<volatile std::uint32_t*>(0xE000E014u);
volatile std::uint32_t* const kSystCvr = reinterpret_cast<volatile std::uint32_t*>(0xE000E018u);
void ticks_start() {
  *kSystRvr = 0x00FFFFFFu;
  *kSystCvr = 0u;
  *kSystCsr = 5u;  // enable, processor clock, no interrupt
}
inline std::uint32_t ticks_now() { return *kSystCvr; }
// SysTick counts down, 24 bits
inline std::uint32_t ticks_since(std::uint32_t t0) { return (t0 - ticks_now()) & 0x00FFFFFFu; }
/// SysTick ticks of a loop of 2 n instructions (subs, bne), the measurement's own cost included.
std::uint32_t ticks_of_loop(std::uint32_t n) {
  const std::uint32_t t0 = ticks_now();
  __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b\n" : "+r"(n) : : "cc");
  return ticks_since(t0);
}
#else
std::uint32_t ticks_of_loop(std::uint32_t) { return 0; }
void ticks_start() {}
inline std::uint32_t ticks_now() { return 0; }
inline std::uint32_t ticks_since(std::uint32_t) { return 0; }
#endif

/// The parameters of a case: the spec's defaults, then each name the manifest gives.
bool params_of(const Json& cfg, rfpt_ctrl_params* p, std::string* why) {
  rfpt_ctrl_params_default(p);
  int n = 0;
  const rfpt_param_spec* rows = rfpt_ctrl_param_specs(&n);
  for (auto it = cfg.begin(); it != cfg.end(); ++it) {
    int i = 0;
    while (i < n && it.key() != rows[i].name) ++i;
    if (i == n) {
      *why = "unknown parameter " + it.key();
      return false;
    }
    unsigned char* field = reinterpret_cast<unsigned char*>(p) + rows[i].offset;
    if (rows[i].kind == RFPT_PARAM_FLOAT) {
      const double v = it.value().get<double>();
      std::memcpy(field, &v, sizeof v);
      continue;
    }
    std::int64_t v = 0;
    if (rows[i].kind == RFPT_PARAM_CHOICE) {
      const std::string s = it.value().get<std::string>();
      v = -1;
      for (int c = 0; c < rows[i].n_choices; ++c) {
        if (s == rows[i].choice_names[c]) v = c;
      }
    } else if (rows[i].kind == RFPT_PARAM_BOOL) {
      v = it.value().get<bool>() ? 1 : 0;
    } else {
      v = it.value().get<std::int64_t>();
    }
    std::memcpy(field, &v, sizeof v);
  }
  return true;
}

/// Where the output goes (--write) or what it is compared with (--compare).
/// Position of q_n in a record (the command, then the view's fields).
constexpr std::size_t kQnIndex = 1 + offsetof(rfpt_ctrl_view, q_n) / sizeof(double);

struct Sink {
  std::FILE* out = nullptr;
  std::FILE* ref = nullptr;
  std::vector<double> ref_buf;
  long long values = 0, differing = 0, bit_differing = 0;
  double worst = 0.0;
  std::string worst_at, first_bad;

  void record(const double* v, std::size_t n, const char* name_of_case, long k,
              const rfpt_ctrl* c) {
    values += static_cast<long long>(n);
    if (out != nullptr) {
      std::fwrite(v, sizeof(double), n, out);
      return;
    }
    ref_buf.resize(n);
    if (std::fread(ref_buf.data(), sizeof(double), n, ref) != n) {
      if (first_bad.empty()) first_bad = std::string(name_of_case) + ": the reference ends early";
      ++differing;
      return;
    }
    // e = q^N - q is the difference of two numbers of the size of q^N: its scale is theirs (the
    // board's libm rounds cos() of the trajectory differently from glibc's at some steps: 1.8e-15 rad
    // of q^N at step 1570, 1.2e-9 of the e of 1.5 microradians there)
    const double q_n_scale = std::fabs(ref_buf.size() > kQnIndex ? ref_buf[kQnIndex] : 0.0);
    for (std::size_t i = 0; i < n; ++i) {
      const double a = ref_buf[i], b = v[i];
      const bool is_error = std::strcmp(label(i, c), "e_rad") == 0;
      const double scale = is_error ? q_n_scale : 0.0;
      if (std::memcmp(&a, &b, sizeof a) != 0 && !(std::isnan(a) && std::isnan(b))) ++bit_differing;
      const double rel = a == b ? 0.0 : std::fabs(a - b) / std::fmax(scale, std::fmax(std::fabs(a), std::fabs(b)));
      if (!close(a, b, scale)) {
        ++differing;
        if (differing <= 20) {
          char buf[200];
          std::snprintf(buf, sizeof buf, "%s step %ld value %lu (%s): reference %.17g, this build %.17g",
                        name_of_case, k, static_cast<unsigned long>(i), label(i, c), a, b);
          first_bad += std::string("\n  ") + buf;
        }
      } else if (rel > worst) {
        worst = rel;
        worst_at = std::string(name_of_case) + " step " + std::to_string(k) + " " + label(i, c);
      }
    }
  }
  static const char* label(std::size_t i, const rfpt_ctrl* c) {
    if (i == 0) return "command";
    const int nv = rfpt_ctrl_view_count();
    if (static_cast<int>(i) <= nv) return rfpt_ctrl_view_name(static_cast<int>(i) - 1);
    return rfpt_ctrl_internal_label(c, static_cast<int>(i) - 1 - nv);
  }
};

/// Per-step SysTick ticks of the s = 3 cases with adaptation active (all virtual iterations made
/// and the RLS updating), and of every case.
struct Timing {
  std::uint32_t worst_s3_adapting = 0, worst_any = 0;
  long long s3_adapting_steps = 0;
  double sum_s3_adapting = 0.0;
  std::string worst_any_case;
};

/// n doubles from `f` at double offset `at` (the columns of one case: the whole file does not fit
/// the board's RAM).
bool read_column(std::FILE* f, long at, long n, std::vector<double>* out) {
  out->resize(static_cast<std::size_t>(n));
  return std::fseek(f, at * static_cast<long>(sizeof(double)), SEEK_SET) == 0 &&
         std::fread(out->data(), sizeof(double), static_cast<std::size_t>(n), f) == static_cast<std::size_t>(n);
}

alignas(16) unsigned char g_storage[1 << 16];
std::vector<double> g_record;

/// Step one case; false on bad input.
bool run_case(const Json& cs, std::FILE* data, Sink* sink, Timing* tm) {
  const std::string name = cs.at("name").get<std::string>();
  rfpt_ctrl_params p;
  std::string why;
  if (!params_of(cs.at("controller"), &p, &why)) {
    std::fprintf(stderr, "ctrl_vectors: %s: %s\n", name.c_str(), why.c_str());
    return false;
  }
  rfpt_param_error err;
  rfpt_ctrl* c = rfpt_ctrl_init(g_storage, sizeof g_storage, &p, &err);
  if (c == nullptr) {
    std::fprintf(stderr, "ctrl_vectors: %s: refused (%s, row %d)\n", name.c_str(),
                 rfpt_param_reason_text(err.reason), err.index);
    return false;
  }
  const long steps = cs.at("steps").get<long>();
  const Json& col = cs.at("columns");
  static std::vector<double> t, q, u, v;
  if (!read_column(data, col.at("t_s").get<long>(), steps, &t) ||
      !read_column(data, col.at("q_rad").get<long>(), steps, &q) ||
      !read_column(data, col.at("applied_pwm").get<long>(), steps, &u) ||
      !read_column(data, col.at("velocity_rad_s").get<long>(), steps, &v)) {
    std::fprintf(stderr, "ctrl_vectors: %s: the columns are not in the data file\n", name.c_str());
    return false;
  }
  const Json& events = cs.at("events");
  std::size_t next_event = 0;
  const int nv = rfpt_ctrl_view_count();
  for (long k = 0; k < steps; ++k) {
    while (next_event < events.size() && events[next_event].at(0).get<long>() == k) {
      const Json& ev = events[next_event++];
      const std::string kind = ev.at(1).get<std::string>();
      if (kind == "set") {
        rfpt_ctrl_params p2;
        Json merged = cs.at("controller");
        merged.update(ev.at(2));
        if (!params_of(merged, &p2, &why) ||
            rfpt_ctrl_set_params(c, &p2, &err) != 0) {
          std::fprintf(stderr, "ctrl_vectors: %s step %ld: retune refused\n", name.c_str(), k);
          return false;
        }
      } else if (kind == "enable") {
        rfpt_ctrl_set_enabled(c, ev.at(2).get<bool>() ? 1 : 0);
      } else {
        rfpt_ctrl_reset(c, 0, 0.0);
      }
    }
    const std::uint32_t t0 = ticks_now();
    const double cmd = rfpt_ctrl_step(c, t[k], q[k], u[k], v[k]);
    const std::uint32_t dt = ticks_since(t0);
    const rfpt_ctrl_view* view = rfpt_ctrl_get_view(c);
    if (dt > tm->worst_any) {
      tm->worst_any = dt;
      tm->worst_any_case = name + " step " + std::to_string(k);
    }
    if (p.steps == 3 && view->iterations == 3.0 && view->rls_updates > 0.0) {
      tm->worst_s3_adapting = dt > tm->worst_s3_adapting ? dt : tm->worst_s3_adapting;
      tm->sum_s3_adapting += dt;
      ++tm->s3_adapting_steps;
    }
    const int ni = rfpt_ctrl_internal_count(c);
    g_record.assign(static_cast<std::size_t>(1 + nv + ni), 0.0);
    g_record[0] = cmd;
    std::memcpy(&g_record[1], view, sizeof(double) * static_cast<std::size_t>(nv));
    rfpt_ctrl_internal_values(c, &g_record[static_cast<std::size_t>(1 + nv)], ni);
    sink->record(g_record.data(), g_record.size(), name.c_str(), k, c);
  }
  return true;
}

void print_timing(const Timing& tm, int shift) {
  // instructions = ticks * 40 / 2^S (25 MHz SysTick, 2^S ns per instruction)
  const double per_tick = 40.0 / static_cast<double>(1 << shift);
  // the check of that: a loop of known length, and the measurement around nothing
  const std::uint32_t empty = ticks_of_loop(1), loop = ticks_of_loop(100000);
  std::printf("ctrl_vectors: SysTick under -icount shift=%d: %.4f ticks per instruction expected;"
              " a 200000-instruction loop measured %.1f instructions (%.1f of them the measurement's own)\n",
              shift, 1.0 / per_tick, loop * per_tick, empty * per_tick);
  std::printf("ctrl_vectors: rfpt_ctrl_step on the Cortex-M7, QEMU -icount shift=%d (instructions):\n", shift);
  std::printf("  s = 3, adaptation active (3 iterations, RLS updating): %lld steps, mean %.0f, worst %.0f\n",
              tm.s3_adapting_steps,
              tm.s3_adapting_steps > 0 ? tm.sum_s3_adapting / static_cast<double>(tm.s3_adapting_steps) * per_tick : 0.0,
              tm.worst_s3_adapting * per_tick);
  std::printf("  every case: worst %.0f (%s)\n", tm.worst_any * per_tick, tm.worst_any_case.c_str());
}

/// Firmware::tick in on-board mode, the board's whole tick (sample, watchdog, trips, the controller
/// step, TLM packed, COBS, CRC, written): s = 3 from step 200, a motor model closing the loop
/// (dw/dt = 0.2 PWM - 5 w, counts of 8384 per turn), a PING every 50 ms feeding the watchdog.
void time_onboard_ticks(int shift, int ticks) {
  static rfpt_fw::HostHal hal(1u << 20);
  static rfpt_fw::Firmware fw(hal);
  static rfpt_fw::BoardController bc;
  rfpt_ctrl_params p = RFPT_CTRL_PARAMS_DEFAULT;
  p.deformation_start_step = 100;
  p.multistep_start_step = 200;
  rfpt_param_error err;
  if (bc.configure(p, 8384.0, p.trajectory_amplitude_rad, &err) != 0) return;
  fw.begin();
  fw.attach_controller(&bc);
  hal.connected = true;
  hal.edge_timing = false;
  std::uint16_t seq = 0;
  auto send = [&](rfpt_fw::FrameType t, const std::uint8_t* pl, std::size_t n) {
    std::uint8_t w[rfpt_fw::kMaxWireSize];
    const std::size_t len = rfpt_fw::build_wire(t, 0x5555, seq++, pl, n, w, sizeof w);
    fw.on_rx(w, len);
  };
  std::uint8_t hello[rfpt_fw::kHelloPayloadSize];
  rfpt_fw::pack_hello({1}, hello);
  send(rfpt_fw::FrameType::kHello, hello, sizeof hello);
  fw.start_onboard();
  send(rfpt_fw::FrameType::kArm, nullptr, 0);
  double q = p.trajectory_amplitude_rad, w = 0.0, sum = 0.0;
  std::uint32_t worst = 0;
  long long timed = 0;
  for (int k = 0; k < ticks && fw.state() == rfpt_fw::McuState::kArmed; ++k) {
    if (k % 50 == 0) send(rfpt_fw::FrameType::kPing, nullptr, 0);
    hal.now_us += 1000u;
    hal.encoder = static_cast<std::int32_t>(std::floor((q - p.trajectory_amplitude_rad) * 8384.0 / 6.283185307179586));
    const std::uint32_t t0 = ticks_now();
    fw.tick();
    const std::uint32_t dt = ticks_since(t0);
    hal.tx.clear();
    const rfpt_ctrl_view* v = bc.view();
    if (v->iterations == 3.0 && v->rls_updates > 0.0) {
      worst = dt > worst ? dt : worst;
      sum += dt;
      ++timed;
    }
    // the motor over the next interval (1 ms Euler)
    w += 1e-3 * (0.2 * hal.pwm_out - 5.0 * w);
    q += 1e-3 * w;
  }
  const double per_tick = 40.0 / static_cast<double>(1 << shift);
  std::printf("  Firmware::tick in on-board mode (s = 3, 3 iterations, RLS updating, a motor model closing the loop):"
              " %lld ticks, mean %.0f, worst %.0f; final |e| %.2g rad, state %d\n",
              timed, timed > 0 ? sum / static_cast<double>(timed) * per_tick : 0.0, worst * per_tick,
              std::fabs(bc.view()->e_rad), static_cast<int>(fw.state()));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: ctrl_vectors MANIFEST F64 --write OUT | --compare REF [--icount-shift S]\n");
    return 2;
  }
  int shift = -1;
  if (argc >= 7 && std::strcmp(argv[5], "--icount-shift") == 0) shift = std::atoi(argv[6]);
  std::ifstream mf(argv[1]);
  std::FILE* data = std::fopen(argv[2], "rb");
  if (!mf || data == nullptr) {
    std::fprintf(stderr, "ctrl_vectors: cannot read %s or %s\n", argv[1], argv[2]);
    return 2;
  }
  const Json manifest = Json::parse(mf);
  Sink sink;
  static char io_buf[1 << 16];
  const bool write = std::strcmp(argv[3], "--write") == 0;
  std::FILE* f = std::fopen(argv[4], write ? "wb" : "rb");
  if (f == nullptr) {
    std::fprintf(stderr, "ctrl_vectors: cannot open %s\n", argv[4]);
    return 2;
  }
  std::setvbuf(f, io_buf, _IOFBF, sizeof io_buf);
  (write ? sink.out : sink.ref) = f;
  Timing tm;
  ticks_start();
  std::printf("ctrl_vectors: controller storage %lu bytes (align %lu)\n", static_cast<unsigned long>(rfpt_ctrl_sizeof()),
              static_cast<unsigned long>(rfpt_ctrl_alignof()));
  for (const Json& cs : manifest.at("controller")) {
    if (!run_case(cs, data, &sink, &tm)) return 2;
  }
  std::fclose(f);
  std::fclose(data);
  if (shift >= 0) {
    print_timing(tm, shift);
    time_onboard_ticks(shift, 20000);
  }
  if (!write) {
    std::printf("ctrl_vectors: %lld values compared, %lld not bit-identical, worst relative difference %.3g (%s)\n",
                sink.values, sink.bit_differing, sink.worst, sink.worst_at.empty() ? "-" : sink.worst_at.c_str());
    if (sink.differing > 0) {
      std::printf("ctrl_vectors: %lld values beyond 1e-9 relative; first: %s\n", sink.differing, sink.first_bad.c_str());
      return 1;
    }
  }
  std::printf("ctrl_vectors: OK\n");
  return 0;
}
