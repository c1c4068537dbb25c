// --fault spec parsing: every name and unit, direction prefixes, errors naming the token.
#include <gtest/gtest.h>

#include "nmpcm/faults/fault_layer.hpp"

namespace nmpcm::faults {
namespace {

TEST(FaultSpec, TheDocumentedExampleParses) {
  const FaultSpec s = parse_fault_spec(
      "drop:0.01,corrupt:0.001,dup:0.001,delay:2000\xC2\xB1"
      "500,burst:8@0.001,disconnect-at:5.0,mcu-reset-at:3.0");
  for (const DirectionFaults& f : {s.up(), s.down()}) {
    EXPECT_DOUBLE_EQ(f.drop, 0.01);
    EXPECT_DOUBLE_EQ(f.corrupt, 0.001);
    EXPECT_DOUBLE_EQ(f.dup, 0.001);
    EXPECT_DOUBLE_EQ(f.delay_mean_us, 2000.0);
    EXPECT_DOUBLE_EQ(f.delay_jitter_us, 500.0);
    EXPECT_EQ(f.burst_len, 8u);
    EXPECT_DOUBLE_EQ(f.burst_p, 0.001);
  }
  EXPECT_DOUBLE_EQ(s.disconnect_at_s, 5.0);
  EXPECT_DOUBLE_EQ(s.mcu_reset_at_s, 3.0);
  EXPECT_FALSE(s.seed_given);
  EXPECT_FALSE(s.empty());
}

TEST(FaultSpec, DirectionPrefixesSeedAndAsciiJitter) {
  const FaultSpec s = parse_fault_spec(" down.drop:0.05 , up.delay:300+-100, seed:42, dup:0.5");
  EXPECT_DOUBLE_EQ(s.down().drop, 0.05);
  EXPECT_DOUBLE_EQ(s.up().drop, 0.0);
  EXPECT_DOUBLE_EQ(s.up().delay_mean_us, 300.0);
  EXPECT_DOUBLE_EQ(s.up().delay_jitter_us, 100.0);
  EXPECT_DOUBLE_EQ(s.down().delay_mean_us, 0.0);
  EXPECT_DOUBLE_EQ(s.up().dup, 0.5);
  EXPECT_DOUBLE_EQ(s.down().dup, 0.5);
  EXPECT_TRUE(s.seed_given);
  EXPECT_EQ(s.seed, 42u);
  EXPECT_DOUBLE_EQ(parse_fault_spec("delay:750").up().delay_jitter_us, 0.0);
  EXPECT_TRUE(parse_fault_spec("").empty());
  EXPECT_TRUE(parse_fault_spec("drop:0").empty());
}

// Each bad spec is refused with a message that quotes the offending token.
TEST(FaultSpec, ErrorsNameTheBadToken) {
  const struct {
    const char* spec;
    const char* token;
    const char* why;
  } cases[] = {
      {"drop:0.01,dorp:0.1", "dorp:0.1", "unknown fault"},
      {"drop:1.5", "drop:1.5", "[0, 1]"},
      {"corrupt:-0.1", "corrupt:-0.1", "[0, 1]"},
      {"dup:lots", "dup:lots", "not a number"},
      {"delay:2000\xC2\xB1-5", "delay:2000\xC2\xB1-5", ">= 0"},
      {"delay:fast", "delay:fast", "not a number"},
      {"burst:8", "burst:8", "LEN@P"},
      {"burst:0@0.1", "burst:0@0.1", "whole number"},
      {"burst:2.5@0.1", "burst:2.5@0.1", "whole number"},
      {"drop", "drop", "NAME:VALUE"},
      {"drop:0.1,down.drop:0.2", "down.drop:0.2", "twice"},
      {"up.disconnect-at:3", "up.disconnect-at:3", "no direction"},
      {"mcu-reset-at:-1", "mcu-reset-at:-1", ">= 0"},
      {"seed:-3", "seed:-3", "integer"},
      {"drop:0.1,,dup:0.1", "", "empty entry"},
      {"drop:nan", "drop:nan", "not a number"},
  };
  for (const auto& c : cases) {
    try {
      parse_fault_spec(c.spec);
      ADD_FAILURE() << "accepted '" << c.spec << "'";
    } catch (const FaultSpecError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("'" + std::string(c.token) + "'"), std::string::npos)
          << c.spec << " -> " << msg;
      EXPECT_NE(msg.find(c.why), std::string::npos) << c.spec << " -> " << msg;
    }
  }
}

TEST(FaultSpec, WithFaultsKeepsACleanLinkAndUsesTheRigSeed) {
  struct Null : link::Transport {
    void write(const uint8_t*, size_t) override {}
    size_t read(uint8_t*, size_t, std::chrono::microseconds) override { return 0; }
    std::string describe() const override { return "null"; }
  };
  auto* raw = new Null;
  auto same = with_faults(std::unique_ptr<link::Transport>(raw), "", 5);
  EXPECT_EQ(same.get(), raw);
  auto wrapped = with_faults(std::make_unique<Null>(), "drop:0.1", 77);
  auto* layer = dynamic_cast<FaultLayer*>(wrapped.get());
  ASSERT_NE(layer, nullptr);
  EXPECT_EQ(layer->spec().seed, 77u);
  EXPECT_NE(wrapped->describe().find("drop:0.1"), std::string::npos);
  auto seeded = with_faults(std::make_unique<Null>(), "drop:0.1,seed:3", 77);
  EXPECT_EQ(dynamic_cast<FaultLayer*>(seeded.get())->spec().seed, 3u);
}

}  // namespace
}  // namespace nmpcm::faults
