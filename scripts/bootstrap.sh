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
  clang libclang-rt-14-dev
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

# nmpcm_build DIR [cmake args...]: configure once, then build incrementally.
nmpcm_build() {
  local dir="$1"; shift
  local jobs
  jobs="${NMPCM_JOBS:-$(nproc)}"
  if [ ! -f "$dir/build.ninja" ]; then
    echo "[bootstrap] configuring $dir"
    cmake -S "$NMPCM_ROOT" -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Release "$@"
  fi
  echo "[bootstrap] building $dir"
  cmake --build "$dir" -j "$jobs"
}
