// nmpcm-mcu-host as a process: handshake and control ticks over a pipe (stdin/stdout)
// and over a pseudo-terminal (--device), clean exits on EOF and SIGTERM.
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "firmware_test_util.hpp"

namespace nmpcm::test {
namespace {

constexpr const char* kExe = NMPCM_MCU_HOST_EXE;

// Writes all of b to fd.
void write_all(int fd, const std::vector<uint8_t>& b) {
  size_t done = 0;
  while (done < b.size()) {
    const ssize_t n = ::write(fd, b.data() + done, b.size() - done);
    ASSERT_GT(n, 0) << std::strerror(errno);
    done += static_cast<size_t>(n);
  }
}

// Reads from fd into sink until `count` frames of type Msg arrived or timeout_ms passed.
template <class Msg>
std::vector<Msg> read_until(int fd, FrameSink& sink, size_t count, int timeout_ms = 5000) {
  std::vector<Msg> got;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  while (got.size() < count && std::chrono::steady_clock::now() < deadline) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    uint8_t buf[512];
    const ssize_t n = ::read(fd, buf, sizeof(buf));
    if (n <= 0) break;
    sink.feed(buf, static_cast<size_t>(n));
    for (const Msg& m : sink.take<Msg>()) got.push_back(m);
  }
  return got;
}

// waitpid with a deadline; returns the status, or -1 if the child is still running.
int wait_exit(pid_t pid, int timeout_ms = 5000) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    if (::waitpid(pid, &status, WNOHANG) == pid) return status;
    ::usleep(5000);
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, &status, 0);
  return -1;
}

protocol::Hello hello(uint32_t nonce) {
  protocol::Hello h{};
  h.protocol_version = protocol::kProtocolVersion;
  h.schema_hash = protocol::kSchemaHash;
  h.host_nonce = nonce;
  return h;
}

TEST(McuHost, AnswersHelloAndTicksOverAPipeAndExitsOnEof) {
  int to_child[2];
  int from_child[2];
  ASSERT_EQ(::pipe(to_child), 0);
  ASSERT_EQ(::pipe(from_child), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::dup2(to_child[0], STDIN_FILENO);
    ::dup2(from_child[1], STDOUT_FILENO);
    ::close(to_child[0]);
    ::close(to_child[1]);
    ::close(from_child[0]);
    ::close(from_child[1]);
    ::execl(kExe, kExe, static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(to_child[0]);
  ::close(from_child[1]);
  FrameSink sink;
  write_all(to_child[1], encode(hello(0xABCD)));
  const auto acks = read_until<protocol::HelloAck>(from_child[0], sink, 1);
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].host_nonce, 0xABCDu);
  EXPECT_EQ(acks[0].schema_hash, protocol::kSchemaHash);
  EXPECT_EQ(acks[0].board, static_cast<uint8_t>(protocol::Board::kHost));
  EXPECT_EQ(acks[0].cpu_hz, 1000000000u);

  // Arm the NMPC-PID and tick: answers in order, timestamps on the MCU's steady clock.
  write_all(to_child[1], encode(arm_config(protocol::ControllerKind::kNmpcPid)));
  for (uint32_t k = 0; k < 5; ++k) write_all(to_child[1], encode(hover_frame(40 + k, 20000u * k)));
  const auto cmds = read_until<protocol::MotorCommand>(from_child[0], sink, 5);
  ASSERT_EQ(cmds.size(), 5u);
  uint64_t prev_tx = 0;
  for (size_t i = 0; i < cmds.size(); ++i) {
    EXPECT_EQ(cmds[i].sensor_seq, 40u + i);
    EXPECT_LE(cmds[i].t_rx_us, cmds[i].t_solve_start_us);
    EXPECT_LE(cmds[i].t_solve_start_us, cmds[i].t_solve_end_us);
    EXPECT_LE(cmds[i].t_solve_end_us, cmds[i].t_tx_us);
    EXPECT_GE(cmds[i].t_rx_us, prev_tx);
    prev_tx = cmds[i].t_tx_us;
    EXPECT_NE(cmds[i].flags & protocol::kFlagArmed, 0);
    EXPECT_GT(cmds[i].solve_cycles, 0u) << "real clock: a solve takes time";
  }
  // Frames stop: the executable's own clock trips the sensor timeout (50 ms) without any
  // input, and the next Status (10 Hz) reports it, with the MCU times of the last valid
  // frame and of the latch: never earlier than the board's margin before the timeout (the
  // upper side depends on this host's scheduling: asserted with a fake clock in
  // test_failsafe.cpp, measured by nmpcm-rig failsafe-latency).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  bool reported = false;
  while (!reported && std::chrono::steady_clock::now() < deadline) {
    for (const auto& st : read_until<protocol::Status>(from_child[0], sink, 1, 500)) {
      if (reported || st.failsafe != static_cast<uint8_t>(protocol::FailsafeReason::kSensorTimeout))
        continue;
      reported = true;
      EXPECT_EQ(st.last_sensor_us, cmds.back().t_rx_us);
      EXPECT_GE(st.failsafe_us, st.last_sensor_us + 50000u - boards::host::kMcuHostServiceBoundUs);
      EXPECT_LE(st.failsafe_us, st.uptime_us);
      std::printf("nmpcm-mcu-host: failsafe %.3f ms after the last valid frame (MCU time)\n",
                  (st.failsafe_us - st.last_sensor_us) / 1000.0);
    }
  }
  EXPECT_TRUE(reported);
  ::close(to_child[1]);  // EOF
  const int status = wait_exit(pid);
  ASSERT_NE(status, -1) << "did not exit on EOF";
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  ::close(from_child[0]);
}

