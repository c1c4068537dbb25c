// A scenario's reference as trajectory segments (trajectory.hpp).
#include "nmpcm/sim/trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <utility>

#include "nmpcm/core/trajectory.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kAxes = core::kTrajAxes;
constexpr int kCoeffs = core::kTrajCoeffs;
// A held last point's segment: any length works (the evaluator holds it past the end).
constexpr uint64_t kHoldTailUs = 1000000;
// How far past a run's end a preview can look: 20 stages of the full-state layout's 0.1 s.
constexpr double kPreviewReach_s = 2.0;

// One segment in double, on absolute sim time [start_us, end_us).
struct Piece {
  uint64_t start_us = 0;
  uint64_t end_us = 0;
  uint8_t flags = 0;
  double c[kAxes][kCoeffs] = {};
};

double us_to_s(uint64_t u) {
  return static_cast<double>(u) * 1e-6;
}

// Values of a point on the segment axes (x, y, z, yaw or roll, pitch, z, yaw).
void axes_of(const ReferencePoint& p, bool attitude, double v[kAxes]) {
  v[0] = attitude ? p.att_rad[0] : p.pos_W_m[0];
  v[1] = attitude ? p.att_rad[1] : p.pos_W_m[1];
  v[2] = p.pos_W_m[2];
  v[3] = p.yaw_rad;
}

Piece hold(uint64_t start, uint64_t end, const double v[kAxes], uint8_t flags) {
  Piece pc;
  pc.start_us = start;
  pc.end_us = end;
  pc.flags = flags;
  for (int a = 0; a < kAxes; ++a) pc.c[a][0] = v[a];
  return pc;
}

void push(std::vector<Piece>* out, const Piece& p) {
  if (p.end_us > p.start_us) out->push_back(p);
}

// p(tau + delta) as a polynomial in tau (Taylor shift of c by delta).
void shift(double c[kCoeffs], double delta) {
  for (int i = 0; i < kCoeffs; ++i) {
    for (int k = kCoeffs - 2; k >= i; --k) c[k] += delta * c[k + 1];
  }
}

void step_pieces(const Scenario& s, std::vector<Piece>* out) {
  const Reference& ref = s.reference;
  const uint64_t b = first_us_at_or_after(ref.at_s);
  const double before[kAxes] = {s.initial_state[0], s.initial_state[1], s.initial_state[2],
                                s.initial_state[5]};
  const double after[kAxes] = {ref.position_W_m[0], ref.position_W_m[1], ref.position_W_m[2],
                               ref.yaw_rad};
  push(out, hold(0, b, before, 0));
  push(out, hold(b, b + kHoldTailUs, after, 0));
}

// Waypoints and attitude sticks, held or linear (points_at of scenario.cpp).
void point_pieces(const Reference& ref, bool attitude, std::vector<Piece>* out) {
  const auto& p = ref.points;
  const uint8_t base = attitude ? core::kTrajAttitude : 0;
  const uint8_t flags = static_cast<uint8_t>(base | (ref.linear ? core::kTrajSmooth : 0));
  double v0[kAxes];
  axes_of(p.front(), attitude, v0);
  // Until the first point's time (t <= t_0: the first point), then from each point on.
  uint64_t start = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const uint64_t b = first_us_at_or_after(p[i].t_s);
    if (i == 0) {
      push(out, hold(0, b, v0, base));
      start = b;
    }
    double v[kAxes];
    axes_of(p[i], attitude, v);
    // Points with the same time: the later one applies from there.
    uint64_t end = start + kHoldTailUs;
    size_t next = i + 1;
    if (next < p.size()) end = first_us_at_or_after(p[next].t_s);
    if (i + 1 >= p.size() || !ref.linear) {
      push(out, hold(start, end, v, i + 1 >= p.size() ? base : flags));
    } else {
      Piece pc;
      pc.start_us = start;
      pc.end_us = end;
      pc.flags = flags;
      double w[kAxes];
      axes_of(p[next], attitude, w);
      const double span = p[next].t_s - p[i].t_s;
      for (int a = 0; a < kAxes; ++a) {
        const double slope = span > 0 ? (w[a] - v[a]) / span : 0.0;
        pc.c[a][0] = v[a] + slope * (us_to_s(start) - p[i].t_s);
        pc.c[a][1] = slope;
      }
      push(out, pc);
    }
    start = std::max(start, end);
  }
}

