#include <cmath>
#include <cstdlib>
#include <sstream>

#include "nmpcm/faults/fault_layer.hpp"

namespace nmpcm::faults {
namespace {

std::string trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

[[noreturn]] void bad(const std::string& token, const std::string& why) {
  throw FaultSpecError("fault spec: bad token '" + token + "': " + why + " (" + fault_spec_help() +
                       ")");
}

// A finite number that is the whole of text.
bool parse_number(const std::string& text, double* out) {
  if (text.empty()) return false;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (end == text.c_str() || *end != '\0' || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

double probability(const std::string& token, const std::string& text) {
  double p = 0.0;
  if (!parse_number(text, &p)) bad(token, "'" + text + "' is not a number");
  if (p < 0.0 || p > 1.0) bad(token, "a probability must be in [0, 1]");
  return p;
}

double non_negative(const std::string& token, const std::string& text, const char* what) {
  double v = 0.0;
  if (!parse_number(text, &v)) bad(token, "'" + text + "' is not a number");
  if (v < 0.0) bad(token, std::string(what) + " must be >= 0");
  return v;
}

}  // namespace

const char* direction_name(Direction d) {
  return d == Direction::kUp ? "up" : "down";
}

const char* fault_kind_name(FaultEvent::Kind k) {
  switch (k) {
    case FaultEvent::Kind::kDrop:
      return "drop";
    case FaultEvent::Kind::kCorrupt:
      return "corrupt";
    case FaultEvent::Kind::kDup:
      return "dup";
    case FaultEvent::Kind::kBurst:
      return "burst";
    case FaultEvent::Kind::kDisconnect:
      return "disconnect";
    case FaultEvent::Kind::kMcuReset:
      return "mcu-reset";
  }
  return "?";
}

std::string fault_spec_help() {
  return "faults: drop:P, corrupt:P, dup:P (per frame), delay:MEAN_US[±JITTER_US] (or +-), "
         "burst:LEN@P (P per byte), each optionally prefixed up. or down.; "
         "disconnect-at:SECONDS, mcu-reset-at:SECONDS, seed:N";
}

FaultSpec parse_fault_spec(const std::string& text) {
  FaultSpec spec;
  spec.text = text;
  std::vector<std::string> seen;
  std::stringstream in(text);
  std::string raw;
  while (std::getline(in, raw, ',')) {
    const std::string token = trim(raw);
    if (token.empty()) {
      if (trim(text).empty()) break;
      bad(raw, "empty entry (two commas, or a trailing comma?)");
    }
    const size_t colon = token.find(':');
    if (colon == std::string::npos) bad(token, "expected NAME:VALUE");
    std::string name = token.substr(0, colon);
    const std::string value = trim(token.substr(colon + 1));
    // Direction prefix.
    bool dirs[kDirections] = {true, true};
    std::string bare = name;
    if (name.rfind("up.", 0) == 0) {
      bare = name.substr(3);
      dirs[1] = false;
    } else if (name.rfind("down.", 0) == 0) {
      bare = name.substr(5);
      dirs[0] = false;
    }
    const bool frame_fault =
        bare == "drop" || bare == "corrupt" || bare == "dup" || bare == "delay" || bare == "burst";
    const bool link_event = bare == "disconnect-at" || bare == "mcu-reset-at" || bare == "seed";
    if (!frame_fault && !link_event) bad(token, "unknown fault '" + bare + "'");
    if (link_event && bare != name) bad(token, "'" + bare + "' has no direction");
    for (int d = 0; d < kDirections; ++d) {
      if (!dirs[d] || (link_event && d > 0)) continue;
      const std::string key =
          frame_fault ? std::string(direction_name(static_cast<Direction>(d))) + "." + bare : bare;
      for (const auto& k : seen) {
        if (k == key) bad(token, "'" + key + "' given twice");
      }
      seen.push_back(key);
    }
    auto each = [&](auto fn) {
      for (int d = 0; d < kDirections; ++d) {
        if (dirs[d]) fn(spec.dir[d]);
      }
    };
    if (bare == "drop") {
      const double p = probability(token, value);
      each([&](DirectionFaults& f) { f.drop = p; });
    } else if (bare == "corrupt") {
      const double p = probability(token, value);
      each([&](DirectionFaults& f) { f.corrupt = p; });
    } else if (bare == "dup") {
      const double p = probability(token, value);
      each([&](DirectionFaults& f) { f.dup = p; });
    } else if (bare == "delay") {
      std::string mean = value;
      std::string jitter = "0";
      for (const char* sep : {"\xC2\xB1", "+-", "+/-"}) {  // "±" in UTF-8
        const size_t at = value.find(sep);
        if (at != std::string::npos) {
          mean = trim(value.substr(0, at));
          jitter = trim(value.substr(at + std::string(sep).size()));
          break;
        }
      }
      const double m = non_negative(token, mean, "the mean delay");
      const double j = non_negative(token, jitter, "the jitter");
      each([&](DirectionFaults& f) {
        f.delay_mean_us = m;
        f.delay_jitter_us = j;
      });
    } else if (bare == "burst") {
      const size_t at = value.find('@');
      if (at == std::string::npos) bad(token, "expected burst:LEN@P");
      double len = 0.0;
      if (!parse_number(trim(value.substr(0, at)), &len) || len < 1.0 || len > 65535.0 ||
          std::floor(len) != len) {
        bad(token, "the burst length must be a whole number of bytes in [1, 65535]");
      }
      const double p = probability(token, trim(value.substr(at + 1)));
      each([&](DirectionFaults& f) {
        f.burst_len = static_cast<uint32_t>(len);
        f.burst_p = p;
      });
    } else if (bare == "disconnect-at" || bare == "mcu-reset-at" || bare == "seed") {
      if (bare == "seed") {
        char* end = nullptr;
        const unsigned long long s = std::strtoull(value.c_str(), &end, 10);
        if (value.empty() || *end != '\0' || value[0] == '-')
          bad(token, "seed must be an integer >= 0");
        spec.seed = s;
        spec.seed_given = true;
      } else {
        const double t = non_negative(token, value, "the time");
        (bare == "disconnect-at" ? spec.disconnect_at_s : spec.mcu_reset_at_s) = t;
      }
    } else {
      bad(token, "unknown fault '" + bare + "'");
    }
  }
  return spec;
}

}  // namespace nmpcm::faults
