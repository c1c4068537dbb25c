// nmpcm-gust-bound: the gust-rejection limit of the paper's model and bounds (gust_bound.hpp)
// as a markdown table: per gust (magnitude, direction, wind, detection delay) the smallest
// largest deviation any controller can reach over the gust and after_s after it, and the
// shortest time back within the radius after the gust's end (a bisection: slow for 45 deg
// and for an unknown end; --no-settling skips it).
//   nmpcm-gust-bound [--forces 2,4,6,8] [--angles 0,45] [--winds 0,1] [--delays 0,1]
//                    [--ends known,unknown] [--duration 1] [--after 3] [--radius 0.05]
//                    [--cap METRES] [--resolution 0.01] [--no-settling]
//                    [--trajectory PREFIX] [--verbose] [--help]
// ends: known = the whole profile known from the detection on; unknown = the end not known
// in advance (the same inputs as for a gust that never ends, until the end is detected).
// --cap: the settling bisection keeps every branch's deviation <= METRES over the whole run
// (default: no cap; with an unknown end the gust that never ends is then unconstrained).
// --trajectory PREFIX: each optimum's first branch (the gust that ends) as CSV, one row per
// control period (t, the 12 states, the 4 inputs held from t), to
// PREFIX-<force>N-<direction>deg-wind<wind>-delay<periods>-<end>.csv.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "nmpcm/ipopt/gust_bound.hpp"