void polynomial_pieces(const Reference& ref, std::vector<Piece>* out) {
  const auto& p = ref.points;
  double v0[kAxes];
  axes_of(p.front(), false, v0);
  uint64_t start = first_us_at_or_after(p.front().t_s);
  push(out, hold(0, start, v0, 0));
  for (size_t i = 0; i + 1 < p.size(); ++i) {
    const ReferencePoint& a = p[i];
    const ReferencePoint& b = p[i + 1];
    const uint64_t end = first_us_at_or_after(b.t_s);
    Piece pc;
    pc.start_us = start;
    pc.end_us = end;
    pc.flags = core::kTrajSmooth;
    const double h = b.t_s - a.t_s;
    for (int k = 0; k < 3; ++k) {
      quintic_hermite(a.pos_W_m[k], a.vel_W_mps[k], a.acc_W_mps2[k], b.pos_W_m[k], b.vel_W_mps[k],
                      b.acc_W_mps2[k], h, pc.c[k]);
    }
    quintic_hermite(a.yaw_rad, a.yaw_rate_radps, 0, b.yaw_rad, b.yaw_rate_radps, 0, h, pc.c[3]);
    // The quintic is in the time since t_i; the segment starts at the whole us after it.
    for (auto& c : pc.c) shift(c, us_to_s(start) - a.t_s);
    push(out, pc);
    start = std::max(start, end);
  }
  double vl[kAxes];
  axes_of(p.back(), false, vl);
  push(out, hold(start, start + kHoldTailUs, vl, p.size() > 1 ? core::kTrajSmooth : 0));
}

// Figure eight: position, velocity and acceleration of each axis at t' (time since start_s).
void figure8_state(const Reference& ref, double tp, double p[kAxes], double v[kAxes],
                   double a[kAxes]) {
  const double w = 2.0 * kPi / ref.period_s;
  const double ax = ref.amplitude_m[0], ay = ref.amplitude_m[1];
  p[0] = ref.center_W_m[0] + ax * std::sin(w * tp);
  v[0] = ax * w * std::cos(w * tp);
  a[0] = -ax * w * w * std::sin(w * tp);
  p[1] = ref.center_W_m[1] + ay * std::sin(2 * w * tp);
  v[1] = 2 * w * ay * std::cos(2 * w * tp);
  a[1] = -4 * w * w * ay * std::sin(2 * w * tp);
  p[2] = ref.center_W_m[2];
  p[3] = ref.yaw_rad;
  v[2] = v[3] = a[2] = a[3] = 0;
}

double eval_poly(const double c[kCoeffs], double tau) {
  double v = c[kCoeffs - 1];
  for (int k = kCoeffs - 2; k >= 0; --k) v = v * tau + c[k];
  return v;
}

// A smooth reference's state (position, velocity, acceleration per axis) at t' (the time
// since its start_s).
using StateFn = void (*)(const Reference&, double, double*, double*, double*);

// Helix: the circle, the climb and the half-cosine yaw turn at t' (time since start_s).
void helix_state(const Reference& ref, double tp, double p[kAxes], double v[kAxes],
                 double a[kAxes]) {
  const double w = 2.0 * kPi / ref.period_s;
  const double r = ref.radius_m;
  p[0] = ref.center_W_m[0] + r * std::cos(w * tp);
  v[0] = -r * w * std::sin(w * tp);
  a[0] = -r * w * w * std::cos(w * tp);
  p[1] = ref.center_W_m[1] + r * std::sin(w * tp);
  v[1] = r * w * std::cos(w * tp);
  a[1] = -r * w * w * std::sin(w * tp);
  p[2] = ref.center_W_m[2] + ref.climb_mps * tp;
  v[2] = ref.climb_mps;
  a[2] = 0;
  const double dy = ref.yaw_end_rad - ref.yaw_rad;
  if (tp >= ref.yaw_turn_s) {
    p[3] = ref.yaw_end_rad;
    v[3] = a[3] = 0;
  } else {
    const double wy = kPi / ref.yaw_turn_s;
    p[3] = ref.yaw_rad + dy * 0.5 * (1.0 - std::cos(wy * tp));
    v[3] = dy * 0.5 * wy * std::sin(wy * tp);
    a[3] = dy * 0.5 * wy * wy * std::cos(wy * tp);
  }
}

