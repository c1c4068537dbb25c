#!/usr/bin/env bash
# Assembles an Arduino sketch folder for the Arduino IDE / arduino-cli with
# Teensyduino: copies the sketch and every source it needs into OUT/src, with
# the include trees beside them (the Arduino builder compiles only what is in
# the sketch folder and has no include-path setting of its own).
#   make_sketch.sh OUT_DIR        then, with Teensyduino installed:
#   arduino-cli compile --fqbn teensy:avr:teensy41:usb=serial,speed=600 \
#     --build-property "compiler.cpp.extra_flags=-std=gnu++17 -DNMPCM_APP_WITH_NMPC=1 -IOUT_DIR/src/include" OUT_DIR
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
out="$1"
mkdir -p "$out/src/include"
cp "$here/nmpcm_teensy41/nmpcm_teensy41.ino" "$out/$(basename "$out").ino"
cp "$here"/src/*.cpp "$here"/src/*.hpp "$out/src/"
cp "$root/firmware/app/src/app.cpp" "$out/src/"
for inc in firmware/app/include firmware/core/include protocol/include; do
  cp -r "$root/$inc/." "$out/src/include/"
done
echo "sketch in $out (add -I$out/src/include to the compiler flags, see above)"