namespace {

std::vector<double> parse_list(const char* s) {
  std::vector<double> v;
  std::string cur;
  for (const char* p = s;; ++p) {
    if (*p == ',' || *p == '\0') {
      if (!cur.empty()) v.push_back(std::atof(cur.c_str()));
      cur.clear();
      if (*p == '\0') break;
    } else {
      cur += *p;
    }
  }
  return v;
}

constexpr const char* kUsage =
    "usage: nmpcm-gust-bound [--forces 2,4,6,8] [--angles 0,45] [--winds 0,1]\n"
    "                        [--delays 0,1] [--ends known,unknown] [--duration 1]\n"
    "                        [--after 3] [--radius 0.05] [--cap METRES] [--resolution 0.01]\n"
    "                        [--no-settling] [--trajectory PREFIX] [--verbose] [--help]\n"
    "A markdown table of the gust-rejection limit of the paper's model (host/ipopt\n"
    "gust_bound.hpp): per gust the smallest largest deviation [m] any controller can reach,\n"
    "and the shortest time back within --radius after the gust's end [s] (a bisection to\n"
    "--resolution, every branch's deviation within --cap; default no cap).\n"
    "  --ends known,unknown  unknown: the end not known in advance (a second branch where\n"
    "                        the gust never ends shares the inputs until the end is detected)\n"
    "  --no-settling         skip the bisection (\"-\" in the last column)\n"
    "  --trajectory PREFIX   each min-max optimum's first branch as CSV, to\n"
    "                        PREFIX-<force>N-<direction>deg-wind<wind>-delay<periods>-<end>.csv\n"
    "  --verbose             every settling solve to stderr (T, IPOPT status, iterations,\n"
    "                        deviation after end + T, deviation over the run)\n"
    "Last column: \"infeasible\" (the cap is below the min-max deviation, or IPOPT found it\n"
    "locally infeasible), \"> after\" (not back by\n"
    "the horizon's end), \"(not converged)\"; \"(k of n solves not converged)\" marks a figure\n"
    "whose bisection took k failed solves as infeasible. Exit 1 if any solve did not converge.\n";

int usage() {
  std::fputs(kUsage, stderr);
  return 2;
}

// The settling column of one row.
std::string settling_cell(const nmpcm::ipopt::SettlingBound& b, double after) {
  using Outcome = nmpcm::ipopt::SettlingBound::Outcome;
  char buf[96];
  switch (b.outcome) {
    case Outcome::kSettled:
      std::snprintf(buf, sizeof buf, "%.2f", b.settling_s);
      break;
    case Outcome::kNotBack:
      std::snprintf(buf, sizeof buf, "> %.2f", after);
      break;
    case Outcome::kInfeasible:
      return "infeasible";
    case Outcome::kNotConverged:
      std::snprintf(buf, sizeof buf, "(not converged, status %d)", b.status_at_after);
      return buf;
  }
  std::string cell = buf;
  if (b.not_converged > 0) {
    std::snprintf(buf, sizeof buf, " (%d of %d solves not converged)", b.not_converged, b.solves);
    cell += buf;
  }
  return cell;
}

// The first branch of r as CSV; false (and a message) if the file cannot be written.
bool write_trajectory(const std::string& path, const nmpcm::ipopt::GustBoundSettings& s,
                      const nmpcm::ipopt::GustBoundResult& r) {
  FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    std::fprintf(stderr, "nmpcm-gust-bound: cannot write %s\n", path.c_str());
    return false;
  }
  std::fprintf(f, "t_s,x,y,z,phi,theta,psi,vx,vy,vz,phid,thetad,psid,u1_N,u2_Nm,u3_Nm,u4_Nm\n");
  for (int k = 0; k <= r.intervals; ++k) {
    std::fprintf(f, "%.3f", k * s.ts_s);
    for (int i = 0; i < 12; ++i) std::fprintf(f, ",%.9g", r.states[k * 12 + i]);
    for (int i = 0; i < 4; ++i) {
      if (k < r.intervals)
        std::fprintf(f, ",%.9g", r.inputs[k * 4 + i]);
      else
        std::fprintf(f, ",");
    }
    std::fprintf(f, "\n");
  }
  const bool ok = std::fclose(f) == 0;
  if (!ok) std::fprintf(stderr, "nmpcm-gust-bound: cannot write %s\n", path.c_str());
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<double> forces{2, 4, 6, 8}, angles{0, 45}, winds{0, 1}, delays{0, 1};
  double duration = 1.0, after = 3.0, radius = 0.05, resolution = 0.01;
  double cap = std::numeric_limits<double>::infinity();
  bool settling = true, verbose = false;
  std::string trajectory;               // file prefix, empty: none
  std::vector<bool> ends{false, true};  // end_unknown
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has = i + 1 < argc;
    if (a == "--forces" && has) {
      forces = parse_list(argv[++i]);
    } else if (a == "--angles" && has) {
      angles = parse_list(argv[++i]);
    } else if (a == "--winds" && has) {
      winds = parse_list(argv[++i]);
    } else if (a == "--delays" && has) {
      delays = parse_list(argv[++i]);
    } else if (a == "--ends" && has) {
      const std::string v = argv[++i];
      ends.clear();
      if (v.find("known") == 0 || v.find(",known") != std::string::npos) ends.push_back(false);
      if (v.find("unknown") != std::string::npos) ends.push_back(true);
      if (ends.empty()) return usage();
    } else if (a == "--duration" && has) {
      duration = std::atof(argv[++i]);
    } else if (a == "--after" && has) {
      after = std::atof(argv[++i]);
    } else if (a == "--radius" && has) {
      radius = std::atof(argv[++i]);
    } else if (a == "--cap" && has) {
      cap = std::atof(argv[++i]);
      if (!(cap > 0)) return usage();
    } else if (a == "--resolution" && has) {
      resolution = std::atof(argv[++i]);
      if (!(resolution > 0)) return usage();
    } else if (a == "--help") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--trajectory" && has) {
      trajectory = argv[++i];
    } else if (a == "--verbose") {
      verbose = true;
    } else if (a == "--no-settling") {
      settling = false;
    } else {
      return usage();
    }
  }
  char cap_name[32] = "none";
  if (std::isfinite(cap)) std::snprintf(cap_name, sizeof cap_name, "%.2f", cap);
  std::printf(
      "| gust [N] | direction [deg] | wind +x [N] | detection delay [periods] | end | min max "
      "deviation [m] | deviation cap [m] | min time back within %.0f cm after the end [s] |\n",
      radius * 100);
  std::printf("|---|---|---|---|---|---|---|---|\n");
  int failures = 0;
  for (double f : forces) {
    for (double ang : angles) {
      for (double wind : winds) {
        for (double d : delays) {
          for (bool unknown : ends) {
            nmpcm::ipopt::GustBoundSettings s;
            s.end_unknown = unknown;
            const double th = ang * M_PI / 180.0;
            s.gust_N[0] = f * std::cos(th);
            s.gust_N[1] = f * std::sin(th);
            s.gust_N[2] = 0;
            s.wind_N[0] = wind;
            s.gust_duration_s = duration;
            s.after_s = after;
            s.delay_periods = static_cast<int>(d);
            const nmpcm::ipopt::GustBoundResult r = nmpcm::ipopt::solve_gust_bound(s);
            if (!r.converged) ++failures;
            if (!trajectory.empty()) {
              char name[128];
              std::snprintf(name, sizeof name, "-%gN-%gdeg-wind%g-delay%d-%s.csv", f, ang, wind,
                            s.delay_periods, unknown ? "unknown" : "known");
              if (!write_trajectory(trajectory + name, s, r)) ++failures;
            }
            std::string back = "-";
            if (settling) {
              nmpcm::ipopt::GustBoundSettings q = s;
              q.max_dev_cap_m = cap;
              const nmpcm::ipopt::SettlingBound b =
                  nmpcm::ipopt::settling_bound(q, radius, resolution, &r);
              if (b.outcome == nmpcm::ipopt::SettlingBound::Outcome::kNotConverged ||
                  b.not_converged > 0)
                ++failures;
              back = settling_cell(b, after);
              if (verbose)
                for (const auto& v : b.log)
                  std::fprintf(stderr,
                               "%gN %gdeg: T %.4f status %d iterations %d dev %.4f run %.4f\n", f,
                               ang, v.T, v.status, v.iterations, v.max_dev_m, v.max_dev_run_m);
            }
            std::printf("| %.1f | %.0f | %.1f | %d | %s | %.3f%s | %s | %s |\n", f, ang, wind,
                        s.delay_periods, unknown ? "unknown" : "known", r.max_dev_m,
                        r.converged ? "" : " (not converged)", settling ? cap_name : "-",
                        back.c_str());
            std::fflush(stdout);
          }
        }
      }
    }
  }
  return failures == 0 ? 0 : 1;
}
