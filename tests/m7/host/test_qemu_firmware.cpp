// The full firmware image (nmpcm-m7-firmware.elf) on QEMU mps2-an500, driven
// from the host through the real protocol codec over QEMU's UART0 chardev:
// Hello -> HelloAck, Config -> ConfigAck, SensorFrames -> MotorCommands.
// Two chardevs, as docs/boards.md describes them: a unix socket (QEMU is the
// server and waits for us) and a pseudo-terminal (QEMU prints its path).
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/quad_model.hpp"
#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/protocol/messages.hpp"

namespace proto = nmpcm::protocol;
using Clock = std::chrono::steady_clock;

namespace {

// QEMU running the firmware image; killed and reaped on destruction.
class QemuFirmware {
 public:
  enum class Chardev { kUnixSocket, kPty };

  explicit QemuFirmware(Chardev kind) {
    char dir_template[] = "/tmp/nmpcm-m7-fw-XXXXXX";
    const char* dir = mkdtemp(dir_template);
    if (dir == nullptr) return;
    dir_ = dir;
    socket_path_ = dir_ + "/uart0.sock";
    std::vector<std::string> args = {NMPCM_QEMU_ARM,
                                     "-M",
                                     "mps2-an500",
                                     "-cpu",
                                     "cortex-m7",
                                     "-nographic",
                                     "-monitor",
                                     "none",
                                     "-icount",
                                     "shift=0",
                                     "-semihosting-config",
                                     "enable=on,target=native"};
    if (kind == Chardev::kUnixSocket) {
      args.insert(args.end(),
                  {"-chardev", "socket,id=uart0,path=" + socket_path_ + ",server=on,wait=on",
                   "-serial", "chardev:uart0"});
    } else {
      args.insert(args.end(), {"-serial", "pty"});
    }
    args.insert(args.end(), {"-kernel", NMPCM_M7_FIRMWARE});

    int out[2];
    if (pipe(out) != 0) return;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], STDOUT_FILENO);
      dup2(out[1], STDERR_FILENO);
      close(out[0]);
      close(out[1]);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    close(out[1]);
    qemu_out_ = out[0];
    fd_ = kind == Chardev::kUnixSocket ? connect_socket() : open_pty();
  }

  ~QemuFirmware() {
    if (fd_ >= 0) close(fd_);
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      waitpid(pid_, &status, 0);
    }
    if (qemu_out_ >= 0) close(qemu_out_);
    if (!dir_.empty()) {
      unlink(socket_path_.c_str());
      rmdir(dir_.c_str());
    }
  }

  // The host end of UART0 (-1 if QEMU did not come up).
  int fd() const { return fd_; }
  // What QEMU printed so far (for failure messages).
  const std::string& qemu_output() const { return qemu_text_; }

 private:
  int connect_socket() {
    const auto deadline = Clock::now() + std::chrono::seconds(10);
    while (Clock::now() < deadline) {
      const int s = socket(AF_UNIX, SOCK_STREAM, 0);
      sockaddr_un addr{};
      addr.sun_family = AF_UNIX;
      std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", socket_path_.c_str());
      if (connect(s, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) return s;
      close(s);
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return -1;
  }

  // QEMU announces "char device redirected to /dev/pts/N (label serial0)".
  int open_pty() {
    const std::regex announce("char device redirected to (/dev/pts/[0-9]+) \\(label serial0\\)");
    const auto deadline = Clock::now() + std::chrono::seconds(10);
    while (Clock::now() < deadline) {
      pollfd p{qemu_out_, POLLIN, 0};
      if (poll(&p, 1, 50) > 0) {
        char buf[256];
        const ssize_t n = read(qemu_out_, buf, sizeof buf);
        if (n <= 0) return -1;
        qemu_text_.append(buf, static_cast<size_t>(n));
      }
      std::smatch m;
      if (std::regex_search(qemu_text_, m, announce)) {
        const int fd = open(m[1].str().c_str(), O_RDWR | O_NOCTTY);
        if (fd < 0) return -1;
        termios t{};
        tcgetattr(fd, &t);
        cfmakeraw(&t);
        tcsetattr(fd, TCSANOW, &t);
        return fd;
      }
    }
    return -1;
  }

  pid_t pid_ = -1;
  int fd_ = -1;
  int qemu_out_ = -1;
  std::string dir_;
  std::string socket_path_;
  std::string qemu_text_;
};

// The host side of the link: encodes with the real codec, decodes every frame.
class HostLink {
 public:
  explicit HostLink(int fd) : fd_(fd) {}

  template <class Msg>
  bool send(const Msg& m) {
    uint8_t frame[proto::kMaxFrameBytes];
    const size_t n = proto::encode_frame(m, seq_++, frame, sizeof frame);
    return n > 0 && write(fd_, frame, n) == static_cast<ssize_t>(n);
  }

  // Waits up to timeout for a Msg (other frames are counted and skipped).
  template <class Msg>
  std::optional<Msg> receive(std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    for (;;) {
      for (size_t i = 0; i < pending_.size(); ++i) {
        Msg m{};
        if (pending_[i].type == Msg::kType && decode(pending_[i], &m)) {
          pending_.erase(pending_.begin() + static_cast<std::ptrdiff_t>(i));
          return m;
        }
      }
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (left.count() <= 0) return std::nullopt;
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      uint8_t buf[512];
      const ssize_t n = read(fd_, buf, sizeof buf);
      if (n <= 0) return std::nullopt;
      decoder_.feed(buf, static_cast<size_t>(n), [this](const proto::FrameView& f) {
        Frame copy;
        copy.type = f.type;
        copy.seq = f.seq;
        copy.payload.assign(f.payload, f.payload + f.payload_len);
        pending_.push_back(std::move(copy));
        ++frames_;
      });
    }
  }

  const proto::Decoder& decoder() const { return decoder_; }

 private:
  struct Frame {
    proto::MsgType type;
    uint16_t seq;
    std::vector<uint8_t> payload;
  };
  template <class Msg>
  static bool decode(const Frame& f, Msg* m) {
    proto::FrameView v{};
    v.version = proto::kProtocolVersion;
    v.type = f.type;
    v.seq = f.seq;
    v.payload = f.payload.data();
    v.payload_len = static_cast<decltype(v.payload_len)>(f.payload.size());
    return proto::decode_payload(v, m);
  }

  int fd_;
  uint16_t seq_ = 0;
  proto::Decoder decoder_;
  std::vector<Frame> pending_;
  int frames_ = 0;
};

proto::SensorFrame hover_frame(uint32_t seq) {
  proto::SensorFrame s{};
  s.sensor_seq = seq;
  s.sim_time_us = 20000ull * seq;
  s.valid = proto::kValidTruth;
  s.truth_state[2] = 0.15f;  // the paper's start (0, 0, 0.15) m, at rest
  s.ref_mode = static_cast<uint8_t>(proto::RefMode::kPosition);
  s.ref_pos_W_m[0] = 5.0f;
  s.ref_pos_W_m[1] = 5.0f;
  s.ref_pos_W_m[2] = 5.0f;
  return s;
}

// Hello until HelloAck (resent once a second: a pty may connect late).
std::optional<proto::HelloAck> handshake(HostLink& link) {
  proto::Hello hello{};
  hello.protocol_version = proto::kProtocolVersion;
  hello.schema_hash = proto::kSchemaHash;
  hello.host_nonce = 0xC0FFEEu;
  std::optional<proto::HelloAck> ack;
  for (int attempt = 0; attempt < 10 && !ack; ++attempt) {
    if (!link.send(hello)) return std::nullopt;
    ack = link.receive<proto::HelloAck>(std::chrono::milliseconds(1000));
  }
  return ack;
}

// Arms the firmware with NMPC-PID at N = 10 on ground truth; true when accepted.
bool arm_nmpc_pid(HostLink& link) {
  proto::Config cfg{};
  cfg.config_id = 7;
  cfg.arm = 1;
  cfg.controller = static_cast<uint8_t>(proto::ControllerKind::kNmpcPid);
  cfg.horizon = 10;
  cfg.estimator = static_cast<uint8_t>(proto::Estimator::kTruth);
  cfg.sensor_timeout_ms = 2000;
  if (!link.send(cfg)) return false;
  const auto cack = link.receive<proto::ConfigAck>(std::chrono::milliseconds(5000));
  return cack && cack->config_id == 7u && cack->accepted == 1;
}

void converse(QemuFirmware::Chardev kind) {
  QemuFirmware qemu(kind);
  ASSERT_GE(qemu.fd(), 0) << "QEMU did not come up:\n" << qemu.qemu_output();
  HostLink link(qemu.fd());

  const auto ack = handshake(link);
  ASSERT_TRUE(ack.has_value()) << "no HelloAck from the firmware";
  EXPECT_EQ(ack->host_nonce, 0xC0FFEEu);
  EXPECT_EQ(ack->schema_hash, proto::kSchemaHash);
  EXPECT_EQ(ack->protocol_version, proto::kProtocolVersion);
  EXPECT_EQ(ack->board, static_cast<uint8_t>(proto::Board::kQemuM7));
  EXPECT_NE(ack->capabilities & proto::kCapInstructionCount, 0u);
  EXPECT_EQ(ack->cpu_hz, 1000000000u);
  EXPECT_EQ(ack->scalar_bytes, 4);
  EXPECT_NE(ack->build_id[0], '\0');
  ASSERT_GE(ack->max_horizon, 10);
  ASSERT_TRUE(arm_nmpc_pid(link)) << "Config (arm, NMPC-PID, N = 10) not accepted";

  // Lockstep: each SensorFrame is answered by the MotorCommand carrying its seq.
  for (uint32_t seq = 1; seq <= 5; ++seq) {
    ASSERT_TRUE(link.send(hover_frame(seq)));
    const auto cmd = link.receive<proto::MotorCommand>(std::chrono::milliseconds(5000));
    ASSERT_TRUE(cmd.has_value()) << "no MotorCommand for sensor_seq " << seq;
    EXPECT_EQ(cmd->sensor_seq, seq);
    EXPECT_EQ(cmd->controller, static_cast<uint8_t>(proto::ControllerKind::kNmpcPid));
    EXPECT_NE(cmd->flags & proto::kFlagArmed, 0);
    EXPECT_EQ(cmd->flags & proto::kFlagFailsafe, 0);
    EXPECT_EQ(cmd->solver_status, static_cast<uint8_t>(proto::SolverStatus::kOptimal));
    // An RTI at N = 10 is far above 10 k instructions; solve_us is the same
    // count at 1 ns per instruction.
    EXPECT_GT(cmd->solve_cycles, 10000u);
    ::testing::Test::RecordProperty("solve_cycles_" + std::to_string(seq),
                                    std::to_string(cmd->solve_cycles));
    EXPECT_NEAR(static_cast<double>(cmd->solve_us), cmd->solve_cycles / 1000.0, 1.0);
    EXPECT_LE(cmd->t_rx_us, cmd->t_solve_start_us);
    EXPECT_LE(cmd->t_solve_start_us, cmd->t_solve_end_us);
    EXPECT_LE(cmd->t_solve_end_us, cmd->t_tx_us);
    EXPECT_GE(cmd->u[0], 17.5f);
    EXPECT_LE(cmd->u[0], 25.0f);
    for (float w : cmd->rotor_radps) {
      EXPECT_TRUE(std::isfinite(w));
      EXPECT_GT(w, 0.0f);
    }
  }
  // The periodic Status (10 Hz of MCU time) reports the link counters and the
  // stack the firmware has never touched (QemuBoard paints it at reset).
  // (An older Status may still be queued: take the first sent after the ticks.)
  std::optional<proto::Status> status;
  const auto status_deadline = Clock::now() + std::chrono::seconds(5);
  while (Clock::now() < status_deadline) {
    status = link.receive<proto::Status>(std::chrono::milliseconds(1000));
    if (status && status->frames_ok >= 7u) break;
  }
  ASSERT_TRUE(status.has_value()) << "no Status";
  EXPECT_EQ(status->armed, 1);
  EXPECT_EQ(status->failsafe, 0);
  EXPECT_GE(status->frames_ok, 7u);  // Hello(s), Config, 5 SensorFrames
  EXPECT_EQ(status->crc_errors, 0u);
  EXPECT_EQ(status->decode_errors, 0u);
  // The main stack the linker reserves (firmware/boards/qemu_m7/budgets.cmake): some of it used,
  // and at least 10 % never touched (the margin it is sized with).
  constexpr uint32_t kStack = NMPCM_M7_FIRMWARE_STACK_BYTES;
  EXPECT_GT(status->stack_free_bytes, kStack / 10);
  EXPECT_LT(status->stack_free_bytes, kStack);
  std::printf("firmware stack: %u of %u B used\n", unsigned(kStack - status->stack_free_bytes),
              unsigned(kStack));
  ::testing::Test::RecordProperty("stack_used_bytes",
                                  std::to_string(kStack - status->stack_free_bytes));
  EXPECT_EQ(link.decoder().stats().dropped_total(), 0u);
}

}  // namespace