// [t0_us, t1_us) of a smooth reference (times since its start, which is at start_us) in m
// quintic Hermite pieces; the largest sampled error of the coefficients as sent (float) goes
// to *err: position norm [m] and yaw [rad], whichever is larger.
std::vector<Piece> fit_smooth(const Reference& ref, StateFn state, uint64_t start_us,
                              uint64_t t0_us, uint64_t t1_us, size_t m, double* err) {
  std::vector<Piece> out;
  *err = 0;
  const uint64_t span = t1_us - t0_us;
  for (size_t j = 0; j < m; ++j) {
    const uint64_t t0 = t0_us + span * j / m, t1 = t0_us + span * (j + 1) / m;
    Piece pc;
    pc.start_us = start_us + t0;
    pc.end_us = start_us + t1;
    pc.flags = core::kTrajSmooth;
    double p0[kAxes], v0[kAxes], a0[kAxes], p1[kAxes], v1[kAxes], a1[kAxes];
    state(ref, us_to_s(t0), p0, v0, a0);
    // The end's values from inside the piece (a yaw turn ending at t1 has a kink there).
    state(ref, us_to_s(t1) - 1e-9, p1, v1, a1);
    const double h = us_to_s(t1 - t0);
    for (int a = 0; a < kAxes; ++a)
      quintic_hermite(p0[a], v0[a], a0[a], p1[a], v1[a], a1[a], h, pc.c[a]);
    constexpr int kSamples = 64;
    for (int q = 0; q <= kSamples; ++q) {
      const double tau = h * q / kSamples;
      double p[kAxes], v[kAxes], acc[kAxes];
      state(ref, us_to_s(t0) + std::min(tau, h - 1e-9), p, v, acc);
      double e2 = 0, ey = 0;
      for (int a = 0; a < kAxes; ++a) {
        double cf[kCoeffs];
        for (int k = 0; k < kCoeffs; ++k)
          cf[k] = static_cast<double>(static_cast<float>(pc.c[a][k]));
        const double d = eval_poly(cf, tau) - p[a];
        if (a < 3) {
          e2 += d * d;
        } else {
          ey = std::fabs(d);
        }
      }
      *err = std::max({*err, std::sqrt(e2), ey});
    }
    out.push_back(pc);
  }
  return out;
}

// The fewest pieces (from m0 on) that fit [t0_us, t1_us) within kTrajectoryFitTolerance_m;
// throws when more than `room` are needed.
std::vector<Piece> fit_within(const Reference& ref, StateFn state, uint64_t start_us,
                              uint64_t t0_us, uint64_t t1_us, size_t m0, size_t room,
                              const std::string& who, const char* what, const char* per,
                              size_t table, double* err) {
  for (size_t m = std::max<size_t>(1, m0);; ++m) {
    if (m > room) {
      throw ScenarioError(who + "the " + what + " needs more than " + std::to_string(room) +
                          " segments" + per + " to stay within " +
                          std::to_string(kTrajectoryFitTolerance_m * 1e3) +
                          " mm (the table holds " + std::to_string(table) + ")");
    }
    std::vector<Piece> per = fit_smooth(ref, state, start_us, t0_us, t1_us, m, err);
    if (*err <= kTrajectoryFitTolerance_m) return per;
  }
}

}  // namespace

uint64_t first_us_at_or_after(double t_s) {
  if (!(t_s > 0)) return 0;
  int64_t u = std::llround(t_s * 1e6);
  while (u > 0 && static_cast<double>(u - 1) * 1e-6 >= t_s) --u;
  while (static_cast<double>(u) * 1e-6 < t_s) ++u;
  return static_cast<uint64_t>(u);
}

