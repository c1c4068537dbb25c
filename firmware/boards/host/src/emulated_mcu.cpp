// EmulatedMcu: the App over an in-memory board (see emulated_mcu.hpp).
#include "nmpcm/boards/host/emulated_mcu.hpp"

#include <chrono>
#include <deque>

#include "nmpcm/app/app.hpp"

namespace nmpcm::boards::host {

namespace {

// The board of one emulated MCU: a clock the caller sets, a transmit queue, the motors.
class MemoryBoard final : public app::Board {
 public:
  MemoryBoard(uint32_t boot_counter, CycleSource cycles)
      : boot_counter_(boot_counter), cycle_source_(cycles) {}

  size_t read(uint8_t* /*out*/, size_t /*capacity*/) override { return 0; }  // push-style
  size_t write(const uint8_t* data, size_t n) override {
    tx_.insert(tx_.end(), data, data + n);
    return n;
  }
  uint64_t now_us() override { return time_us_; }
  uint32_t cycles() override {
    if (cycle_source_ == CycleSource::kVirtual) return static_cast<uint32_t>(time_us_ * 1000u);
    const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
        std::chrono::steady_clock::now().time_since_epoch());
    return static_cast<uint32_t>(ns.count());
  }
  void set_motors(const float rotor_radps[4]) override {
    for (int i = 0; i < 4; ++i) motors_[i] = rotor_radps[i];
  }
  app::BoardInfo info() const override {
    app::BoardInfo b{};
    b.board = protocol::Board::kHost;
    b.cpu_hz = 1000000000u;  // cycles are ns
    b.boot_counter = boot_counter_;
    b.service_bound_us = kEmulatedServiceBoundUs;
    return b;
  }

  uint64_t time_us_ = 0;
  uint32_t boot_counter_;
  CycleSource cycle_source_;
  std::deque<uint8_t> tx_;
  float motors_[4] = {0.0f, 0.0f, 0.0f, 0.0f};
};

}  // namespace

struct EmulatedMcu::Impl {
  Impl(uint32_t boot_counter, CycleSource cycles) : board(boot_counter, cycles) { boot(); }
  void boot() {
    app = std::make_unique<app::App>(board);  // heap on the host: App is large (NMPC workspace)
    app->boot();
  }
  MemoryBoard board;
  std::unique_ptr<app::App> app;
};

EmulatedMcu::EmulatedMcu(uint32_t boot_counter, CycleSource cycles)
    : impl_(std::make_unique<Impl>(boot_counter, cycles)) {}

EmulatedMcu::~EmulatedMcu() = default;

void EmulatedMcu::set_time_us(uint64_t t_us) {
  // A main loop that wakes at the failsafe deadline: latches at it, not at t_us.
  const uint64_t deadline = impl_->app->next_deadline_us();
  if (deadline > impl_->board.time_us_ && deadline < t_us) {
    impl_->board.time_us_ = deadline;
    impl_->app->service();
  }
  if (t_us > impl_->board.time_us_) impl_->board.time_us_ = t_us;
  impl_->app->service();
}

void EmulatedMcu::receive(const uint8_t* data, size_t n) {
  if (data == nullptr || n == 0) return;
  impl_->app->on_bytes(data, n);
}

size_t EmulatedMcu::transmit(uint8_t* out, size_t capacity) {
  auto& q = impl_->board.tx_;
  const size_t n = capacity < q.size() ? capacity : q.size();
  for (size_t i = 0; i < n; ++i) out[i] = q[i];
  q.erase(q.begin(), q.begin() + static_cast<std::ptrdiff_t>(n));
  return n;
}

size_t EmulatedMcu::pending_tx() const {
  return impl_->board.tx_.size();
}

void EmulatedMcu::reset() {
  // Bytes in flight in the UART are lost with the MCU; the clock keeps running.
  impl_->board.tx_.clear();
  ++impl_->board.boot_counter_;
  impl_->boot();
}

uint64_t EmulatedMcu::time_us() const {
  return impl_->board.time_us_;
}

uint32_t EmulatedMcu::boot_counter() const {
  return impl_->board.boot_counter_;
}

void EmulatedMcu::motors(float rotor_radps[4]) const {
  for (int i = 0; i < 4; ++i) rotor_radps[i] = impl_->board.motors_[i];
}

bool EmulatedMcu::armed() const {
  return impl_->app->armed();
}

uint8_t EmulatedMcu::failsafe() const {
  return static_cast<uint8_t>(impl_->app->failsafe());
}

}  // namespace nmpcm::boards::host
