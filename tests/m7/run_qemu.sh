#!/usr/bin/env bash
# Runs one Cortex-M7 image on QEMU's mps2-an500 with semihosting and the
# instruction-counting clock; exits with the image's exit status.
#   run_qemu.sh IMAGE.elf [SEMIHOSTING_CMDLINE] 
# NMPCM_QEMU_TIMEOUT_S (default 120) bounds the run: QEMU is killed after it.
set -euo pipefail
image="$1"; shift
args=()
if [ $# -gt 0 ] && [ -n "$1" ]; then args=(-append "$1"); fi
exec timeout --kill-after=5 "${NMPCM_QEMU_TIMEOUT_S:-120}" \
  qemu-system-arm -M mps2-an500 -cpu cortex-m7 -nographic -monitor none -serial none \
  -semihosting-config enable=on,target=native -icount shift=0 \
  -kernel "$image" "${args[@]}"
