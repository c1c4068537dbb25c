// The physical limit of gust rejection: the smallest largest position deviation (and the
// shortest time back within a radius) ANY controller can reach against a horizontal gust, on
// the paper's model and its input bounds (U1 in [u1_min, u1_max], |U2..U4| <= torque_max),
// solved to convergence by IPOPT as one optimal control problem over the whole gust:
//
//   min  t  (+ a 1e-8 regularisation of the inputs about the trim)
//   s.t. x_0 = the trimmed hover in the wind (at the origin, yaw 0, at rest),
//        x_{k+1} = phi(x_k, u_k, d_k)  (the core's RK4 over one control period, inputs held),
//        d_k = (wind + gust(t_k)) / m  (gust(t) = force on [0, duration), zero after),
//        u_lo <= u_k <= u_hi,  u_k = trim for k < delay_periods (the gust not yet detected),
//        ||p_k||^2 <= t for every k in the scored window (p: position, the hover point at 0).
//
// The disturbance is known exactly (its whole profile) from t = delay_periods * ts_s on: the
// global optimum is a lower bound on what any causal controller can do with that detection
// delay. IPOPT returns a local optimum (the problem is nonconvex; started from the hover left
// alone): it bounds the limit from above. Mirror-image gusts, which share one limit, can land
// in different local optima (0.92 m at 0 deg, 0.84 m at 90 and 180 deg for 6 N).
// end_unknown: the controller cannot know when the gust will end; a second branch (the same
// gust lasting to the end of the horizon, scored alike) must use the same inputs until the
// end is detected (delay_periods after it). The max over both branches is then a lower bound
// for a causal controller that must also hold against a gust longer than the first.
// max_dev_cap_m: every branch's deviation over the whole run also stays <= the cap (rows of
// their own outside the scored window, an upper bound on t inside it).
// The settling figure is a bisection on T: the smallest T such that the deviation over
// [end + T, end + after_s] can be kept <= radius with the drone at rest at end + after_s, the
// deviation of every branch <= max_dev_cap_m meanwhile. With end_unknown only the first branch
// (the gust that ends) is scored and at rest at the end; the second must keep the cap with the
// same inputs until the end is detected: a controller that anticipates the end pays for it if
// the gust lasts. Without a cap the second branch constrains nothing: the known-end problem
// (solved as such).
//
// Host only: heap, exceptions (std::invalid_argument on bad settings).
#pragma once

#include <limits>
#include <vector>

#include "nmpcm/core/quad_model.hpp"

namespace nmpcm::ipopt {

struct GustBoundSettings {
  core::QuadModel<double>::Params model = core::QuadModel<double>::default_params();
  double ts_s = 0.02;            // control period (inputs piecewise constant)
  double gust_N[3] = {0, 6, 0};  // world force of the gust
  double gust_duration_s = 1.0;
  double wind_N[3] = {0, 0, 0};  // constant wind (the start is trimmed for it)
  double after_s = 3.0;          // horizon after the gust's end
  int delay_periods = 0;         // inputs held at the trim for the first periods
  // Scored window of the deviation: [score_from_s, gust end + after_s]; 0 = the whole run.
  double score_from_s = 0.0;
  bool rest_at_end = false;  // velocities, angles (but yaw) and rates zero at the end
  // The end not known in advance: a second branch where the same gust never ends, scored
  // alike, with the same inputs as the first until delay_periods after the gust's end.
  bool end_unknown = false;
  // Every branch's deviation over the whole run <= this; infinity: no cap.
  double max_dev_cap_m = std::numeric_limits<double>::infinity();
  // The epigraph (the score) on the first branch only: the second is held by the cap alone.
  bool score_first_branch_only = false;
  double tol = 1e-8;  // IPOPT "tol"
  int max_iterations = 3000;
  int print_level = 0;
};

struct GustBoundResult {
  bool converged = false;
  int status = 0;  // Ipopt::ApplicationReturnStatus
  int iterations = 0;
  // Largest position deviation over the scored window, every scored branch.
  double max_dev_m = 0;
  double max_dev_run_m = 0;  // largest position deviation over the whole run, every branch
  // Largest |roll| or |pitch| of the optimum, every branch. The min-max optimum is not unique
  // where the deviation is below its peak: a property of this solution, not of the limit.
  double max_tilt_rad = 0;
  double trim[4] = {};  // the hover input in the wind
  double x0[12] = {};   // the trimmed start
  int intervals = 0;
  std::vector<double> states;    // (intervals + 1) x 12, the first branch
  std::vector<double> inputs;    // intervals x 4, the first branch
  std::vector<double> solution;  // IPOPT's whole variable vector (every branch), for a start
};

// The trimmed hover in a constant world force wind_N (roll, pitch, U1 such that the
// accelerations vanish): x0 (12, at the origin, at rest) and u (4). False if no trim exists
// within the input bounds.
bool gust_trim(const core::QuadModel<double>::Params& model, const double wind_N[3], double x0[12],
               double u[4]);

// Solves the OCP above, from start (a previous result's solution of the same size) if given,
// else from the hover left alone. Throws std::invalid_argument on bad settings.
GustBoundResult solve_gust_bound(const GustBoundSettings& s,
                                 const std::vector<double>* start = nullptr);

// The bisection for the shortest time back within a radius (see above).
struct SettlingBound {
  enum class Outcome {
    kSettled,       // settling_s found (to the resolution)
    kNotBack,       // even T = after_s is not within the radius (IPOPT converged above it)
    kInfeasible,    // the cap is below the min-max deviation (IPOPT's optimum), or IPOPT
                    // found the constraints locally infeasible at T = after_s
    kNotConverged,  // T = after_s: IPOPT stopped without converging (no figure)
  };
  Outcome outcome = Outcome::kNotConverged;
  double settling_s = 0;    // kSettled: the smallest feasible T found; otherwise after_s
  int solves = 0;           // IPOPT runs of the bisection
  int not_converged = 0;    // of them stopped without converging (taken as infeasible T)
  int status_at_after = 0;  // Ipopt::ApplicationReturnStatus of the deciding solve
  struct Solve {
    double T;    // the settling time tried
    int status;  // Ipopt::ApplicationReturnStatus
    int iterations;
    double max_dev_m;      // the first branch over [end + T, end + after_s]
    double max_dev_run_m;  // every branch over the whole run
  };
  std::vector<Solve> log;  // every solve, in order
};

// The smallest T (to resolution_s) after the gust's end from which the deviation can stay
// <= radius_m up to end + after_s, the drone at rest there, every branch within
// s.max_dev_cap_m (known or unknown end, as s says). With a cap, the min-max optimum of s
// (solve_gust_bound with score_from_s 0, as min_max if given, else solved here) decides first
// whether the cap can be kept at all. Throws std::invalid_argument on bad settings.
SettlingBound settling_bound(const GustBoundSettings& s, double radius_m, double resolution_s,
                             const GustBoundResult* min_max = nullptr);

// settling_bound's figure: settling_s, or after_s (and *found false) when it is not kSettled.
double min_settling_s(const GustBoundSettings& s, double radius_m, double resolution_s,
                      bool* found = nullptr);

// The largest position deviation of the inputs of r applied to the model (the core's RK4 with
// sub_steps steps per period), over the scored window of s: the trajectory re-simulated
// independently of the optimiser's states.
double simulate_max_dev(const GustBoundSettings& s, const GustBoundResult& r, int sub_steps);

}  // namespace nmpcm::ipopt
