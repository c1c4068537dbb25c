#!/usr/bin/env bash
# Builds the Teensyduino variant of the NMPCM firmware (firmware/boards/teensy41/
# teensyduino: the glue, the App) against a real Teensy 4 core, with Debian's
# arm-none-eabi toolchain and Teensyduino's compile and link flags for the
# Teensy 4.1 (boards.txt of Teensyduino 1.59: USB Serial, 600 MHz, "Faster"
# = -O2; the recipe of platform.txt), and links it with the core's own
# imxrt1062_t41.ld into a .elf and a .hex. Three routes, each a full build with
# the core compiled into core.a as the Arduino builder does:
#   ide     the folder make_sketch.sh assembles, compiled with exactly the
#           recipe's flags (no include path but the core's, no define): what the
#           Arduino IDE compiles;
#   cli     the same with build.flags.optimize="-O2 -fno-math-errno" (the
#           arduino-cli command of make_sketch.sh and docs/boards.md);
#   pio     the sources and build_flags of platformio.ini (applied to the core
#           too, as PlatformIO does) on top of the same flags.
# Our sources must compile without a warning (-Wall, as Teensyduino, -Werror).
# Then, per route: the boot data and setup()/loop() in the image, no errno call
# left in the App's arithmetic (cli, pio: no bl sqrtf; ide: counted), the
# memory use per region (ITCM/DTCM/RAM/FLASH) and RAM1's split (FlexRAM banks
# of 32 kB between ITCM and DTCM, as the core's startup sets them), and that
# cli and pio compile app.cpp to the same instructions.
# Exits non-zero on any failure. Nothing of the core is copied into the repository.
#
#   check_teensy_core.sh [--keep DIR] [-j N] CORES_DIR
#   check_teensy_core.sh [--keep DIR] [-j N] --from-env
#     --from-env CORES_DIR from $NMPCM_TEENSY_CORES; unset or empty: say so and exit 77
#                (the test suite's skip code)
#     CORES_DIR  a checkout of PaulStoffregen/cores (its teensy4/ is used) or a
#                teensy4 core folder itself (e.g. .../hardware/teensy/avr/cores/teensy4
#                of a Teensyduino install)
#     --keep DIR build in DIR and keep it (default: a temporary folder, removed)
#     -j N       parallel compile jobs (default 2)
# Environment: CCACHE=ccache to compile through ccache (used if found otherwise).
set -euo pipefail
usage() { sed -n '2,33p' "$0" | sed 's/^# \{0,1\}//'; }
keep="" jobs=2 cores=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    -h | --help) usage; exit 0 ;;
    --keep) keep="$2"; shift 2 ;;
    -j) jobs="$2"; shift 2 ;;
    --from-env)
      if [[ -z "${NMPCM_TEENSY_CORES:-}" ]]; then
        echo "NMPCM_TEENSY_CORES is not set: skipped (set it to a PaulStoffregen/cores checkout)"
        exit 77
      fi
      cores="$NMPCM_TEENSY_CORES"; shift ;;
    -*) echo "unknown option $1" >&2; usage >&2; exit 2 ;;
    *) cores="$1"; shift ;;
  esac
done
[[ -n "$cores" ]] || { usage >&2; exit 2; }
if [[ -f "$cores/teensy4/imxrt1062_t41.ld" ]]; then
  core="$(cd "$cores/teensy4" && pwd)"
elif [[ -f "$cores/imxrt1062_t41.ld" ]]; then
  core="$(cd "$cores" && pwd)"
else
  echo "FAIL: no teensy4 core (imxrt1062_t41.ld) in $cores or $cores/teensy4" >&2
  exit 1
fi
for tool in arm-none-eabi-gcc arm-none-eabi-g++ arm-none-eabi-ar arm-none-eabi-objcopy \
  arm-none-eabi-objdump arm-none-eabi-nm arm-none-eabi-size ninja python3; do
  command -v "$tool" > /dev/null || { echo "FAIL: $tool not found" >&2; exit 1; }
done
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
td="$root/firmware/boards/teensy41/teensyduino"
launcher="${CCACHE-}"
[[ -z "$launcher" ]] && command -v ccache > /dev/null && launcher=ccache
if [[ -n "$keep" ]]; then
  work="$keep"; rm -rf "$work"; mkdir -p "$work"
else
  work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
fi
work="$(cd "$work" && pwd)"

core_rev="unknown: not a git checkout"
if git -C "$core" rev-parse --git-dir > /dev/null 2>&1; then
  core_rev="$(git -C "$core" rev-parse --short HEAD)"
fi
gcc_version="$(arm-none-eabi-gcc -dumpversion)"
echo "core: $core (commit $core_rev); arm-none-eabi-gcc $gcc_version"

