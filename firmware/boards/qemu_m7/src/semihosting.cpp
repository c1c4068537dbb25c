// ARM semihosting on M-profile: `bkpt 0xAB`, operation in r0, argument in r1,
// result in r0. QEMU needs -semihosting-config enable=on,target=native.
#include <cstddef>
#include <cstdint>

#include "nmpcm/boards/qemu_m7/bsp.hpp"

namespace nmpcm::boards::qemu_m7 {
namespace {

constexpr uint32_t kSysWrite0 = 0x04;
constexpr uint32_t kSysGetCmdline = 0x15;
constexpr uint32_t kSysExitExtended = 0x20;
constexpr uint32_t kAdpStoppedApplicationExit = 0x20026;

uint32_t semihost_call(uint32_t op, const void* arg) {
  register uint32_t r0 __asm("r0") = op;
  register const void* r1 __asm("r1") = arg;
  __asm volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

}  // namespace

void semihost_write(const char* text) {
  semihost_call(kSysWrite0, text);
}

void semihost_exit(int status) {
  // SYS_EXIT_EXTENDED: QEMU 7.2 exits with the subcode for an application
  // exit (plain SYS_EXIT on A32/T32 can only say 0 or 1).
  const uint32_t block[2] = {kAdpStoppedApplicationExit, static_cast<uint32_t>(status)};
  semihost_call(kSysExitExtended, block);
  for (;;) {
  }
}

bool semihost_cmdline(char* out, size_t cap) {
  struct {
    char* buf;
    uint32_t len;
  } block = {out, static_cast<uint32_t>(cap)};
  if (cap == 0) return false;
  out[0] = '\0';
  return semihost_call(kSysGetCmdline, &block) == 0 && block.len > 0;
}

TextBuf& TextBuf::str(const char* s) {
  while (*s != '\0' && len_ + 1 < kCapacity) buf_[len_++] = *s++;
  buf_[len_] = '\0';
  return *this;
}

TextBuf& TextBuf::u64(uint64_t v) {
  char digits[21];
  int n = 0;
  do {
    digits[n++] = static_cast<char>('0' + static_cast<int>(v % 10u));
    v /= 10u;
  } while (v != 0u);
  char rev[22];
  for (int i = 0; i < n; ++i) rev[i] = digits[n - 1 - i];
  rev[n] = '\0';
  return str(rev);
}

TextBuf& TextBuf::i64(int64_t v) {
  if (v < 0) {
    str("-");
    return u64(static_cast<uint64_t>(-(v + 1)) + 1u);
  }
  return u64(static_cast<uint64_t>(v));
}

TextBuf& TextBuf::f(double v, int decimals) {
  if (v != v) return str("nan");
  if (v < 0.0) {
    str("-");
    v = -v;
  }
  if (v >= 1e15) return str("inf");
  uint64_t scale = 1;
  for (int i = 0; i < decimals; ++i) scale *= 10u;
  const uint64_t fixed = static_cast<uint64_t>(v * static_cast<double>(scale) + 0.5);
  u64(fixed / scale);
  if (decimals > 0) {
    str(".");
    uint64_t frac = fixed % scale;
    char d[20];
    for (int i = decimals - 1; i >= 0; --i) {
      d[i] = static_cast<char>('0' + static_cast<int>(frac % 10u));
      frac /= 10u;
    }
    d[decimals] = '\0';
    str(d);
  }
  return *this;
}

}  // namespace nmpcm::boards::qemu_m7
