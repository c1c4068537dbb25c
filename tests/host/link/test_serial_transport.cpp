// SerialTransport (serial:PATH) against a pseudo-terminal whose master plays the MCU.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <thread>

#include "nmpcm/link/serial_transport.hpp"
#include "nmpcm/link/transport.hpp"
#include "test_util.hpp"

namespace nmpcm::link {
namespace {

using namespace std::chrono_literals;
using testing::FakeMcuPty;

using testing::read_n;

// Every byte value crosses unchanged in both directions: raw mode, no CR/LF mapping, no
// XON/XOFF, no VINTR/VEOF handling. A cooked tty would eat or translate some of these.
TEST(SerialTransport, AllByteValuesPassBothWaysUnchanged) {
  FakeMcuPty mcu;
  ASSERT_TRUE(mcu.ok());
  auto link = open_transport("serial:" + mcu.slave_path(), LinkOptions{});
  std::vector<uint8_t> all(256);
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<uint8_t>(i);

  link->write(all.data(), all.size());
  EXPECT_EQ(mcu.receive(all.size(), 2000ms), all);

  std::vector<uint8_t> reversed(all.rbegin(), all.rend());
  ASSERT_TRUE(mcu.send(reversed));
  EXPECT_EQ(read_n(*link, reversed.size(), 2000ms), reversed);
  EXPECT_EQ(link->stats().bytes_written, 256u);
  EXPECT_EQ(link->stats().bytes_read, 256u);
  EXPECT_NE(link->describe().find(mcu.slave_path()), std::string::npos);
}

// read() returns 0 after about its timeout when nothing arrives, and returns as soon as
// bytes arrive when they do.
TEST(SerialTransport, ReadTimesOutWithZeroAndWakesOnData) {
  FakeMcuPty mcu;
  ASSERT_TRUE(mcu.ok());
  auto link = open_serial(mcu.slave_path(), LinkOptions{});
  uint8_t buf[16];
  auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(link->read(buf, sizeof buf, 50ms), 0u);
  const auto waited = std::chrono::steady_clock::now() - t0;
  EXPECT_GE(waited, 45ms);
  EXPECT_LT(waited, 1000ms);

  std::thread peer([&] {
    std::this_thread::sleep_for(30ms);
    mcu.send({0xAB, 0xCD});
  });
  t0 = std::chrono::steady_clock::now();
  const size_t n = link->read(buf, sizeof buf, 5000ms);
  const auto woke = std::chrono::steady_clock::now() - t0;
  peer.join();
  ASSERT_GE(n, 1u);
  EXPECT_EQ(buf[0], 0xAB);
  EXPECT_LT(woke, 2000ms);
}

// Bytes left over from before the session (old run, boot banner) are dropped on open.
TEST(SerialTransport, FlushesStaleInputOnOpen) {
  FakeMcuPty mcu;
  ASSERT_TRUE(mcu.ok());
  ASSERT_TRUE(mcu.send({1, 2, 3, 4, 5}));
  std::this_thread::sleep_for(20ms);
  auto link = open_serial(mcu.slave_path(), LinkOptions{});
  uint8_t buf[16];
  EXPECT_EQ(link->read(buf, sizeof buf, 50ms), 0u);
  ASSERT_TRUE(mcu.send({9}));
  EXPECT_EQ(read_n(*link, 1, 2000ms), std::vector<uint8_t>{9});
}

// The MCU goes away mid-run: the next read reports a disconnect naming the device.
TEST(SerialTransport, DisconnectMidRunIsDetectedAndNamesTheDevice) {
  FakeMcuPty mcu;
  ASSERT_TRUE(mcu.ok());
  const std::string path = mcu.slave_path();
  auto link = open_transport("serial:" + path, LinkOptions{});
  ASSERT_TRUE(mcu.send({0x42}));
  ASSERT_EQ(read_n(*link, 1, 2000ms).size(), 1u);
  mcu.hang_up();
  bool thrown = false;
  const auto deadline = std::chrono::steady_clock::now() + 3s;
  while (!thrown && std::chrono::steady_clock::now() < deadline) {
    try {
      uint8_t buf[8];
      link->read(buf, sizeof buf, 20ms);
    } catch (const LinkError& e) {
      thrown = true;
      EXPECT_EQ(e.kind(), LinkErrorKind::kDisconnected);
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("disconnected"), std::string::npos) << e.what();
    }
  }
  EXPECT_TRUE(thrown) << "hang-up not detected";
  // Once disconnected, writes fail too instead of vanishing.
  const uint8_t b = 1;
  EXPECT_THROW(link->write(&b, 1), LinkError);
}

// --reconnect: the device disappears and comes back at the same path (a re-enumerated USB
// device; here a symlink re-pointed to a new pty) and the session continues on it.
TEST(SerialTransport, ReconnectsWhenTheDeviceComesBackAtTheSamePath) {
  const std::string dir = testing::make_temp_dir();
  ASSERT_FALSE(dir.empty());
  const std::string link_path = dir + "/ttyFAKE0";
  auto first = std::make_unique<FakeMcuPty>();
  ASSERT_TRUE(first->ok());
  ASSERT_EQ(::symlink(first->slave_path().c_str(), link_path.c_str()), 0);

  auto link = open_transport("serial:" + link_path, LinkOptions{});
  ASSERT_TRUE(first->send({0x01}));
  ASSERT_EQ(read_n(*link, 1, 2000ms), std::vector<uint8_t>{0x01});

  first->hang_up();  // unplugged
  ::unlink(link_path.c_str());
  EXPECT_THROW(
      {
        for (int i = 0; i < 200; ++i) {
          uint8_t buf[8];
          link->read(buf, sizeof buf, 10ms);
        }
      },
      LinkError);

  // Plugged back in a little later, as a different pty behind the same name.
  FakeMcuPty second;
  ASSERT_TRUE(second.ok());
  std::thread replug([&] {
    std::this_thread::sleep_for(150ms);
    ::symlink(second.slave_path().c_str(), link_path.c_str());
  });
  const bool back = link->reconnect(3000ms);
  replug.join();
  ASSERT_TRUE(back);
  EXPECT_EQ(link->stats().reconnects, 1u);
  ASSERT_TRUE(second.send({0x02, 0x03}));
  EXPECT_EQ(read_n(*link, 2, 2000ms), (std::vector<uint8_t>{0x02, 0x03}));
  const uint8_t hello[3] = {7, 8, 9};
  link->write(hello, 3);
  EXPECT_EQ(second.receive(3, 2000ms), (std::vector<uint8_t>{7, 8, 9}));

  ::unlink(link_path.c_str());
  ::rmdir(dir.c_str());
}

TEST(SerialTransport, ReconnectGivesUpAfterItsTimeout) {
  const std::string dir = testing::make_temp_dir();
  FakeMcuPty mcu;
  ASSERT_TRUE(mcu.ok());
  const std::string link_path = dir + "/ttyGONE";
  ASSERT_EQ(::symlink(mcu.slave_path().c_str(), link_path.c_str()), 0);
  auto link = open_serial(link_path, LinkOptions{});
  mcu.hang_up();
  ::unlink(link_path.c_str());
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(link->reconnect(200ms));
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 190ms);
  ::rmdir(dir.c_str());
}