TrajectoryPlan trajectory_plan(const Scenario& s, size_t max_segments) {
  const Reference& ref = s.reference;
  std::vector<Piece> pieces;
  TrajectoryPlan plan;
  const std::string who = "scenario '" + s.name + "': trajectory: ";
  switch (ref.type) {
    case Reference::Type::kStep:
      step_pieces(s, &pieces);
      break;
    case Reference::Type::kWaypoints:
      point_pieces(ref, false, &pieces);
      break;
    case Reference::Type::kAttitude:
      point_pieces(ref, true, &pieces);
      break;
    case Reference::Type::kPolynomial:
      polynomial_pieces(ref, &pieces);
      break;
    case Reference::Type::kHelix: {
      // Fitted from its start to past the scenario's end by the longest preview (20 stages
      // of 0.1 s), with a piece boundary where the yaw turn ends (its second derivative jumps
      // there). Once its yaw turn has ended a helix is one lap repeated, each climb_mps *
      // period above the last: that lap, looped with the climb per lap as the loop offset,
      // so that any number of laps fits the table (as the figure eight).
      const uint64_t start = first_us_at_or_after(ref.start_s);
      const double end_s = std::max(s.duration_s, ref.start_s) + kPreviewReach_s;
      const uint64_t end = first_us_at_or_after(end_s) - start;
      double c[kAxes], dummy_v[kAxes], dummy_a[kAxes];
      helix_state(ref, 0, c, dummy_v, dummy_a);
      push(&pieces, hold(0, start, c, 0));
      const uint64_t turn = std::min(end, first_us_at_or_after(std::max(ref.yaw_turn_s, 0.0)));
      const uint64_t lap = static_cast<uint64_t>(std::llround(ref.period_s * 1e6));
      const bool loop = turn < end && lap > 0 && turn + lap < end;
      const uint64_t fit_end = loop ? turn + lap : end;
      const double w = 2.0 * kPi / ref.period_s;
      const double r = std::max(std::fabs(ref.radius_m), 1e-9);
      const double h = std::pow(720.0 * kTrajectoryFitTolerance_m / r, 1.0 / 6.0) / w;
      double worst = 0;
      for (const auto& part : {std::pair<uint64_t, uint64_t>{0, turn}, {turn, fit_end}}) {
        if (part.second <= part.first) continue;
        const size_t m0 = static_cast<size_t>(std::floor(us_to_s(part.second - part.first) / h));
        if (pieces.size() >= max_segments) break;  // refused below, with the count
        if (loop && part.first == turn) plan.loop_from = static_cast<uint8_t>(pieces.size());
        double err = 0;
        std::vector<Piece> per =
            fit_within(ref, helix_state, start, part.first, part.second, m0,
                       max_segments - pieces.size(), who, "helix", "", max_segments, &err);
        pieces.insert(pieces.end(), per.begin(), per.end());
        worst = std::max(worst, err);
      }
      if (loop) {
        const double rise = ref.climb_mps * us_to_s(lap);
        if (!(std::fabs(rise) <= protocol::kMaxLoopOffsetM)) {
          throw ScenarioError(who + "the helix climbs " + std::to_string(rise) +
                              " m per lap, more than the " +
                              std::to_string(protocol::kMaxLoopOffsetM) + " m the MCU takes");
        }
        plan.loop_offset[2] = static_cast<float>(rise);
      } else {
        double pe[kAxes];
        helix_state(ref, us_to_s(end), pe, dummy_v, dummy_a);
        push(&pieces, hold(start + end, start + end + kHoldTailUs, pe, core::kTrajSmooth));
      }
      plan.max_fit_error_m = worst;
      break;
    }
    case Reference::Type::kFigure8: {
      const uint64_t start = first_us_at_or_after(ref.start_s);
      const uint64_t period = static_cast<uint64_t>(std::llround(ref.period_s * 1e6));
      double c[kAxes], dummy_v[kAxes], dummy_a[kAxes];
      figure8_state(ref, 0, c, dummy_v, dummy_a);
      push(&pieces, hold(0, start, c, 0));
      const size_t head = pieces.size();
      // Quintic Hermite error ~ A (omega h)^6 / 720 on the y axis (twice the frequency):
      // start a little below that estimate and add segments until the samples agree.
      const double w2 = 4.0 * kPi / ref.period_s;
      const double a =
          std::max({std::fabs(ref.amplitude_m[0]), std::fabs(ref.amplitude_m[1]), 1e-9});
      const double h = std::pow(720.0 * kTrajectoryFitTolerance_m / a, 1.0 / 6.0) / w2;
      const size_t m = std::max<size_t>(2, static_cast<size_t>(std::floor(0.5 * ref.period_s / h)));
      if (head >= max_segments) {
        throw ScenarioError(who + "the figure eight needs more segments than the table holds (" +
                            std::to_string(max_segments) + ")");
      }
      double err = 0;
      std::vector<Piece> per =
          fit_within(ref, figure8_state, start, 0, period, m, max_segments - head, who,
                     "figure eight", " per period", max_segments, &err);
      pieces.insert(pieces.end(), per.begin(), per.end());
      plan.max_fit_error_m = err;
      plan.loop_from = static_cast<uint8_t>(head);
      break;
    }
  }
  if (pieces.size() > max_segments) {
    throw ScenarioError(who + "needs " + std::to_string(pieces.size()) +
                        " segments, more than the " + std::to_string(max_segments) +
                        " a table holds");
  }
  for (const Piece& pc : pieces) {
    protocol::TrajectorySegment seg{};
    seg.index = static_cast<uint8_t>(plan.segments.size());
    seg.flags = pc.flags;
    const uint64_t d = pc.end_us - pc.start_us;
    if (d > UINT32_MAX) throw ScenarioError(who + "a segment longer than 4294 s");
    seg.duration_us = static_cast<uint32_t>(d);
    for (int a = 0; a < kAxes; ++a)
      for (int k = 0; k < kCoeffs; ++k) seg.coeff[a * kCoeffs + k] = static_cast<float>(pc.c[a][k]);
    plan.segments.push_back(seg);
  }
  return plan;
}

