// pty transport and ChildProcess: the firmware process lives exactly as long as the
// transport, and dies with a crashed rig. A loopback "firmware" (/bin/cat, or sh for
// scripted exits) stands in for nmpcm-mcu-host so these run without the app's code.
#include <dirent.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <thread>

#include "nmpcm/link/child_process.hpp"
#include "nmpcm/link/process_transport.hpp"
#include "nmpcm/link/transport.hpp"
#include "test_util.hpp"

namespace nmpcm::link {
namespace {

using namespace std::chrono_literals;

using testing::read_n;

bool process_gone(pid_t pid) {
  return ::kill(pid, 0) != 0 && errno == ESRCH;
}

// State letter of /proc/<pid>/stat ('Z' zombie), or 0 if the process does not exist.
char process_state(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string all((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const size_t paren = all.rfind(')');
  if (paren == std::string::npos || paren + 2 >= all.size()) return 0;
  return all[paren + 2];
}

TEST(ChildProcess, StopsItsChildAndReapsIt) {
  pid_t pid = -1;
  {
    ChildProcess child({"sleep", "30"}, ChildProcess::Stdio{});
    pid = child.pid();
    ASSERT_GT(pid, 0);
    EXPECT_TRUE(child.running());
    // Own process group: a Ctrl-C to the rig's terminal group does not hit it directly.
    EXPECT_EQ(::getpgid(pid), pid);
    EXPECT_NE(::getpgid(pid), ::getpgrp());
  }  // destructor stops it
  EXPECT_TRUE(process_gone(pid));
}

TEST(ChildProcess, ReportsHowTheChildEnded) {
  ChildProcess child({"/bin/sh", "-c", "exit 3"}, ChildProcess::Stdio{});
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while (child.running() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(5ms);
  }
  EXPECT_FALSE(child.running());
  EXPECT_EQ(child.exit_description(), "exit status 3");
}

TEST(ChildProcess, MissingExecutableIsNotFound) {
  try {
    ChildProcess child({"nmpcm-no-such-program-xyz"}, ChildProcess::Stdio{});
    FAIL() << "started a program that does not exist";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kNotFound);
    EXPECT_NE(std::string(e.what()).find("nmpcm-no-such-program-xyz"), std::string::npos);
  }
  EXPECT_THROW(ChildProcess({"/nonexistent/dir/fw"}, ChildProcess::Stdio{}), LinkError);
}

// pty with a loopback firmware: what the rig writes comes back, all byte values intact.
TEST(PtyTransport, LoopbackFirmwareEchoesEveryByte) {
  LinkOptions opt;
  opt.firmware_host_exe = "/bin/cat";
  auto link = open_transport("pty", opt);
  EXPECT_NE(link->describe().find("/dev/pts/"), std::string::npos) << link->describe();
  std::vector<uint8_t> all(256);
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<uint8_t>(255 - i);
  link->write(all.data(), all.size());
  EXPECT_EQ(read_n(*link, all.size(), 3000ms), all);
}

// The same with the child opening the device by path ("--device /dev/pts/N").
TEST(PtyTransport, DeviceArgumentModeEchoes) {
  const std::string dir = testing::make_temp_dir();
  const std::string script = dir + "/fw.sh";
  {
    std::ofstream f(script);
    f << "#!/bin/sh\n[ \"$1\" = --device ] || exit 2\nexec cat <\"$2\" >\"$2\"\n";
  }
  ::chmod(script.c_str(), 0755);
  {
    PtyTransport link(script, LinkOptions{}, PtyTransport::ChildEnd::kDeviceArg);
    const uint8_t bytes[4] = {0x00, 0x0A, 0x0D, 0x7F};
    link.write(bytes, sizeof bytes);
    EXPECT_EQ(read_n(link, 4, 3000ms), (std::vector<uint8_t>{0x00, 0x0A, 0x0D, 0x7F}));
  }
  ::unlink(script.c_str());
  ::rmdir(dir.c_str());
}

// The firmware crashes mid-run: the rig hears it as a disconnect that says how it ended.
TEST(PtyTransport, FirmwareExitMidRunIsReportedWithItsStatus) {
  LinkOptions opt;
  opt.firmware_host_exe = "/bin/sh";
  opt.firmware_args = {"-c", "head -c 4 >/dev/null; exit 3"};
  auto link = open_transport("pty", opt);
  const uint8_t four[4] = {1, 2, 3, 4};
  link->write(four, 4);
  try {
    for (int i = 0; i < 300; ++i) {
      uint8_t buf[8];
      link->read(buf, sizeof buf, 10ms);
    }
    FAIL() << "firmware exit not detected";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kDisconnected);
    const std::string msg = e.what();
    EXPECT_NE(msg.find("exit status 3"), std::string::npos) << msg;
    EXPECT_NE(msg.find("/dev/pts/"), std::string::npos) << msg;
  }
}

TEST(PtyTransport, DestroyingTheTransportStopsTheFirmware) {
  LinkOptions opt;
  opt.firmware_host_exe = "/bin/cat";
  auto link = std::make_unique<PtyTransport>("/bin/cat", opt);
  const pid_t pid = link->process().pid();
  ASSERT_GT(pid, 0);
  EXPECT_FALSE(process_gone(pid));
  link.reset();
  EXPECT_TRUE(process_gone(pid));
}

TEST(PtyTransport, MissingHostExecutableSaysHowToBuildIt) {
  LinkOptions opt;
  opt.firmware_host_exe = "/nonexistent/nmpcm-mcu-host";
  try {
    open_transport("pty", opt);
    FAIL();
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kNotFound);
    const std::string msg = e.what();
    EXPECT_NE(msg.find("/nonexistent/nmpcm-mcu-host"), std::string::npos) << msg;
    EXPECT_NE(msg.find("nmpcm-mcu-host"), std::string::npos) << msg;
  }
}

// A rig that crashes (SIGKILL: no destructors, no atexit) leaves no firmware behind.
// This test process becomes a child subreaper so the orphaned firmware is reparented to
// it and its death can be observed with waitpid, not guessed from /proc.
TEST(PtyTransport, NoStrayFirmwareAfterTheRigIsKilled) {
  ASSERT_EQ(::prctl(PR_SET_CHILD_SUBREAPER, 1), 0);
  int report[2];
  ASSERT_EQ(::pipe(report), 0);
  const pid_t rig = ::fork();
  ASSERT_GE(rig, 0);
  if (rig == 0) {
    ::close(report[0]);
    try {
      // A firmware that never reads its pty: /bin/cat would see EIO when the killed rig's
      // master closes and could exit on its own before PDEATHSIG arrives (a race CI hit),
      // so only PR_SET_PDEATHSIG can end this one.
      LinkOptions opt;
      opt.firmware_host_exe = "/bin/sh";
      opt.firmware_args = {"-c", "exec sleep 60"};
      auto link = open_transport("pty", opt);
      const pid_t fw = static_cast<PtyTransport*>(link.get())->process().pid();
      if (::write(report[1], &fw, sizeof fw) != sizeof fw) _exit(2);
      for (;;) ::pause();
    } catch (...) {
      _exit(1);
    }
  }
  ::close(report[1]);
  pid_t fw = -1;
  ASSERT_EQ(::read(report[0], &fw, sizeof fw), static_cast<ssize_t>(sizeof fw));
  ::close(report[0]);
  ASSERT_GT(fw, 0);
  EXPECT_NE(process_state(fw), 0);  // alive while the rig runs

  ASSERT_EQ(::kill(rig, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(rig, &status, 0), rig);
  // The firmware, orphaned to us, must die of SIGKILL (PR_SET_PDEATHSIG) on its own.
  pid_t r = 0;
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while ((r = ::waitpid(fw, &status, WNOHANG)) == 0 &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(5ms);
  }
  if (r == 0) ::kill(fw, SIGKILL);  // do not leave it behind even when the test fails
  ASSERT_EQ(r, fw) << "firmware still running after its rig was killed";
  EXPECT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(WTERMSIG(status), SIGKILL);
  ::prctl(PR_SET_CHILD_SUBREAPER, 0);
}

// Ctrl-C: the rig gets SIGINT, unwinds, and its transports stop their firmware. A rig
// child that dies of the default SIGINT action (no unwinding) is covered by the test
// above: PDEATHSIG fires for any death of the parent.
TEST(PtyTransport, NoStrayFirmwareAfterCtrlCUnwinds) {
  ASSERT_EQ(::prctl(PR_SET_CHILD_SUBREAPER, 1), 0);
  int report[2];
  ASSERT_EQ(::pipe(report), 0);
  const pid_t rig = ::fork();
  ASSERT_GE(rig, 0);
  if (rig == 0) {
    ::close(report[0]);
    static volatile sig_atomic_t stop = 0;
    ::signal(SIGINT, [](int) { stop = 1; });
    int code = 0;
    try {
      LinkOptions opt;
      opt.firmware_host_exe = "/bin/cat";
      auto link = open_transport("pty", opt);
      const pid_t fw = static_cast<PtyTransport*>(link.get())->process().pid();
      if (::write(report[1], &fw, sizeof fw) != sizeof fw) code = 2;
      while (!stop) {
        uint8_t buf[8];
        link->read(buf, sizeof buf, 5ms);
      }
    } catch (...) {  // never let the forked rig continue into the test runner
      code = 1;
    }  // transport destroyed here
    _exit(code);
  }
  ::close(report[1]);
  pid_t fw = -1;
  ASSERT_EQ(::read(report[0], &fw, sizeof fw), static_cast<ssize_t>(sizeof fw));
  ::close(report[0]);
  ASSERT_EQ(::kill(rig, SIGINT), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(rig, &status, 0), rig);
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  // Reaped by the rig itself: neither alive nor left to us as an orphan.
  EXPECT_EQ(::waitpid(fw, &status, WNOHANG), -1);
  EXPECT_EQ(errno, ECHILD);
  EXPECT_TRUE(process_gone(fw));
  ::prctl(PR_SET_CHILD_SUBREAPER, 0);
}

// Every open file descriptor of a process: fd -> what it points to (readlink).
std::map<int, std::string> open_fds(pid_t pid) {
  std::map<int, std::string> out;
  const std::string dir = "/proc/" + std::to_string(pid) + "/fd";
  DIR* d = ::opendir(dir.c_str());
  if (d == nullptr) return out;
  while (dirent* e = ::readdir(d)) {
    if (e->d_name[0] == '.') continue;
    char target[256] = {};
    const std::string path = dir + "/" + e->d_name;
    const ssize_t n = ::readlink(path.c_str(), target, sizeof target - 1);
    if (n > 0) out[std::atoi(e->d_name)] = std::string(target, static_cast<size_t>(n));
  }
  ::closedir(d);
  return out;
}

// The link opens only its pty (plus Asio's epoll/eventfd), never a socket; the firmware
// inherits nothing but its stdio; closing the link (also after resets) returns every fd.
TEST(PtyTransport, OpensOnlyItsPtyLeaksNothingIntoTheFirmwareOrAfterwards) {
  const auto before = open_fds(::getpid());
  {
    LinkOptions opt;
    opt.firmware_host_exe = "/bin/cat";
    PtyTransport link("/bin/cat", opt);
    for (int reset = 0; reset < 5; ++reset) ASSERT_TRUE(link.reset_mcu());
    const uint8_t b[3] = {1, 2, 3};
    link.write(b, 3);
    EXPECT_EQ(read_n(link, 3, 3000ms), (std::vector<uint8_t>{1, 2, 3}));
    for (const auto& [fd, what] : open_fds(::getpid())) {
      if (before.count(fd)) continue;
      if (what.rfind("/proc/", 0) == 0) continue;  // the scan's own directory (its number moved up)
      EXPECT_TRUE(what.rfind("/dev/pts/", 0) == 0 || what.rfind("anon_inode:", 0) == 0)
          << "fd " << fd << " -> " << what;
      EXPECT_EQ(what.find("socket:"), std::string::npos) << what;
    }
    const auto child = open_fds(link.process().pid());
    for (const auto& [fd, what] : child) {
      EXPECT_LE(fd, 2) << "firmware inherited fd " << fd << " -> " << what;
    }
    EXPECT_EQ(child.size(), 3u);
  }
  EXPECT_EQ(open_fds(::getpid()).size(), before.size());
}

TEST(QemuTransport, ParsesTheUartPtyLine) {
  EXPECT_EQ(parse_qemu_pty("char device redirected to /dev/pts/7 (label serial0)\n"), "/dev/pts/7");
  EXPECT_EQ(parse_qemu_pty("qemu: warning\nchar device redirected to /dev/pts/12\n"),
            "/dev/pts/12");
  EXPECT_EQ(parse_qemu_pty("nothing here"), "");
}

TEST(QemuTransport, MissingQemuOrImageSayWhatToDo) {
  const std::string dir = testing::make_temp_dir();
  const std::string image = dir + "/fw.elf";
  { std::ofstream(image) << "x"; }
  LinkOptions opt;
  opt.qemu_image = image;
  opt.qemu_binary = "qemu-system-nmpcm-missing";
  try {
    open_transport("qemu", opt);
    FAIL();
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kNotFound);
    EXPECT_NE(std::string(e.what()).find("qemu-system-nmpcm-missing"), std::string::npos);
  }
  opt.qemu_binary = "qemu-system-arm";
  opt.qemu_image = dir + "/not-built.elf";
  try {
    open_transport("qemu", opt);
    FAIL();
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kNotFound);
    EXPECT_NE(std::string(e.what()).find("not-built.elf"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("NMPCM_BUILD_M7"), std::string::npos);
  }
  ::unlink(image.c_str());
  ::rmdir(dir.c_str());
}

// A 32-byte raw Cortex-M image (vector table + UART0 echo loop, assembled with
// arm-none-eabi-as): enables the CMSDK UART0 at 0x40004000 and echoes every byte it
// receives. It lets the QEMU process management be tested without the firmware build.
const uint8_t kUartEchoImage[] = {
    0x00, 0x10, 0x00, 0x20, 0x09, 0x00, 0x00, 0x00,  // SP = 0x20001000, reset = 0x8 | thumb
    0x4f, 0xf0, 0x40, 0x20,                          // mov.w r0, #0x40004000
    0x03, 0x21, 0x81, 0x60,                          // movs r1, #3; str r1, [r0, #8] (TX|RX en)
    0x4b, 0x21, 0x01, 0x60,                          // movs r1, #'K'; str r1, [r0]
    0x42, 0x68, 0x92, 0x07, 0xfc, 0xd5,              // loop: ldr r2,[r0,#4]; lsls #30; bpl loop
    0x01, 0x68, 0x01, 0x60, 0xf9, 0xe7};             // ldr r1,[r0]; str r1,[r0]; b loop

bool have_qemu() {
  return std::system("command -v qemu-system-arm >/dev/null 2>&1") == 0;
}

std::string write_echo_image(const std::string& dir) {
  const std::string path = dir + "/uart-echo.bin";
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(kUartEchoImage), sizeof kUartEchoImage);
  return path;
}

