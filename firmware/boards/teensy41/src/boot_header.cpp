// What the i.MX RT1062 boot ROM reads from the start of the FlexSPI NOR flash
// (RT1060 reference manual, "System Boot": FlexSPI NOR boot, IVT, boot data):
//  - the FlexSPI NOR configuration block (FCFB) at offset 0: how to talk to the
//    flash (the Teensy 4.1's 8 MB QSPI NOR, quad I/O fast read 0xEB);
//  - the image vector table (IVT) at offset 0x1000: entry point and where the
//    boot data is;
//  - the boot data: where the image starts and how long it is.
// The values are the hardware's (the same ones PJRC's Teensyduino core uses to
// boot this board); the layout here is written from the reference manual.
#include <cstdint>

namespace {

// FlexSPI LUT instruction: two 16-bit entries per word, each opcode(6) | pads(2) | operand(8).
constexpr uint32_t lut(uint32_t op0, uint32_t pads0, uint32_t arg0, uint32_t op1, uint32_t pads1,
                       uint32_t arg1) {
  return ((op0 << 10) | (pads0 << 8) | arg0) | (((op1 << 10) | (pads1 << 8) | arg1) << 16);
}
constexpr uint32_t kCmdSdr = 0x01, kRaddrSdr = 0x02, kDummySdr = 0x0C, kReadSdr = 0x09;
constexpr uint32_t kPad1 = 0, kPad4 = 2;

// The 512-byte FCFB as 128 words (word index = byte offset / 4).
struct Fcfb {
  uint32_t w[128];
};
constexpr Fcfb make_fcfb() {
  Fcfb f{};
  f.w[0x000 / 4] = 0x42464346u;  // tag "FCFB"
  f.w[0x004 / 4] = 0x56010000u;  // version 1.0
  // readSampleClkSrc 1 (loopback from DQS pad), CS hold 3, CS setup 3, column width 0.
  f.w[0x00C / 4] = 0x00030301u;
  // deviceType 1 (serial NOR), sflashPadType 4 (quad), serialClkFreq 8 (133 MHz).
  f.w[0x044 / 4] = 0x00080401u;
  f.w[0x050 / 4] = 8u * 1024u * 1024u;  // sflashA1Size: the Teensy 4.1's 8 MB
  // LUT sequence 0 (read): CMD 0xEB on 1 pad, 24-bit address on 4 pads,
  // 6 dummy cycles on 4 pads, then read on 4 pads.
  f.w[0x080 / 4] = lut(kCmdSdr, kPad1, 0xEB, kRaddrSdr, kPad4, 0x18);
  f.w[0x084 / 4] = lut(kDummySdr, kPad4, 0x06, kReadSdr, kPad4, 0x04);
  // Serial NOR block: page 256 B, sector 4 kB, IP command clock 1 (30 MHz), block 64 kB.
  f.w[0x1C0 / 4] = 256u;
  f.w[0x1C4 / 4] = 4096u;
  f.w[0x1C8 / 4] = 1u;
  f.w[0x1D0 / 4] = 0x00010000u;
  return f;
}

// A constexpr value: it is in flash as linked, never built at run time.
__attribute__((section(".flashconfig"), used)) constexpr Fcfb kFlexspiNorConfig = make_fcfb();

}  // namespace
