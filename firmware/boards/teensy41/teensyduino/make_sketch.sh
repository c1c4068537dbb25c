#!/usr/bin/env bash
# Assembles an Arduino sketch folder of the NMPCM firmware for the Arduino IDE /
# arduino-cli with Teensyduino. The sketch needs no include path and no define:
#  - the include trees go into OUT/src/nmpcm/, their `#include "nmpcm/..."`
#    rewritten relative to each header, so the compiler finds them from the
#    including file's own folder (the Arduino builder adds no include path for
#    a sketch, and Teensyduino's compile recipe reads neither
#    compiler.cpp.extra_flags nor build.extra_flags);
#  - every .cpp in OUT/src starts with `#define _GNU_SOURCE` (newlib's sincosf,
#    as cmake/cortex-m7.cmake defines it);
#  - the build id is `git describe` of the repository at assembly time.
# -fno-math-errno (firmware/core/CMakeLists.txt) cannot come from a source file
# (#pragma GCC optimize leaves GCC's errno checks of sqrtf in place); give it
# through build.flags.optimize, the recipe's optimisation flags (Teensyduino's
# "Optimize" menu sets them: -O2 for "Faster"), as below. Without it the image
# is the same program with an errno check after each square root.
# scripts/check_teensy_core.sh compiles the folder this makes against a real
# Teensy 4 core with Teensyduino's flags for the Teensy 4.1, both ways.
#
#   make_sketch.sh OUT_DIR        (the sketch is named after OUT_DIR), then:
#   arduino-cli compile --fqbn teensy:avr:teensy41:usb=serial,speed=600,opt=o2std \
#     --build-property "build.flags.optimize=-O2 -fno-math-errno" OUT_DIR
set -euo pipefail
if [[ $# -ne 1 || "$1" == -h || "$1" == --help ]]; then
  sed -n '2,22p' "$0" | sed 's/^# \{0,1\}//'
  [[ $# -eq 1 ]] && exit 0 || exit 2
fi
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
out="$1"
name="$(basename "$out")"
rm -rf "$out/src"
mkdir -p "$out/src/nmpcm"
cp "$here/nmpcm_teensy41/nmpcm_teensy41.ino" "$out/$name.ino"

# Header trees, each include made relative to the header's folder under src/.
for inc in firmware/app/include firmware/core/include protocol/include; do
  cp -r "$root/$inc/nmpcm/." "$out/src/nmpcm/"
done
while IFS= read -r f; do
  rel="${f#"$out/src/"}"             # nmpcm/app/app.hpp
  depth="$(tr -cd / <<<"$rel" | wc -c)"
  up="$(printf '../%.0s' $(seq 1 "$depth"))"
  sed -i "s|^\(#include \"\)nmpcm/|\1${up}nmpcm/|" "$f"
done < <(find "$out/src/nmpcm" -type f)

build_id="teensyduino"
if git -C "$root" rev-parse --git-dir > /dev/null 2>&1; then
  build_id="$(git -C "$root" describe --always --dirty 2> /dev/null || echo teensyduino)"
fi
gnu_source="// Added by make_sketch.sh: newlib declares sincosf only with _GNU_SOURCE, which the
// CMake Cortex-M7 build defines (cmake/cortex-m7.cmake) and the Arduino builder cannot.
#define _GNU_SOURCE 1
"
for f in "$here"/src/*.cpp "$root/firmware/app/src/app.cpp"; do
  { printf '%s\n' "$gnu_source"; cat "$f"; } > "$out/src/$(basename "$f")"
done
sed -i "0,/^#include/s|^#include|#define NMPCM_BUILD_ID \"${build_id:0:23}\"\n&|" \
  "$out/src/build_id_teensyduino.cpp"
cp "$here"/src/*.hpp "$out/src/"
echo "sketch $name in $out (build id $build_id)"