# Teensyduino 1.59, Teensy 4.1 (boards.txt teensy41.build.flags.* and the recipe's -D's).
cpu="-mthumb -mcpu=cortex-m7 -mfloat-abi=hard -mfpu=fpv5-d16"
common="-g -Wall -ffunction-sections -fdata-sections -nostdlib"
defs="-D__IMXRT1062__ -DTEENSYDUINO=159 -DARDUINO=10819 -DARDUINO_TEENSY41 -DF_CPU=600000000 -DUSB_SERIAL -DLAYOUT_US_ENGLISH"
optimize="-O2"          # menu "Optimize: Faster" (build.flags.optimize)
cli_optimize="-O2 -fno-math-errno"
cppflags="-std=gnu++17 -fno-exceptions -fpermissive -fno-rtti -fno-threadsafe-statics -felide-constructors -Wno-error=narrowing"
ldflags="-Wl,--gc-sections,--relax -T$core/imxrt1062_t41.ld"
libs="-lm -lstdc++"
# The CMSIS-DSP library Teensyduino's toolchain ships; Debian's has none (nothing here uses it).
if [[ "$(arm-none-eabi-gcc $cpu -print-file-name=libarm_cortexM7lfsp_math.a)" == /* ]]; then
  libs="-larm_cortexM7lfsp_math $libs"
else
  echo "note: libarm_cortexM7lfsp_math.a not in this toolchain: linked without it (unused)"
fi

# platformio.ini build_flags, $PROJECT_DIR expanded (one flag per line).
pio_flags="$(python3 - "$td/platformio.ini" "$td" <<'PY'
import configparser, sys
c = configparser.ConfigParser(interpolation=None)
c.read(sys.argv[1])
flags = c["env:teensy41"]["build_flags"].split()
print(" ".join(f.replace("$PROJECT_DIR", sys.argv[2]) for f in flags))
PY
)"
pio_sources="$(python3 - "$td/platformio.ini" "$td" <<'PY'
import configparser, glob, os, sys
c = configparser.ConfigParser(interpolation=None)
c.read(sys.argv[1])
src_dir = os.path.normpath(os.path.join(sys.argv[2], c["platformio"]["src_dir"]))
out = []
for f in c["env:teensy41"]["build_src_filter"].split():
    if f.startswith("+<"):
        out += sorted(glob.glob(os.path.join(src_dir, f[2:-1])))
print(" ".join(out))
PY
)"

"$td/make_sketch.sh" "$work/sketch/nmpcm_teensy41" > /dev/null
# The Arduino builder's .ino -> .cpp: Arduino.h first, then the sketch.
{
  echo '#include <Arduino.h>'
  echo "#line 1 \"$work/sketch/nmpcm_teensy41/nmpcm_teensy41.ino\""
  cat "$work/sketch/nmpcm_teensy41/nmpcm_teensy41.ino"
} > "$work/sketch/nmpcm_teensy41/nmpcm_teensy41.ino.cpp"
sketch_sources="$work/sketch/nmpcm_teensy41/nmpcm_teensy41.ino.cpp $(ls "$work"/sketch/nmpcm_teensy41/src/*.cpp | tr '\n' ' ')"

core_sources="$(find "$core" -maxdepth 1 \( -name '*.c' -o -name '*.cpp' -o -name '*.S' \) | sort | tr '\n' ' ')"

# One build.ninja per route: core.a from the core, the route's own objects with -Werror.
write_ninja() {  # route optimize extra_flags sources...
  local route="$1" optimize="$2" extra="$3"; shift 3
  local dir="$work/$route"
  mkdir -p "$dir"
  {
    echo "cc_c = ${launcher:+$launcher }arm-none-eabi-gcc $optimize $common -MMD $cpu $defs $extra -I$core"
    echo "cc_cxx = ${launcher:+$launcher }arm-none-eabi-g++ $optimize $common -MMD $cppflags $cpu $defs $extra -I$core"
    echo "cc_s = arm-none-eabi-gcc $optimize $common -MMD -x assembler-with-cpp $cpu $defs $extra -I$core"
    echo "rule c"
    echo "  command = \$cc_c -c \$in -o \$out"
    echo "  depfile = \$out.d"
    echo "rule cxx"
    echo "  command = \$cc_cxx -c \$in -o \$out"
    echo "  depfile = \$out.d"
    echo "rule cxx_strict"
    echo "  command = \$cc_cxx -Werror -c \$in -o \$out"
    echo "  depfile = \$out.d"
    echo "rule s"
    echo "  command = \$cc_s -c \$in -o \$out"
    echo "rule ar"
    echo "  command = rm -f \$out && arm-none-eabi-ar rcs \$out \$in"
    echo "rule link"
    echo "  command = arm-none-eabi-gcc $optimize $ldflags $cpu -o \$out \$in -L$dir $libs -Wl,-Map=\$out.map -Wl,--print-memory-usage"
    local objs="" src obj
    for src in $core_sources; do
      obj="core/$(basename "$src").o"
      case "$src" in
        *.c) echo "build $obj: c $src" ;;
        *.cpp) echo "build $obj: cxx $src" ;;
        *.S) echo "build $obj: s $src" ;;
      esac
      objs="$objs $obj"
    done
    echo "build core.a: ar$objs"
    objs=""
    for src in "$@"; do
      obj="obj/$(basename "$src").o"
      echo "build $obj: cxx_strict $src"
      objs="$objs $obj"
    done
    echo "build nmpcm_teensy41.elf: link$objs core.a"
  } > "$dir/build.ninja"
}
# PlatformIO defines USB_SERIAL itself from the board; platformio.ini repeats it.
write_ninja ide "$optimize" "" $sketch_sources
write_ninja cli "$cli_optimize" "" $sketch_sources
write_ninja pio "$optimize" "$pio_flags" $pio_sources

fail=0
for route in ide cli pio; do
  dir="$work/$route"
  echo "== route $route"
  if ! ninja -C "$dir" -j "$jobs" > "$dir/build.log" 2>&1; then
    grep -v '^\[' "$dir/build.log" | tail -40
    echo "FAIL: $route: build failed (log above)"
    fail=1
    continue
  fi
  grep -A8 '^Memory region' "$dir/build.log" | sed 's/^/  /'
  elf="$dir/nmpcm_teensy41.elf"
  arm-none-eabi-objcopy -O ihex -R .eeprom "$elf" "$dir/nmpcm_teensy41.hex"
  echo "  hex: $(wc -c < "$dir/nmpcm_teensy41.hex") bytes${keep:+ ($dir/nmpcm_teensy41.hex)}"
  if ! python3 - "$elf" "$dir" "$route" <<'PY'; then
import re, subprocess, sys
elf, d, route = sys.argv[1], sys.argv[2], sys.argv[3]
sec = {}
for line in subprocess.run(["arm-none-eabi-size", "-A", elf], capture_output=True, text=True,
                           check=True).stdout.splitlines():
    f = line.split()
    if len(f) == 3 and f[1].isdigit():
        sec[f[0]] = (int(f[1]), int(f[2]))
syms = {}
for line in subprocess.run(["arm-none-eabi-nm", "-C", elf], capture_output=True, text=True,
                           check=True).stdout.splitlines():
    f = line.split(maxsplit=2)
    if len(f) == 3:
        syms[f[2]] = int(f[0], 16)
errors = []
size = lambda s: sec.get(s, (0, 0))[0]
itcm = size(".text.itcm") + size(".ARM.exidx")
blocks = (itcm + 0x7FFF) >> 15
dtcm_total = (16 - blocks) * 32768
dtcm_used = size(".data") + size(".bss")
flash = sum(size(s) for s in (".text.headers", ".text.code", ".text.progmem", ".text.itcm",
                              ".ARM.exidx", ".data", ".text.csf"))
print(f"  RAM1 (512 kB FlexRAM): ITCM {blocks} x 32 kB for {itcm} B of code; DTCM "
      f"{dtcm_total // 1024} kB: data + bss {dtcm_used} B, {dtcm_total - dtcm_used} B left for the stack")
print(f"  RAM2 (OCRAM, DMAMEM): {size('.bss.dma')} B; flash image: {flash} B")
if dtcm_total - dtcm_used < 16384:
    errors.append(f"less than 16 kB of DTCM left for the stack ({dtcm_total - dtcm_used} B)")
for s in ("ImageVectorTable", "BootData", "FlexSPI_NOR_Config", "ResetHandler", "setup", "loop",
          "nmpcm::app::App::poll()", "nmpcm::boards::teensy41::teensyduino_loop()"):
    if s not in syms:
        errors.append(f"symbol {s} missing from the image")
if syms.get("ImageVectorTable") != 0x60001000:
    errors.append("ImageVectorTable not at 0x60001000")
# The App's arithmetic must not call back into libm for errno (-fno-math-errno).
dis = subprocess.run(["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", f"{d}/obj/app.cpp.o"],
                     capture_output=True, text=True, check=True).stdout
# (with errno, GCC follows each vsqrt by a check and a call to sqrtf for a negative input)
errno_calls = re.findall(r"\bbl\s+\S+\s+<(sqrtf?)>", dis)
if route == "ide":
    print(f"  note: {len(errno_calls)} errno checks of sqrtf left in app.cpp (no -fno-math-errno)")
elif errno_calls:
    errors.append(f"app.cpp calls libm for errno: {len(errno_calls)} x {sorted(set(errno_calls))}")
if "sincosf" not in dis:
    errors.append("app.cpp does not use sincosf (_GNU_SOURCE missing)")
for e in errors:
    print("  FAIL:", e)
sys.exit(1 if errors else 0)
PY
    fail=1
  fi
done

if [[ $fail -eq 0 ]]; then
  # arduino-cli and PlatformIO must give the same instructions for the App (same arithmetic).
  strip_dis() { arm-none-eabi-objdump -d --no-show-raw-insn "$1" | tail -n +4; }
  if diff <(strip_dis "$work/cli/obj/app.cpp.o") <(strip_dis "$work/pio/obj/app.cpp.o") > /dev/null; then
    echo "app.cpp: identical instructions in the cli and pio routes ($(strip_dis "$work/pio/obj/app.cpp.o" | grep -c '^ ') instructions)"
  else
    echo "FAIL: app.cpp compiles to different instructions in the cli and pio routes"
    fail=1
  fi
fi
[[ $fail -eq 0 ]] && echo "PASS" || echo "FAIL"
exit $fail