TrajectoryUpload upload_messages(const TrajectoryPlan& plan, uint32_t trajectory_id) {
  TrajectoryUpload up;
  up.segments = plan.segments;
  uint32_t crc = 0;
  uint8_t payload[protocol::payload_size<protocol::TrajectorySegment>()];
  for (protocol::TrajectorySegment& s : up.segments) {
    s.trajectory_id = trajectory_id;
    protocol::detail::encode_fields(s, payload);
    crc = protocol::crc32c(payload, sizeof(payload), crc);
  }
  up.begin.trajectory_id = trajectory_id;
  up.begin.segment_count = static_cast<uint8_t>(up.segments.size());
  up.begin.loop_from = plan.loop_from;
  up.begin.segments_crc = crc;
  up.begin.t0_us = plan.t0_us;
  for (int a = 0; a < kAxes; ++a) up.begin.loop_offset[a] = plan.loop_offset[a];
  return up;
}

PlanEvaluator::PlanEvaluator(const TrajectoryPlan& plan) : t0_us_(plan.t0_us) {
  table_ = std::make_unique<Table>();
  table_->clear();
  for (const protocol::TrajectorySegment& s : plan.segments) {
    core::TrajSegment<double> d;
    d.duration_us = s.duration_us;
    d.flags = s.flags;
    for (int a = 0; a < kAxes; ++a)
      for (int k = 0; k < kCoeffs; ++k) d.c[a][k] = static_cast<double>(s.coeff[a * kCoeffs + k]);
    if (!table_->push(d)) throw ScenarioError("trajectory: a plan of more than 255 segments");
  }
  table_->set_loop(plan.loop_from == protocol::kNoLoop ? Table::kNoLoop : plan.loop_from);
  double offset[kAxes];
  for (int a = 0; a < kAxes; ++a) offset[a] = static_cast<double>(plan.loop_offset[a]);
  table_->set_loop_offset(offset);
}

PlanEvaluator::~PlanEvaluator() = default;

core::RefPoint<double> PlanEvaluator::at(int64_t t_us) {
  return table_->at(t_us - static_cast<int64_t>(t0_us_), &cursor_);
}

const char* trajectory_refusal_name(uint8_t reason) {
  using R = protocol::TrajectoryRefusal;
  switch (static_cast<R>(reason)) {
    case R::kNone:
      return "none";
    case R::kTooManySegments:
      return "too many segments for the firmware's table";
    case R::kBadCrc:
      return "the segments' CRC-32C does not match the TrajectoryBegin's";
    case R::kBadIndex:
      return "segment out of order or not of the upload under way";
    case R::kNonFinite:
      return "a NaN or Inf coefficient";
    case R::kArmed:
      return "the MCU is armed (uploads only while disarmed)";
    case R::kBadSegment:
      return "bad segment (zero duration, unknown flags, bad loop index or id 0)";
    case R::kBadLoopOffset:
      return "bad loop offset (non-finite, above 100 m or 2 pi rad per lap, or without a loop)";
  }
  return "unknown reason";
}

}  // namespace nmpcm::sim
