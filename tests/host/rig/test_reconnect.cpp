// --reconnect over `serial:PATH` (docs/link.md): the closest thing to unplugging a Teensy's USB
// cable mid-run that runs without a board. The real firmware executable (nmpcm-mcu-host) speaks
// on pty A; the rig opens `serial:DIR/ttyFAKE0`, a symlink to pty B; a relay thread copies
// bytes between the two masters. "Unplug": pty B is closed (the rig reads EIO) and the symlink
// removed; 200 ms later pty C appears behind the same name (a re-enumerated device). The MCU
// keeps running, as a self-powered board does. The lockstep session must wait for the device,
// re-handshake, re-arm, hold the lost tick and finish the scenario.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <sys/wait.h>
#include <termios.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include "nmpcm/rig/session.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

namespace {

struct Pty {
  int master = -1, slave = -1;
  std::string path;
  bool open() {
    termios raw{};
    cfmakeraw(&raw);
    char name[256] = {};
    if (::openpty(&master, &slave, name, &raw, nullptr) != 0) return false;
    path = name;
    return true;
  }
  void close() {
    if (master >= 0) ::close(master);
    if (slave >= 0) ::close(slave);
    master = slave = -1;
  }
};

// Copies bytes between the MCU's pty and the rig's, and unplugs the rig's side once, after
// `unplug_after` frame delimiters went from the rig to the MCU.
class Relay {
 public:
  Relay(Pty* mcu, std::string link_path, int unplug_after)
      : mcu_(mcu), link_path_(std::move(link_path)), unplug_after_(unplug_after) {}
  bool start() {
    if (!rig_.open()) return false;
    if (::symlink(rig_.path.c_str(), link_path_.c_str()) != 0) return false;
    thread_ = std::thread([this] { loop(); });
    return true;
  }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    rig_.close();
    ::unlink(link_path_.c_str());
  }
  int unplugs() const { return unplugs_; }

 private:
  static void copy(int from, int to, int* delimiters) {
    uint8_t buf[4096];
    const ssize_t n = ::read(from, buf, sizeof buf);
    if (n <= 0) return;
    if (delimiters) {
      for (ssize_t i = 0; i < n; ++i) *delimiters += buf[i] == 0 ? 1 : 0;
    }
    if (to < 0) return;  // unplugged: the bytes are lost, as on a real cable
    ssize_t done = 0;
    while (done < n) {
      const ssize_t w = ::write(to, buf + done, static_cast<size_t>(n - done));
      if (w <= 0) return;
      done += w;
    }
  }
  void loop() {
    int delimiters = 0;
    while (!stop_) {
      pollfd p[2] = {{mcu_->master, POLLIN, 0}, {rig_.master, POLLIN, 0}};
      const nfds_t n = rig_.master >= 0 ? 2 : 1;
      if (::poll(p, n, 10) < 0) continue;
      if ((p[0].revents & POLLIN) != 0) copy(mcu_->master, rig_.master, nullptr);
      if (n == 2 && (p[1].revents & POLLIN) != 0) copy(rig_.master, mcu_->master, &delimiters);
      if (unplugs_ == 0 && delimiters >= unplug_after_) {
        rig_.close();  // unplugged: the rig's reads fail with EIO
        ::unlink(link_path_.c_str());
        ++unplugs_;
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
        if (!rig_.open() || ::symlink(rig_.path.c_str(), link_path_.c_str()) != 0)
          return;  // plugged in again
      }
    }
  }

  Pty* mcu_;
  Pty rig_;
  std::string link_path_;
  int unplug_after_;
  std::atomic<bool> stop_{false};
  std::atomic<int> unplugs_{0};
  std::thread thread_;
};

#ifdef NMPCM_MCU_HOST_EXE
pid_t start_firmware(const std::string& device) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execl(NMPCM_MCU_HOST_EXE, NMPCM_MCU_HOST_EXE, "--device", device.c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  return pid;
}