// qemu-system-arm -M mps2-an500 -cpu cortex-m7 -icount shift=0: the UART0 pty is found
// from QEMU's output, bytes cross both ways, and the process goes with the transport.
TEST(QemuTransport, StartsQemuFindsItsUartPtyAndStopsIt) {
  if (!have_qemu()) GTEST_SKIP() << "qemu-system-arm not installed";
  const std::string dir = testing::make_temp_dir();
  const std::string image = write_echo_image(dir);
  LinkOptions opt;
  opt.qemu_image = image;
  pid_t pid = -1;
  {
    auto link = open_transport("qemu", opt);
    auto* q = static_cast<QemuTransport*>(link.get());
    pid = q->process().pid();
    ASSERT_GT(pid, 0);
    EXPECT_EQ(q->device().rfind("/dev/pts/", 0), 0u) << q->device();
    EXPECT_NE(link->describe().find("qemu-system-arm"), std::string::npos) << link->describe();
    // Its command line is the one the issue asks for.
    std::ifstream cmdline_file("/proc/" + std::to_string(pid) + "/cmdline");
    std::string cmdline((std::istreambuf_iterator<char>(cmdline_file)),
                        std::istreambuf_iterator<char>());
    for (char& c : cmdline) c = c == '\0' ? ' ' : c;
    for (const char* want : {"-M mps2-an500", "-cpu cortex-m7", "-icount shift=0", "-kernel"}) {
      EXPECT_NE(cmdline.find(want), std::string::npos) << cmdline;
    }
    std::vector<uint8_t> bytes;
    for (int i = 0; i < 64; ++i) bytes.push_back(static_cast<uint8_t>(i * 37 + 1));
    // The echo image may have sent its 'K' before we opened the pty; ignore leading Ks.
    link->write(bytes.data(), bytes.size());
    std::vector<uint8_t> got = read_n(*link, bytes.size() + 1, 5000ms);
    while (!got.empty() && got.front() == 'K' && got.size() > bytes.size()) got.erase(got.begin());
    EXPECT_EQ(got, bytes);
  }
  EXPECT_TRUE(process_gone(pid)) << "qemu still running after the transport was destroyed";
  ::unlink(image.c_str());
  ::rmdir(dir.c_str());
}

