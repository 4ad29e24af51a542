#!/usr/bin/env bash
# The firmware tests on an emulated Cortex-M7: the firmware core (codec, state machine, watchdog), the
# host's test files (firmware/tests: the shared frame vectors, COBS/CRC, the sessions of the state
# machine), the fuzz corpus and the controller core over the shared open-loop input vectors
# (tests/ctrl_vectors.cpp: agrees with the host core to 1e-9; each step's instruction count), built for QEMU's mps2-an500 (firmware/qemu) and run under
# qemu-system-arm with semihosting (output, the vectors file and the exit status go through QEMU).
# Compared with the host build: the same test cases and assertions pass, and the fuzz run's counters
# are the same byte for byte. Ends on one line `test-firmware-qemu: N passed, N failed`; exit 0 only
# when all pass.
#
#   scripts/test-firmware-qemu.sh                  build (build/firmware-qemu), run, compare
#   scripts/test-firmware-qemu.sh --build          build only
#   scripts/test-firmware-qemu.sh --run ELF [ARG]  run one image (argv[0] is its name), exit with its status
#
# The toolchain (gcc-arm-none-eabi, ...), qemu-system-arm, doctest-dev and nlohmann-json3-dev are
# installed with scripts/apt-install.sh when missing; where that is impossible (not root, no apt-get)
# it prints one line saying what is missing and exits 77 (scripts/test.sh reports it as skipped).
# RFPT_QEMU_TIMEOUT_S (default 600) bounds each QEMU run.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
prog=test-firmware-qemu
out="$here/build/firmware-qemu"
host="$here/build/firmware-host"
timeout_s="${RFPT_QEMU_TIMEOUT_S:-600}"
fuzz_frames=10000

qemu_run() {  # ELF ARG...: run the image, its output on stdout, its exit status as ours
  # (QEMU_ICOUNT=S: -icount shift=S, 2^S ns of virtual time per instruction)
  local elf="$1" args="arg=$(basename "${1%.elf}")" icount=()
  [ -z "${QEMU_ICOUNT:-}" ] || icount=(-icount "shift=$QEMU_ICOUNT")
  shift
  local a
  for a in "$@"; do
    case "$a" in *[,\ ]*) echo "$prog: error: argument '$a' has a space or comma" >&2; return 2 ;; esac
    args+=",arg=$a"
  done
  timeout --kill-after=5 "$timeout_s" qemu-system-arm -M mps2-an500 -nographic -monitor none \
    -serial none "${icount[@]}" -semihosting-config "enable=on,target=native,$args" -kernel "$elf"
}

need_tools() {
  if ! "$here/scripts/apt-install.sh" "$prog" host-tests arm qemu ||
     ! command -v qemu-system-arm >/dev/null 2>&1 || ! command -v arm-none-eabi-g++ >/dev/null 2>&1; then
    echo "$prog: skipped: needs qemu-system-arm, arm-none-eabi-gcc with newlib, doctest-dev and" \
         "nlohmann-json3-dev (scripts/apt-install.sh $prog host-tests arm qemu, as root)" >&2
    exit 77
  fi
}

build() {
  local gen=()
  command -v ninja >/dev/null 2>&1 && gen=(-G Ninja)
  if [ ! -f "$out/CMakeCache.txt" ]; then
    cmake -S "$here/firmware/qemu" -B "$out" "${gen[@]}" \
      -DCMAKE_TOOLCHAIN_FILE="$here/firmware/cmake/arm-none-eabi-cortex-m7.cmake" >/dev/null
  fi
  cmake --build "$out" --parallel "$(nproc 2>/dev/null || echo 2)" >/dev/null
}

case "${1:-}" in
  --run) [ $# -ge 2 ] || { echo "$prog: --run needs an .elf" >&2; exit 2; }
         shift; need_tools; qemu_run "$@"; exit $? ;;
  --build) need_tools; build; exit 0 ;;
  -h|--help) awk 'NR > 1 && !/^#/ {exit} NR > 1 {sub(/^# ?/, ""); print}' "${BASH_SOURCE[0]}"; exit 0 ;;
  "") ;;
  *) echo "$prog: unknown argument '$1' (see --help)" >&2; exit 2 ;;
esac

need_tools
t0=$(date +%s%N)
build
# the host build to compare with (idempotent: nothing to do after scripts/test.sh built it)
"$here/scripts/build-firmware-host.sh" >/dev/null
t1=$(date +%s%N)
passed=0 failed=0
log="$(mktemp -d)"
trap 'rm -rf "$log"' EXIT
ok() { passed=$((passed + $1)); [ -z "${2:-}" ] || echo "[$prog] ok: $2"; }
bad() { failed=$((failed + $1)); echo "[$prog] FAILED: $2" >&2; }

