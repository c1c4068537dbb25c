// Dotted key paths into JSON documents: `disturbances.gusts[0].force_N[1]`.
// The campaign names scenario keys and report.json figures this way.
#pragma once

#include <nlohmann/json.hpp>

#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

namespace nmpcm::campaign {

// One step of a path: an object key or an array index.
using PathStep = std::variant<std::string, size_t>;

// Splits a path into steps; throws std::invalid_argument naming the path when malformed.
std::vector<PathStep> parse_path(const std::string& path);

// The value at path, or nullptr when any step is absent.
const nlohmann::json* json_at(const nlohmann::json& root, const std::string& path);

// Sets the value at path. Missing object keys are created (objects on the way);
// an array index must exist. Throws std::invalid_argument saying which step failed.
void json_set(nlohmann::json& root, const std::string& path, const nlohmann::json& value);

}  // namespace nmpcm::campaign