TEST(SerialTransport, MissingDeviceSaysSoAndHowToCheck) {
  try {
    open_transport("serial:/dev/ttyACM_nmpcm_does_not_exist", LinkOptions{});
    FAIL() << "opened a device that does not exist";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kNotFound);
    const std::string msg = e.what();
    EXPECT_NE(msg.find("/dev/ttyACM_nmpcm_does_not_exist"), std::string::npos) << msg;
    EXPECT_NE(msg.find("plugged in"), std::string::npos) << msg;
  }
}

// EACCES -> the dialout / udev-rule hint. The tty node gets mode 000; root bypasses file
// permissions, so the open runs in a forked child that first drops to user "nobody"
// (uid/gid 65534) when the test runs as root; it reports kind and message through a pipe.
TEST(SerialTransport, PermissionDeniedGivesTheDialoutAndUdevHint) {
  FakeMcuPty mcu;  // a real tty node, owned by root
  ASSERT_TRUE(mcu.ok());
  const std::string path = mcu.slave_path();
  ASSERT_EQ(::chmod(path.c_str(), 0), 0);
  int pipe_fd[2];
  ASSERT_EQ(::pipe(pipe_fd), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::close(pipe_fd[0]);
    if (::geteuid() == 0 && (::setgid(65534) != 0 || ::setuid(65534) != 0)) _exit(3);
    std::string out = "none";
    try {
      open_serial(path, LinkOptions{});
    } catch (const LinkError& e) {
      out = std::to_string(static_cast<int>(e.kind())) + " " + e.what();
    } catch (...) {
      out = "other";
    }
    const ssize_t w = ::write(pipe_fd[1], out.data(), out.size());
    _exit(w == static_cast<ssize_t>(out.size()) ? 0 : 4);
  }
  ::close(pipe_fd[1]);
  std::string got;
  char buf[512];
  ssize_t n;
  while ((n = ::read(pipe_fd[0], buf, sizeof buf)) > 0) got.append(buf, static_cast<size_t>(n));
  ::close(pipe_fd[0]);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  if (WEXITSTATUS(status) == 3) GTEST_SKIP() << "cannot drop privileges here";
  ASSERT_EQ(got.rfind(std::to_string(static_cast<int>(LinkErrorKind::kPermission)) + " ", 0), 0u)
      << got;
  EXPECT_NE(got.find(path), std::string::npos) << got;
  EXPECT_NE(got.find("dialout"), std::string::npos) << got;
  EXPECT_NE(got.find("99-nmpcm-teensy.rules"), std::string::npos) << got;
}

TEST(SerialTransport, NonTtyPathIsRefused) {
  const std::string dir = testing::make_temp_dir();
  const std::string path = dir + "/plain_file";
  FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  std::fclose(f);
  try {
    open_serial(path, LinkOptions{});
    FAIL() << "a regular file is not a serial device";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kIo);
    EXPECT_NE(std::string(e.what()).find("not a serial device"), std::string::npos) << e.what();
  }
  ::unlink(path.c_str());
  ::rmdir(dir.c_str());
}

TEST(OpenTransport, UnknownSpecListsTheValidOnes) {
  try {
    open_transport("usb", LinkOptions{});
    FAIL();
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kBadSpec);
    const std::string msg = e.what();
    for (const char* s : {"emulated", "pty", "qemu", "serial:"}) {
      EXPECT_NE(msg.find(s), std::string::npos) << msg;
    }
  }
  EXPECT_THROW(open_transport("serial:", LinkOptions{}), LinkError);
}

}  // namespace
}  // namespace nmpcm::link
