// The run report: every figure of a session computed from what the log holds,
// so `nmpcm-rig replay LOG --report` gives the same numbers as the run.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nmpcm/rig/recorder.hpp"

namespace nmpcm::rig {

// report.json content (keys: docs/rig.md) from a log's events.
nlohmann::json compute_report(const RunLog& log);

// report.md: the same figures for a human.
std::string report_markdown(const nlohmann::json& report);

// Writes dir/report.json and dir/report.md; throws LogError if it cannot.
void write_report(const std::string& dir, const nlohmann::json& report);

// Writes one CSV per channel of the log into dir (manifest as manifest.json);
// returns the files written. Throws LogError.
std::vector<std::string> export_csv(const RunLog& log, const std::string& dir);

}  // namespace nmpcm::rig

namespace nmpcm::rig {

// docs/results.md: the comparison table of several runs of one scenario (one
// report.json each, in the order given), the paper's published rows beside
// them, and the goals of the rig issue checked against our numbers.
// `command` is the command line that produced the runs (quoted in the page).
std::string comparison_markdown(const std::vector<nlohmann::json>& reports,
                                const std::string& command);

}  // namespace nmpcm::rig

namespace nmpcm::rig {

// `nmpcm-rig report RUN...`: for each run (folder or log) its CSV export and
// recomputed report.json under out/runs/<label>/, then the plots (one PNG per
// figure, runs overlaid) and report.html drawn by host/rig/plot/nmpcm_report.py
// with Debian's /usr/bin/python3 + matplotlib, and out/report.md (metrics of
// every run, links to the plots). Returns the files written. Throws LogError.
// The script: $NMPCM_REPORT_SCRIPT, else the source tree's (compiled in).
std::vector<std::string> make_report(const std::vector<std::string>& runs, const std::string& out);

}  // namespace nmpcm::rig