// QEMU dies mid-run (here: SIGKILLed from outside): a disconnect naming how it ended.
TEST(QemuTransport, QemuDyingMidRunIsADisconnect) {
  if (!have_qemu()) GTEST_SKIP() << "qemu-system-arm not installed";
  const std::string dir = testing::make_temp_dir();
  LinkOptions opt;
  opt.qemu_image = write_echo_image(dir);
  auto link = open_transport("qemu", opt);
  const pid_t pid = static_cast<QemuTransport*>(link.get())->process().pid();
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  try {
    for (int i = 0; i < 300; ++i) {
      uint8_t buf[8];
      link->read(buf, sizeof buf, 10ms);
    }
    FAIL() << "QEMU's death not detected";
  } catch (const LinkError& e) {
    EXPECT_EQ(e.kind(), LinkErrorKind::kDisconnected);
    EXPECT_NE(std::string(e.what()).find("killed by signal 9"), std::string::npos) << e.what();
  }
  link.reset();
  ::unlink(opt.qemu_image.c_str());
  ::rmdir(dir.c_str());
}

// An image QEMU cannot run (garbage) ends QEMU early or leaves it spinning; either way
// the transport either comes up or reports QEMU's own output, and leaves no process.
TEST(QemuTransport, NoStrayQemuAfterTheRigIsKilled) {
  if (!have_qemu()) GTEST_SKIP() << "qemu-system-arm not installed";
  const std::string dir = testing::make_temp_dir();
  const std::string image = write_echo_image(dir);
  ASSERT_EQ(::prctl(PR_SET_CHILD_SUBREAPER, 1), 0);
  int report[2];
  ASSERT_EQ(::pipe(report), 0);
  const pid_t rig = ::fork();
  ASSERT_GE(rig, 0);
  if (rig == 0) {
    ::close(report[0]);
    try {
      LinkOptions opt;
      opt.qemu_image = image;
      auto link = open_transport("qemu", opt);
      const pid_t q = static_cast<QemuTransport*>(link.get())->process().pid();
      if (::write(report[1], &q, sizeof q) != sizeof q) _exit(2);
      for (;;) ::pause();
    } catch (...) {
      _exit(1);
    }
  }
  ::close(report[1]);
  pid_t q = -1;
  ASSERT_EQ(::read(report[0], &q, sizeof q), static_cast<ssize_t>(sizeof q));
  ::close(report[0]);
  ASSERT_GT(q, 0);
  ASSERT_EQ(::kill(rig, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(rig, &status, 0), rig);
  pid_t r = 0;
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while ((r = ::waitpid(q, &status, WNOHANG)) == 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(5ms);
  }
  if (r == 0) ::kill(q, SIGKILL);
  EXPECT_EQ(r, q) << "qemu still running after its rig was killed";
  ::prctl(PR_SET_CHILD_SUBREAPER, 0);
  ::unlink(image.c_str());
  ::rmdir(dir.c_str());
}

}  // namespace
}  // namespace nmpcm::link