// The loop closed over the UART: the host integrates the paper's model (the
// plant) with the U1..U4 of each MotorCommand and sends the new state as the next
// SensorFrame, for the paper's step (0, 0, 0.15) -> (5, 5, 5) m over 10 s
// (500 ticks of 20 ms, lockstep). The firmware must bring the quadrotor near
// the setpoint, every command answering its frame.
TEST(QemuFirmware, ClosesThePaperStepOverItsUart) {
  QemuFirmware qemu(QemuFirmware::Chardev::kUnixSocket);
  ASSERT_GE(qemu.fd(), 0) << "QEMU did not come up:\n" << qemu.qemu_output();
  HostLink link(qemu.fd());
  ASSERT_TRUE(handshake(link).has_value());
  ASSERT_TRUE(arm_nmpc_pid(link));

  using Model = nmpcm::core::QuadModel<double>;
  using Plant = nmpcm::core::Rk4<Model, 8>;
  const Model plant;
  double x[12] = {};
  x[2] = 0.15;
  const double target[3] = {5.0, 5.0, 5.0};
  auto error = [&]() {
    double e2 = 0.0;
    for (int i = 0; i < 3; ++i) e2 += (x[i] - target[i]) * (x[i] - target[i]);
    return std::sqrt(e2);
  };
  const double initial_error = error();
  double max_solve_cycles = 0.0;
  for (uint32_t seq = 1; seq <= 500; ++seq) {
    proto::SensorFrame f = hover_frame(seq);
    for (int i = 0; i < 12; ++i) f.truth_state[i] = static_cast<float>(x[i]);
    ASSERT_TRUE(link.send(f));
    const auto cmd = link.receive<proto::MotorCommand>(std::chrono::milliseconds(5000));
    ASSERT_TRUE(cmd.has_value()) << "no MotorCommand for sensor_seq " << seq;
    ASSERT_EQ(cmd->sensor_seq, seq);
    ASSERT_EQ(cmd->flags & proto::kFlagFailsafe, 0) << "failsafe at tick " << seq;
    max_solve_cycles = std::max(max_solve_cycles, static_cast<double>(cmd->solve_cycles));
    const double u[4] = {cmd->u[0], cmd->u[1], cmd->u[2], cmd->u[3]};
    double xn[12];
    Plant::integrate(plant, x, u, 0.02, xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
  }
  ::testing::Test::RecordProperty("final_error_mm",
                                  std::to_string(static_cast<int>(error() * 1000)));
  ::testing::Test::RecordProperty("max_solve_cycles",
                                  std::to_string(static_cast<long>(max_solve_cycles)));
  EXPECT_GT(initial_error, 8.0);
  EXPECT_LT(error(), 0.5) << "the quadrotor did not reach the setpoint";
  EXPECT_EQ(link.decoder().stats().dropped_total(), 0u);
}

TEST(QemuFirmware, HelloConfigAndClosedTicksOverUnixSocket) {
  converse(QemuFirmware::Chardev::kUnixSocket);
}

TEST(QemuFirmware, HelloConfigAndClosedTicksOverPty) {
  converse(QemuFirmware::Chardev::kPty);
}
