#include "nmpcm/campaign/json_path.hpp"

#include <cctype>

namespace nmpcm::campaign {

std::vector<PathStep> parse_path(const std::string& path) {
  std::vector<PathStep> steps;
  const auto bad = [&](const std::string& why) {
    return std::invalid_argument("bad key path '" + path + "': " + why);
  };
  size_t i = 0;
  if (path.empty()) throw bad("empty");
  while (i < path.size()) {
    if (path[i] == '[') {
      const size_t close = path.find(']', i);
      if (close == std::string::npos) throw bad("'[' without ']'");
      const std::string num = path.substr(i + 1, close - i - 1);
      if (num.empty()) throw bad("empty index");
      for (char c : num) {
        if (!std::isdigit(static_cast<unsigned char>(c)))
          throw bad("index '" + num + "' is not a whole number");
      }
      steps.emplace_back(static_cast<size_t>(std::stoull(num)));
      i = close + 1;
      if (i < path.size() && path[i] == '.') {
        ++i;
        if (i == path.size()) throw bad("ends with '.'");
      }
      continue;
    }
    size_t j = i;
    while (j < path.size() && path[j] != '.' && path[j] != '[') ++j;
    if (j == i) throw bad("empty key at position " + std::to_string(i));
    steps.emplace_back(path.substr(i, j - i));
    i = j;
    if (i < path.size() && path[i] == '.') {
      ++i;
      if (i == path.size()) throw bad("ends with '.'");
    }
  }
  return steps;
}

const nlohmann::json* json_at(const nlohmann::json& root, const std::string& path) {
  std::vector<PathStep> steps;
  try {
    steps = parse_path(path);
  } catch (const std::invalid_argument&) {
    return nullptr;
  }
  const nlohmann::json* at = &root;
  for (const auto& s : steps) {
    if (const auto* key = std::get_if<std::string>(&s)) {
      if (!at->is_object()) return nullptr;
      const auto it = at->find(*key);
      if (it == at->end()) return nullptr;
      at = &*it;
    } else {
      const size_t idx = std::get<size_t>(s);
      if (!at->is_array() || idx >= at->size()) return nullptr;
      at = &(*at)[idx];
    }
  }
  return at;
}

void json_set(nlohmann::json& root, const std::string& path, const nlohmann::json& value) {
  const std::vector<PathStep> steps = parse_path(path);
  nlohmann::json* at = &root;
  std::string done;  // the path walked so far, for messages
  for (const auto& s : steps) {
    if (const auto* key = std::get_if<std::string>(&s)) {
      if (at->is_null()) *at = nlohmann::json::object();
      if (!at->is_object()) {
        throw std::invalid_argument("key '" + path + "': '" +
                                    (done.empty() ? "(top level)" : done) + "' is not an object");
      }
      done += (done.empty() ? "" : ".") + *key;
      at = &(*at)[*key];
    } else {
      const size_t idx = std::get<size_t>(s);
      if (!at->is_array() || idx >= at->size()) {
        throw std::invalid_argument(
            "key '" + path + "': '" + done + "' has no element [" + std::to_string(idx) + "] (" +
            (at->is_array() ? std::to_string(at->size()) + " elements" : "not an array") + ")");
      }
      done += "[" + std::to_string(idx) + "]";
      at = &(*at)[idx];
    }
  }
  *at = value;
}

}  // namespace nmpcm::campaign
