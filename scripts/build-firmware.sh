#!/usr/bin/env bash
# Build the Teensy 4.0 firmware: the sketch (firmware/teensy/rfpt_teensy), the firmware core and a
# Teensy 4 core, with Debian's arm-none-eabi-gcc, into build/firmware-teensy40:
#   rfpt_teensy.hex (flash it: firmware/README.md), rfpt_teensy.elf, rfpt_teensy.map, *.su
# then print the memory use (FLASH, RAM1 = ITCM + DTCM, RAM2 = OCRAM), the shares of the controller
# core, the firmware core, the sketch, libm and the Teensy core (from the map), and the largest
# stack frames.
#
#   scripts/build-firmware.sh [--core DIR]     build (the core: --core, else $TEENSY_CORE_DIR, else
#                                              where Teensyduino, arduino-cli or PlatformIO put it)
#   scripts/build-firmware.sh --find-core      print the Teensy 4 core folder the build would use
#   scripts/build-firmware.sh --check FILE.hex report an image's size and target without flashing;
#                                              exit 1 if it is not a Teensy 4.0 image
# The toolchain (gcc-arm-none-eabi, libnewlib-arm-none-eabi, libstdc++-arm-none-eabi-newlib; pinned in
# scripts/apt-packages.txt) is installed with scripts/apt-install.sh when missing (as root).
# Warnings in the project's files are errors.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
prog=build-firmware
out="$here/build/firmware-teensy40"
py="$(command -v python3 || command -v python)"
fw_image() { PYTHONPATH="$here${PYTHONPATH:+:$PYTHONPATH}" "$py" -m rfpt_tools.fw_image "$@"; }
die() { echo "$prog: error: $*" >&2; exit 2; }

core=""
mode=build
while [ $# -gt 0 ]; do
  case "$1" in
    --core) [ $# -ge 2 ] || die "--core needs a folder"; core="$2"; shift 2 ;;
    --core=*) core="${1#--core=}"; shift ;;
    --check) [ $# -ge 2 ] || die "--check needs a .hex file"; exec_check="$2"; mode=check; shift 2 ;;
    --find-core) mode=find; shift ;;
    -h|--help) awk 'NR > 1 && !/^#/ {exit} NR > 1 {sub(/^# ?/, ""); print}' "${BASH_SOURCE[0]}"; exit 0 ;;
    *) die "unknown argument '$1' (see --help)" ;;
  esac
done
if [ "$mode" = check ]; then
  exec env PYTHONPATH="$here${PYTHONPATH:+:$PYTHONPATH}" "$py" -m rfpt_tools.fw_image check "$exec_check"
fi

is_core() { [ -f "$1/imxrt1062.ld" ] && [ -f "$1/Arduino.h" ] && [ -f "$1/startup.c" ]; }
# The newest of several installed versions (sort -V on the version folder).
newest() { local d; for d in "$@"; do is_core "$d" && echo "$d"; done | sort -V | tail -1; }
find_core() {
  if [ -n "$core" ]; then
    is_core "$core" || die "--core $core is not a Teensy 4 core folder (no imxrt1062.ld, Arduino.h, startup.c)"
    echo "$core"; return
  fi
  if [ -n "${TEENSY_CORE_DIR:-}" ]; then
    is_core "$TEENSY_CORE_DIR" || die "TEENSY_CORE_DIR=$TEENSY_CORE_DIR is not a Teensy 4 core folder"
    echo "$TEENSY_CORE_DIR"; return
  fi
  local arduino15="${ARDUINO_DIRECTORIES_DATA:-$HOME/.arduino15}" mac15="$HOME/Library/Arduino15"
  local pio="${PLATFORMIO_CORE_DIR:-$HOME/.platformio}"
  # Arduino IDE 2 / arduino-cli boards manager; Teensyduino installer into Arduino 1.8;
  # PlatformIO's framework-arduinoteensy
  local globs=("$arduino15"/packages/teensy/hardware/avr/*/cores/teensy4
               "$mac15"/packages/teensy/hardware/avr/*/cores/teensy4
               "$HOME"/arduino-*/hardware/teensy/avr/cores/teensy4 /opt/arduino*/hardware/teensy/avr/cores/teensy4
               /usr/share/arduino/hardware/teensy/avr/cores/teensy4
               /usr/local/share/arduino/hardware/teensy/avr/cores/teensy4
               /Applications/Teensyduino.app/Contents/Java/hardware/teensy/avr/cores/teensy4
               "$pio"/packages/framework-arduinoteensy/cores/teensy4)
  local found; found="$(newest "${globs[@]}")"
  [ -n "$found" ] && { echo "$found"; return; }
  die "no Teensy 4 core found (looked in --core, \$TEENSY_CORE_DIR, $arduino15/packages/teensy," \
      "$mac15/packages/teensy, ~/arduino-*, /opt/arduino*, /usr/share/arduino, /usr/local/share/arduino," \
      "/Applications/Teensyduino.app, $pio/packages/framework-arduinoteensy): install Teensyduino or" \
      "pass --core DIR / TEENSY_CORE_DIR=DIR pointing at a teensy4 core folder"
}

core_dir="$(find_core)"
core_dir="$(cd "$core_dir" && pwd)"
if [ "$mode" = find ]; then echo "$core_dir"; exit 0; fi

have_toolchain() {
  command -v arm-none-eabi-g++ >/dev/null 2>&1 &&
    [ -f "$(arm-none-eabi-gcc -mcpu=cortex-m7 -mthumb -mfloat-abi=hard -mfpu=fpv5-d16 -print-file-name=libstdc++.a)" ]
}
if ! have_toolchain; then
  "$here/scripts/apt-install.sh" "$prog" arm ||
    die "no arm-none-eabi toolchain with newlib and libstdc++ (apt-get install gcc-arm-none-eabi" \
        "libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib)"
fi

gen=()
command -v ninja >/dev/null 2>&1 && gen=(-G Ninja)
# a new core folder or generator: configure afresh
if [ -f "$out/CMakeCache.txt" ] && ! grep -qx "TEENSY_CORE_DIR:PATH=$core_dir" "$out/CMakeCache.txt"; then
  rm -rf "$out"
fi
if [ ! -f "$out/CMakeCache.txt" ]; then
  cmake -S "$here/firmware/teensy" -B "$out" "${gen[@]}" \
    -DCMAKE_TOOLCHAIN_FILE="$here/firmware/cmake/arm-none-eabi-cortex-m7.cmake" \
    -DTEENSY_CORE_DIR="$core_dir" >/dev/null
fi
echo "[$prog] Teensy 4 core: $core_dir; $(arm-none-eabi-gcc --version | head -1)" >&2
cmake --build "$out" --parallel "$(nproc 2>/dev/null || echo 2)"
fw_image report "$out/rfpt_teensy.elf" "$out/rfpt_teensy.hex" --stack-usage "$out" \
  --stack-filter "$here/firmware/" --map "$out/rfpt_teensy.map" \
  --parts librfpt_ctrl_core.a,librfpt_fw_core.a,rfpt_teensy.ino.obj,libm.a,libteensy4_core.a
echo "[$prog] flash it: teensy_loader_cli --mcu=TEENSY40 -w -v $out/rfpt_teensy.hex (firmware/README.md)" >&2