TEST(McuHost, AnswersHelloOverAPtyAndExitsOnSigterm) {
  int master = -1;
  int slave = -1;
  char name[256] = {};
  ASSERT_EQ(::openpty(&master, &slave, name, nullptr, nullptr), 0);
  // Raw from the start, so nothing the test writes before the child opens the device
  // is changed by the line discipline.
  termios t{};
  ASSERT_EQ(::tcgetattr(slave, &t), 0);
  ::cfmakeraw(&t);
  ASSERT_EQ(::tcsetattr(slave, TCSANOW, &t), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::close(master);
    ::close(slave);
    ::execl(kExe, kExe, "--device", name, "--boot-counter", "3", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  FrameSink sink;
  write_all(master, encode(hello(77)));
  const auto acks = read_until<protocol::HelloAck>(master, sink, 1);
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].host_nonce, 77u);
  EXPECT_EQ(acks[0].boot_counter, 3u);
  // Ping: the MCU's clock runs (steady clock since start).
  protocol::Ping p{};
  p.ping_id = 9;
  write_all(master, encode(p));
  const auto pongs = read_until<protocol::Pong>(master, sink, 1);
  ASSERT_EQ(pongs.size(), 1u);
  EXPECT_EQ(pongs[0].ping_id, 9u);
  EXPECT_GT(pongs[0].mcu_rx_us, 0u);
  EXPECT_LE(pongs[0].mcu_rx_us, pongs[0].mcu_tx_us);
  ASSERT_EQ(::kill(pid, SIGTERM), 0);
  const int status = wait_exit(pid);
  ASSERT_NE(status, -1) << "did not exit on SIGTERM";
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  ::close(master);
  ::close(slave);
}

TEST(McuHost, ExitsWhenTheOtherSideOfThePtyCloses) {
  int master = -1;
  int slave = -1;
  char name[256] = {};
  ASSERT_EQ(::openpty(&master, &slave, name, nullptr, nullptr), 0);
  termios t{};
  ASSERT_EQ(::tcgetattr(slave, &t), 0);
  ::cfmakeraw(&t);
  ASSERT_EQ(::tcsetattr(slave, TCSANOW, &t), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::close(master);
    ::close(slave);
    ::execl(kExe, kExe, "--device", name, static_cast<char*>(nullptr));
    ::_exit(127);
  }
  FrameSink sink;
  write_all(master, encode(hello(1)));
  ASSERT_EQ(read_until<protocol::HelloAck>(master, sink, 1).size(), 1u);
  ::close(slave);   // kept open until the child had the device open (else master reads EIO)
  ::close(master);  // the rig went away: the device hangs up
  const int status = wait_exit(pid);
  ASSERT_NE(status, -1) << "did not exit on hang-up";
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

TEST(McuHost, HelpAndBadDevice) {
  const std::string help = std::string(kExe) + " --help > /dev/null";
  EXPECT_EQ(std::system(help.c_str()), 0);
  const std::string bad = std::string(kExe) + " --device /nonexistent/tty 2> /dev/null";
  const int st = std::system(bad.c_str());
  EXPECT_TRUE(WIFEXITED(st));
  EXPECT_NE(WEXITSTATUS(st), 0);
}

}  // namespace
}  // namespace nmpcm::test
