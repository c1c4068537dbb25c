// `nmpcm-rig list-scenarios`: the scenario files, a table or JSON lines.
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <ostream>

#include "commands.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::cli {

namespace {

class ListScenariosCommand final : public Command {
 public:
  explicit ListScenariosCommand(CLI::App& app) {
    sub = app.add_subcommand("list-scenarios",
                             "List the scenario files (" + sim::scenario_dir() + ")");
    sub->add_flag("--json", json_, "One JSON object per scenario instead of a table");
  }

  int run(std::ostream& out, std::ostream& err) override {
    try {
      const auto names_found = sim::list_scenarios();
      if (names_found.empty()) {
        err << "nmpcm-rig list-scenarios: no scenario files in " << sim::scenario_dir() << "\n";
        return 1;
      }
      size_t w = 4;
      for (const auto& n : names_found) w = std::max(w, n.size());
      if (!json_) out << "scenarios in " << sim::scenario_dir() << ":\n";
      for (const auto& n : names_found) print_one(out, n, w);
      return 0;
    } catch (const std::exception& e) {
      err << "nmpcm-rig list-scenarios: error: " << e.what() << "\n";
      return 1;
    }
  }

 private:
  void print_one(std::ostream& out, const std::string& n, size_t w) const {
    std::string desc, problem;
    double duration = 0;
    try {
      const sim::Scenario s = sim::load_scenario(n);
      desc = s.description;
      duration = s.duration_s;
    } catch (const std::exception& e) {
      problem = e.what();
    }
    if (json_) {
      nlohmann::json j = {{"name", n}, {"duration_s", duration}, {"description", desc}};
      if (!problem.empty()) j["error"] = problem;
      out << j.dump() << "\n";
      return;
    }
    char b[32];
    std::snprintf(b, sizeof(b), "%6.1f s", duration);
    out << "  " << n << std::string(w - n.size() + 2, ' ')
        << (problem.empty() ? std::string(b) + "  " + desc : "(invalid: " + problem + ")") << "\n";
  }

  bool json_ = false;
};

}  // namespace

std::unique_ptr<Command> add_list_scenarios_command(CLI::App& app) {
  return std::make_unique<ListScenariosCommand>(app);
}

}  // namespace nmpcm::cli