SessionOptions serial_run(const std::string& tag, const std::string& path, bool reconnect) {
  SessionOptions o;
  o.scenario = "paper-step";
  o.controller = nmpcm::rig::ControllerChoice::parse("pid");
  o.mcu = "serial:" + path;
  o.duration_s = 4.0;
  o.seed = 3;
  o.command_timeout = std::chrono::milliseconds(1000);
  o.out_dir = scratch_dir(tag);
  o.link.reconnect = reconnect;
  o.link.reconnect_timeout = std::chrono::milliseconds(5000);
  return o;
}

class Reconnect : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = scratch_dir("dev");
    ASSERT_TRUE(mcu_.open());
    fw_ = start_firmware(mcu_.path);
    ASSERT_GT(fw_, 0);
  }
  void TearDown() override {
    if (fw_ > 0) {
      ::kill(fw_, SIGTERM);
      ::waitpid(fw_, nullptr, 0);
    }
    mcu_.close();
  }
  std::string dir_;
  Pty mcu_;
  pid_t fw_ = -1;
};

TEST_F(Reconnect, UnpluggedDeviceComesBackAndTheRunFinishes) {
  // After ~50 ticks of the run: Hello, the trajectory upload (Begin + 1 segment), Config and 8
  // Pings come first; delimiter 62 is a SensorFrame's (every 5 ticks a Ping follows).
  Relay relay(&mcu_, dir_ + "/ttyFAKE0", 62);
  ASSERT_TRUE(relay.start());
  SessionResult r;
  ASSERT_NO_THROW(r = run_session(serial_run("on", dir_ + "/ttyFAKE0", true)));
  relay.stop();
  EXPECT_EQ(relay.unplugs(), 1);
  const auto& j = r.report;
  EXPECT_TRUE(j["ok"].get<bool>()) << j.dump(2);
  EXPECT_EQ(j["timing"]["ticks"].get<int>(), 200);  // 4 s at 50 Hz, all of it
  EXPECT_EQ(j["link"]["reconnects"].get<int>(), 1) << j["link"].dump();
  EXPECT_EQ(j["constraints"]["input_violations"].get<int>(), 0);
}

TEST_F(Reconnect, UnpluggedDuringAPingComesBackAndTheRunFinishes) {
  // Delimiter 66 is the Ping after tick 44 (12 before the ticks, then per 5 ticks 5 frames
  // and a Ping: tick k's frame is delimiter 13 + k + k / 5): the relay passes it to the MCU
  // and unplugs, so the rig loses the link while it waits for the Pong.
  Relay relay(&mcu_, dir_ + "/ttyFAKE0", 66);
  ASSERT_TRUE(relay.start());
  SessionResult r;
  ::testing::internal::CaptureStderr();
  EXPECT_NO_THROW(r = run_session(serial_run("ping", dir_ + "/ttyFAKE0", true)));
  const std::string err = ::testing::internal::GetCapturedStderr();
  relay.stop();
  EXPECT_EQ(relay.unplugs(), 1);
  EXPECT_NE(err.find("at a Ping after tick 44"), std::string::npos) << err;
  const auto& j = r.report;
  EXPECT_TRUE(j["ok"].get<bool>()) << j.dump(2);
  EXPECT_EQ(j["timing"]["ticks"].get<int>(), 200);
  EXPECT_EQ(j["link"]["reconnects"].get<int>(), 1) << j["link"].dump();
}

TEST_F(Reconnect, WithoutTheOptionAnUnplugEndsTheRunWithAClearError) {
  Relay relay(&mcu_, dir_ + "/ttyFAKE0", 62);
  ASSERT_TRUE(relay.start());
  try {
    run_session(serial_run("off", dir_ + "/ttyFAKE0", false));
    relay.stop();
    FAIL() << "the run survived an unplugged device without --reconnect";
  } catch (const SessionError& e) {
    relay.stop();
    const std::string what = e.what();
    EXPECT_NE(what.find("link lost"), std::string::npos) << what;
    EXPECT_NE(what.find("ttyFAKE0"), std::string::npos) << what;
  }
}
#endif

}  // namespace