# 1. the test files: doctest's summary lines, on QEMU and on the host
rc=0; qemu_run "$out/fw_tests.elf" >"$log/m7" 2>&1 || rc=$?
"$host/fw_tests" >"$log/host" 2>&1 || true
summary() { grep -E '^\[doctest\] (test cases|assertions):' "$1" | tr -s ' ' || true; }
cases="$(grep -E '^\[doctest\] test cases:' "$log/m7" | tr -d ' ' || true)"
n_pass="$(sed -nE 's/.*\|([0-9]+)passed\|([0-9]+)failed.*/\1/p' <<<"$cases")"
n_fail="$(sed -nE 's/.*\|([0-9]+)passed\|([0-9]+)failed.*/\2/p' <<<"$cases")"
if [ -z "$n_pass" ]; then
  bad 1 "fw_tests on mps2-an500 ended without a doctest summary (exit $rc):"
  tail -20 "$log/m7" >&2
else
  ok "$n_pass"
  [ "$n_fail" -eq 0 ] && [ "$rc" -eq 0 ] || { bad "$((n_fail > 0 ? n_fail : 1))" "fw_tests on mps2-an500 (exit $rc):"; grep -vE '^\[doctest\] (doctest version|run with)' "$log/m7" | tail -40 >&2; }
  echo "[$prog] fw_tests on mps2-an500: $(summary "$log/m7" | sed 's/\[doctest\] //' | paste -sd';' -)"
fi
if [ "$(summary "$log/m7")" = "$(summary "$log/host")" ]; then
  ok 1 "the same test cases and assertions passed as in the host build"
else
  bad 1 "results differ from the host build: M7 '$(summary "$log/m7" | paste -sd' ' -)' host '$(summary "$log/host" | paste -sd' ' -)'"
fi

# 2. the fuzz corpus, bounded: same counters as the host build, byte for byte (not the timing line)
rc=0; qemu_run "$out/fuzz_parser.elf" "$fuzz_frames" >"$log/fz_m7" 2>&1 || rc=$?
"$host/fuzz_parser" "$fuzz_frames" >"$log/fz_host" 2>&1 || true
if [ "$rc" -eq 0 ] && tail -1 "$log/fz_m7" | grep -qx OK; then
  ok 1 "fuzz_parser $fuzz_frames on mps2-an500: $(grep -E '^  parser:' "$log/fz_m7" | sed 's/^ *//')"
else
  bad 1 "fuzz_parser $fuzz_frames on mps2-an500 (exit $rc):"; cat "$log/fz_m7" >&2
fi
if diff <(grep -v '^  time:' "$log/fz_host") <(grep -v '^  time:' "$log/fz_m7") >"$log/fz_diff"; then
  ok 1 "fuzz_parser's counters are the host build's, byte for byte"
else
  bad 1 "fuzz_parser's counters differ from the host build's:"; cat "$log/fz_diff" >&2
fi

# 3. the controller core over the shared open-loop input vectors (test/vectors/native_vectors.*):
# the Cortex-M7 build agrees with the host core's records to 1e-9 relative, and its steps are timed
# (instructions, -icount; firmware/tests/ctrl_vectors.cpp)
nv="$here/test/vectors/native_vectors"
if "$host/ctrl_vectors" "$nv.json" "$nv.f64" --write "$log/ctrl_host.f64" >"$log/cv_host" 2>&1; then
  rc=0; QEMU_ICOUNT=6 qemu_run "$out/ctrl_vectors.elf" "$nv.json" "$nv.f64" --compare "$log/ctrl_host.f64" \
    --icount-shift 6 >"$log/cv_m7" 2>&1 || rc=$?
  sed -n 's/^ctrl_vectors: //p; s/^  /  /p' "$log/cv_m7" | grep -v '^OK$' | sed "s/^/[$prog] /"
  if [ "$rc" -eq 0 ] && tail -1 "$log/cv_m7" | grep -qx 'ctrl_vectors: OK'; then
    ok 1 "ctrl_vectors on mps2-an500: the controller core agrees with the host core's records to 1e-9"
  else
    bad 1 "ctrl_vectors on mps2-an500 (exit $rc):"; tail -30 "$log/cv_m7" >&2
  fi
else
  bad 1 "ctrl_vectors on the host:"; cat "$log/cv_host" >&2
fi
t2=$(date +%s%N)
secs() { printf '%d.%d' $(($1 / 1000000000)) $(($1 / 100000000 % 10)); }
echo "[$prog] build $(secs $((t1 - t0))) s, QEMU and host runs $(secs $((t2 - t1))) s" \
     "($(qemu-system-arm --version | head -1))"
echo "$prog: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
