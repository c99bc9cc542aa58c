#!/usr/bin/env bash
# Build pend_firmware for the Arduino Due (SAM3X8E, native USB port) without the Arduino IDE:
# the recipe of ArduinoCore-sam's platform.txt and boards.txt (board arduino_due_x), step by step:
# the core and variant compiled, archived into core.a, the sketch compiled as the IDE does (with
# `#include <Arduino.h>` in front), linked with the core's linker script and its prebuilt libsam,
# then pend_firmware.bin for bossac and the section sizes.
#
#   src/pend_bridge/firmware/build_due.sh CORE_DIR [OUT_DIR]
#
# CORE_DIR: a checkout of https://github.com/arduino/ArduinoCore-sam (the folder with platform.txt;
# the IDE's copy is ~/.arduino15/packages/arduino/hardware/sam/<version>). Needs arm-none-eabi-gcc
# with newlib (Debian: gcc-arm-none-eabi libstdc++-arm-none-eabi-newlib). Upload:
#   bossac --port=ttyACM0 -U true -e -w -b OUT_DIR/pend_firmware.bin -R
set -euo pipefail
CORE=$(cd "${1:?usage: build_due.sh CORE_DIR [OUT_DIR]}" && pwd)
OUT=${2:-build_due}
HERE=$(cd "$(dirname "$0")" && pwd)
test -f "$CORE/platform.txt" || { echo "$CORE: no platform.txt: not an ArduinoCore-sam folder" >&2; exit 2; }
command -v arm-none-eabi-g++ >/dev/null || { echo "arm-none-eabi-g++ not found (gcc-arm-none-eabi)" >&2; exit 2; }
mkdir -p "$OUT/core"
OUT=$(cd "$OUT" && pwd)
VARIANT=$CORE/variants/arduino_due_x
SYSTEM=$CORE/system
# boards.txt: mcu, f_cpu, board, extra_flags and usb_flags of arduino_due_x; ARDUINO=10819 (an IDE 1.8.19)
DEFS=(-mcpu=cortex-m3 -mthumb -DF_CPU=84000000L -DARDUINO=10819 -DARDUINO_SAM_DUE -DARDUINO_ARCH_SAM
      -D__SAM3X8E__ -DUSB_VID=0x2341 -DUSB_PID=0x003e -DUSBCON '-DUSB_MANUFACTURER="Arduino LLC"'
      '-DUSB_PRODUCT="Arduino Due"')
INC=(-I"$SYSTEM/libsam" -I"$SYSTEM/CMSIS/CMSIS/Include/" -I"$SYSTEM/CMSIS/Device/ATMEL/"
     -I"$CORE/cores/arduino" -I"$VARIANT")
# the same folders as system headers, for our own files: their warnings are not ours to fix
SYSINC=(-isystem "$SYSTEM/libsam" -isystem "$SYSTEM/CMSIS/CMSIS/Include/" -isystem "$SYSTEM/CMSIS/Device/ATMEL/"
        -isystem "$CORE/cores/arduino" -isystem "$VARIANT")
CFLAGS=(-c -g -Os -w -std=gnu11 -ffunction-sections -fdata-sections -nostdlib
        --param max-inline-insns-single=500 -Dprintf=iprintf)
CXXFLAGS=(-c -g -Os -std=gnu++11 -ffunction-sections -fdata-sections -nostdlib -fno-threadsafe-statics
          --param max-inline-insns-single=500 -fno-rtti -fno-exceptions)
rm -f "$OUT/core/core.a"
n=0
while IFS= read -r -d '' src; do
  obj=$OUT/core/$(echo "${src#"$CORE"/}" | tr '/' '_').o
  case "$src" in
    *.c) arm-none-eabi-gcc "${CFLAGS[@]}" "${DEFS[@]}" "${INC[@]}" "$src" -o "$obj" ;;
    *.cpp) arm-none-eabi-g++ "${CXXFLAGS[@]}" -w "${DEFS[@]}" "${INC[@]}" "$src" -o "$obj" ;;
    *.S) arm-none-eabi-gcc -c -g -x assembler-with-cpp "${DEFS[@]}" "${INC[@]}" "$src" -o "$obj" ;;
  esac
  arm-none-eabi-ar rcs "$OUT/core/core.a" "$obj"
  n=$((n + 1))
done < <(find "$CORE/cores/arduino" "$VARIANT" -maxdepth 2 \( -name '*.c' -o -name '*.cpp' -o -name '*.S' \) -print0 | sort -z)
echo "core: $n files compiled into core.a"
# The sketch, as the IDE builds it: Arduino.h first; our own files with every warning on, and
# warnings are errors (the core's are its own business: -w above, as the IDE's default).
SKETCH=$HERE/pend_firmware
{ echo '#include <Arduino.h>'; echo "#line 1 \"$SKETCH/pend_firmware.ino\""; cat "$SKETCH/pend_firmware.ino"; } > "$OUT/pend_firmware.ino.cpp"
for src in "$OUT/pend_firmware.ino.cpp" "$SKETCH/pend_protocol.cpp"; do
  arm-none-eabi-g++ "${CXXFLAGS[@]}" -Wall -Wextra -Werror "${DEFS[@]}" "${SYSINC[@]}" -I"$SKETCH" "$src" \
    -o "$OUT/$(basename "$src" .cpp).o"
done
arm-none-eabi-gcc -mcpu=cortex-m3 -mthumb -Os -Wl,--gc-sections -T"$VARIANT/linker_scripts/gcc/flash.ld" \
  -Wl,-Map,"$OUT/pend_firmware.map" -o "$OUT/pend_firmware.elf" -L"$OUT" -Wl,--cref -Wl,--check-sections \
  -Wl,--entry=Reset_Handler -Wl,--unresolved-symbols=report-all -Wl,--warn-common -Wl,--warn-section-align \
  -Wl,--start-group -u _sbrk -u link -u _close -u _fstat -u _isatty -u _lseek -u _read -u _write -u _exit \
  -u kill -u _getpid "$OUT/pend_firmware.ino.o" "$OUT/pend_protocol.o" "$VARIANT/libsam_sam3x8e_gcc_rel.a" \
  "$OUT/core/core.a" -Wl,--end-group -lm -lgcc
arm-none-eabi-objcopy -O binary "$OUT/pend_firmware.elf" "$OUT/pend_firmware.bin"
arm-none-eabi-size -A "$OUT/pend_firmware.elf" | grep -E '^\.(text|data|bss|relocate|stack|heap)|Total'
echo "$OUT/pend_firmware.bin: $(stat -c %s "$OUT/pend_firmware.bin") bytes (flash: 524288)"
