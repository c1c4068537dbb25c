#!/usr/bin/env bash
# Installs the Debian packages the project needs, only those that are missing,
# and configures + builds into build/ (incremental). Sourced by run.sh and test.sh.
set -euo pipefail

NMPCM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export NMPCM_ROOT

NMPCM_PACKAGES=(
  cmake ninja-build g++ pkg-config
  libeigen3-dev libboost-dev nlohmann-json3-dev libcli11-dev
  libmujoco-dev libqhull-dev
  liblcm-dev liblcm-bin libglib2.0-dev
  googletest libgtest-dev
  coinor-libipopt-dev valgrind
  gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib binutils-arm-none-eabi
  qemu-system-arm
  clang libclang-rt-14-dev clang-format
  python3 python3-matplotlib ffmpeg
  libegl-dev libegl1 libgl-dev libgles-dev libegl-mesa0 libgl1-mesa-dri
  slurm-wlm munge
)

nmpcm_install_packages() {
  local missing=()
  local p
  for p in "${NMPCM_PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$p")
    fi
  done
  if [ ${#missing[@]} -eq 0 ]; then
    return 0
  fi
  echo "[bootstrap] installing missing Debian packages: ${missing[*]}"
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
}

# nmpcm_configure DIR [cmake args...]: configure DIR once (Ninja, Release unless overridden).
nmpcm_configure() {
  local dir="$1"; shift
  if [ ! -f "$dir/build.ninja" ]; then
    echo "[bootstrap] configuring $dir"
    cmake -S "$NMPCM_ROOT" -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Release "$@"
  fi
}

# nmpcm_build DIR [TARGET...]: build incrementally (default: all), with the wall time.
nmpcm_build() {
  local dir="$1"; shift
  local jobs t0
  jobs="${NMPCM_JOBS:-$(nproc)}"
  t0=$(date +%s)
  echo "[bootstrap] building $dir${*:+ (targets: $*)}"
  if [ $# -gt 0 ]; then
    cmake --build "$dir" -j "$jobs" --target "$@"
  else
    cmake --build "$dir" -j "$jobs"
  fi
  echo "[bootstrap] built $dir in $(( $(date +%s) - t0 )) s"
}
