#include "nmpcm/rig/emulated_transport.hpp"

#include <vector>

#include "nmpcm/boards/host/emulated_mcu.hpp"

namespace nmpcm::rig {

namespace {

// Bytes go straight into the emulated MCU, which runs the app synchronously
// on receive(); whatever it produced is there to read at once.
class InProcessMcu final : public link::Transport {
 public:
  InProcessMcu(uint32_t boot_counter, bool virtual_cycles)
      : mcu_(boot_counter, virtual_cycles ? nmpcm::boards::host::CycleSource::kVirtual
                                          : nmpcm::boards::host::CycleSource::kRealClock),
        virtual_cycles_(virtual_cycles) {}
  void write(const uint8_t* data, size_t n) override {
    mcu_.receive(data, n);
    stats_.bytes_written += n;
  }
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds) override {
    const size_t n = mcu_.transmit(out, cap);
    stats_.bytes_read += n;
    return n;
  }
  std::string describe() const override {
    return std::string("emulated (in-process EmulatedMcu, ") +
           (virtual_cycles_ ? "virtual" : "steady-clock") + " solve timing)";
  }
  void set_mcu_time_us(uint64_t t_us) override { mcu_.set_time_us(t_us); }
  bool has_virtual_clock() const override { return true; }
  // A cold boot of the in-process MCU (the fault layer's mcu-reset-at): a fresh App
  // (unarmed, counters and estimator state gone, motors at the safe command), the next
  // boot counter, and the bytes it had not sent yet lost. Its clock is the rig's
  // simulation time and keeps running.
  bool reset_mcu() override {
    mcu_.reset();
    return true;
  }

 private:
  nmpcm::boards::host::EmulatedMcu mcu_;
  bool virtual_cycles_;
};

}  // namespace

std::unique_ptr<link::Transport> make_in_process_mcu(uint32_t boot_counter, bool virtual_cycles) {
  return std::make_unique<InProcessMcu>(boot_counter, virtual_cycles);
}

std::unique_ptr<link::Transport> open_rig_transport(const std::string& spec,
                                                    const link::LinkOptions& options,
                                                    bool virtual_cycles) {
  // The rig's own adapter for "emulated": it owns the choice of cycle source.
  if (spec == "emulated") return make_in_process_mcu(options.boot_counter, virtual_cycles);
  return link::open_transport(spec, options);
}

}  // namespace nmpcm::rig
