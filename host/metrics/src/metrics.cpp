#include "nmpcm/metrics/metrics.hpp"

#include <algorithm>
#include <cmath>

namespace nmpcm::metrics {

namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

StepMetrics step_response(const double* t_s, const double* err, const double* along, size_t n,
                          double step_size, double t_step_s, double band_fraction) {
  StepMetrics m;
  m.step_size = step_size;
  if (n == 0) return m;
  size_t first = 0;
  while (first < n && t_s[first] < t_step_s) ++first;
  if (first == n) return m;

  // Trapezoidal integrals over [t_step, t_end], weights from the step start.
  for (size_t i = first + 1; i < n; ++i) {
    const double dt = t_s[i] - t_s[i - 1];
    const double ea = std::fabs(err[i - 1]), eb = std::fabs(err[i]);
    const double ta = t_s[i - 1] - t_step_s, tb = t_s[i] - t_step_s;
    m.iae += 0.5 * dt * (ea + eb);
    m.ise += 0.5 * dt * (ea * ea + eb * eb);
    m.itae += 0.5 * dt * (ta * ea + tb * eb);
    m.itse += 0.5 * dt * (ta * ea * ea + tb * eb * eb);
  }
  m.final_error = std::fabs(err[n - 1]);

  if (step_size <= 0.0) {
    // No step on this signal: settling and overshoot have no meaning.
    m.settled = true;
    m.settling_time_s = 0.0;
    return m;
  }
  double max_along = 0.0;
  for (size_t i = first; i < n; ++i) max_along = std::max(max_along, along[i]);
  m.overshoot_pct = max_along / step_size * 100.0;

  // Rise time on the progress 1 + along / step_size (0 at the start, 1 at the target).
  auto crossing = [&](double level) {
    for (size_t i = first; i < n; ++i) {
      const double pb = 1.0 + along[i] / step_size;
      if (pb < level) continue;
      if (i == first) return t_s[i];
      const double pa = 1.0 + along[i - 1] / step_size;
      return t_s[i - 1] + (level - pa) / (pb - pa) * (t_s[i] - t_s[i - 1]);
    }
    return std::numeric_limits<double>::quiet_NaN();
  };
  const double t10 = crossing(0.1), t90 = crossing(0.9);
  if (std::isfinite(t10) && std::isfinite(t90)) m.rise_time_s = t90 - t10;

  const double band = band_fraction * step_size;
  size_t last_out = n;  // n = never outside
  for (size_t i = n; i-- > first;) {
    if (std::fabs(err[i]) > band) {
      last_out = i;
      break;
    }
  }
  if (last_out == n) {
    m.settled = true;
    m.settling_time_s = 0.0;
  } else if (last_out == n - 1) {
    m.settled = false;
  } else {
    // Interpolate the crossing of the band between last_out and last_out + 1.
    const double ea = std::fabs(err[last_out]), eb = std::fabs(err[last_out + 1]);
    const double frac = (ea - band) / (ea - eb);
    const double t_cross = t_s[last_out] + frac * (t_s[last_out + 1] - t_s[last_out]);
    m.settled = true;
    m.settling_time_s = t_cross - t_step_s;
  }
  return m;
}

bool violates(const double u[4], const InputBounds& b) {
  if (!(u[0] >= b.u1_min_N - b.tolerance && u[0] <= b.u1_max_N + b.tolerance)) return true;
  for (int i = 1; i < 4; ++i) {
    if (!(std::fabs(u[i]) <= b.torque_max_Nm + b.tolerance)) return true;
  }
  return false;
}

Tracking compute_tracking(const std::vector<TrackSample>& s, const InputBounds& bounds) {
  Tracking tr;
  tr.samples = s.size();
  const size_t n = s.size();
  if (n == 0) return tr;

  for (const auto& x : s) {
    if (!x.armed) continue;
    for (int i = 0; i < 4; ++i)
      tr.u_max[static_cast<size_t>(i)] =
          std::max(tr.u_max[static_cast<size_t>(i)], std::fabs(x.u[i]));
    if (violates(x.u, bounds)) ++tr.input_violations;
  }

  const double* r = s[n - 1].ref_pos_W_m;
  size_t k0 = n - 1;
  while (k0 > 0 && s[k0 - 1].ref_pos_W_m[0] == r[0] && s[k0 - 1].ref_pos_W_m[1] == r[1] &&
         s[k0 - 1].ref_pos_W_m[2] == r[2]) {
    --k0;
  }
  tr.t_step_s = s[k0].t_s;
  const double* p0 = s[k0].pos_W_m;

  std::vector<double> t(n), err(n), along(n);
  for (size_t i = 0; i < n; ++i) t[i] = s[i].t_s;

  // Norm of the position error, overshoot along the step direction.
  double d[3], step = 0.0;
  for (int j = 0; j < 3; ++j) {
    d[j] = r[j] - p0[j];
    step += d[j] * d[j];
  }
  step = std::sqrt(step);
  for (int j = 0; j < 3; ++j) d[j] = step > 0.0 ? d[j] / step : 0.0;
  for (size_t i = 0; i < n; ++i) {
    double e2 = 0.0, a = 0.0;
    for (int j = 0; j < 3; ++j) {
      const double e = s[i].pos_W_m[j] - r[j];
      e2 += e * e;
      a += e * d[j];
    }
    err[i] = std::sqrt(e2);
    along[i] = a;
  }
  tr.norm = step_response(t.data(), err.data(), along.data(), n, step, tr.t_step_s);

  for (int j = 0; j < 3; ++j) {
    const double dj = r[j] - p0[j];
    const double sign = dj >= 0.0 ? 1.0 : -1.0;
    for (size_t i = 0; i < n; ++i) {
      const double e = s[i].pos_W_m[j] - r[j];
      err[i] = std::fabs(e);
      along[i] = e * sign;
    }
    // A step below a millimetre is no step: report integrals only.
    const double step_j = std::fabs(dj) > 1e-3 ? std::fabs(dj) : 0.0;
    tr.axes[static_cast<size_t>(j)] =
        step_response(t.data(), err.data(), along.data(), n, step_j, tr.t_step_s);
  }
  return tr;
}

const char* metric_set_name(MetricSet set) {
  switch (set) {
    case MetricSet::kStep:
      return "step";
    case MetricSet::kTrajectory:
      return "trajectory";
    case MetricSet::kAttitude:
      return "attitude";
  }
  return "?";
}

namespace {

bool same_reference(const TrackSample& a, const TrackSample& b) {
  return a.attitude_ref == b.attitude_ref && a.ref_pos_W_m[0] == b.ref_pos_W_m[0] &&
         a.ref_pos_W_m[1] == b.ref_pos_W_m[1] && a.ref_pos_W_m[2] == b.ref_pos_W_m[2] &&
         a.ref_yaw_rad == b.ref_yaw_rad && a.ref_att_rad[0] == b.ref_att_rad[0] &&
         a.ref_att_rad[1] == b.ref_att_rad[1];
}

// Float time stamps (utime * 1e-6) against window bounds given in seconds.
constexpr double kTimeSlack_s = 1e-9;

}  // namespace

MetricSet classify_reference(const std::vector<TrackSample>& s) {
  int changes = 0;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i].attitude_ref) return MetricSet::kAttitude;
    if (i > 0 && !same_reference(s[i - 1], s[i])) ++changes;
  }
  return changes <= 1 ? MetricSet::kStep : MetricSet::kTrajectory;
}

double first_reference_change_s(const std::vector<TrackSample>& s) {
  for (size_t i = 1; i < s.size(); ++i)
    if (!same_reference(s[i - 1], s[i])) return s[i].t_s;
  return std::numeric_limits<double>::quiet_NaN();
}

double wrap_pi(double a) {
  // remainder(a, 2 pi) lies in [-pi, pi], exact in floating point.
  return std::remainder(a, 2.0 * kPi);
}

ErrorStats error_stats(const std::vector<double>& e) {
  ErrorStats st;
  if (e.empty()) return st;
  double sum2 = 0.0, mx = 0.0;
  std::vector<double> mag(e.size());
  for (size_t i = 0; i < e.size(); ++i) {
    mag[i] = std::fabs(e[i]);
    sum2 += mag[i] * mag[i];
    mx = std::max(mx, mag[i]);
  }
  st.rmse = std::sqrt(sum2 / static_cast<double>(e.size()));
  st.max = mx;
  st.final = mag.back();
  st.p95 = percentile(std::move(mag), 95);
  return st;
}

Scoring compute_scoring(const std::vector<TrackSample>& s, const WindowRequest& w,
                        const InputModel& model) {
  Scoring sc;
  sc.set = classify_reference(s);
  if (std::isfinite(w.start_s)) {
    sc.start_s = w.start_s;
    sc.start_source = "scenario";
  } else if (const double t = first_reference_change_s(s); std::isfinite(t)) {
    sc.start_s = t;
    sc.start_source = "first reference change";
  } else {
    sc.start_s = kDefaultScoringStart_s;
    sc.start_source = "default";
  }
  sc.end_s = std::isfinite(w.end_s) ? w.end_s : (s.empty() ? 0.0 : s.back().t_s);

  const bool att = sc.set == MetricSet::kAttitude;
  sc.axis_scored = {!att, !att, true};
  std::vector<double> norm, axes[3], yaw, angles[3];
  for (const auto& x : s) {
    if (x.t_s < sc.start_s - kTimeSlack_s || x.t_s > sc.end_s + kTimeSlack_s) continue;
    double e2 = 0.0;
    for (int j = 0; j < 3; ++j) {
      const double e = x.pos_W_m[j] - x.ref_pos_W_m[j];
      if (!sc.axis_scored[static_cast<size_t>(j)]) continue;
      axes[j].push_back(e);
      e2 += e * e;
    }
    norm.push_back(std::sqrt(e2));
    const double e_yaw = wrap_pi(x.euler_rad[2] - x.ref_yaw_rad);
    yaw.push_back(e_yaw);
    if (att) {
      angles[0].push_back(x.euler_rad[0] - x.ref_att_rad[0]);
      angles[1].push_back(x.euler_rad[1] - x.ref_att_rad[1]);
      angles[2].push_back(e_yaw);
    }
  }
  sc.samples = norm.size();
  sc.norm = error_stats(norm);
  for (size_t j = 0; j < 3; ++j) sc.axes[j] = error_stats(axes[j]);
  sc.yaw = error_stats(yaw);
  if (att)
    for (size_t j = 0; j < 3; ++j) sc.attitude[j] = error_stats(angles[j]);

  // Inputs: every armed tick, held until the next one.
  const double tol = model.bounds.tolerance;
  for (size_t i = 0; i < s.size(); ++i) {
    if (!s[i].armed) continue;
    double dt = 0.0;
    if (i + 1 < s.size())
      dt = s[i + 1].t_s - s[i].t_s;
    else if (i > 0)
      dt = s[i].t_s - s[i - 1].t_s;
    for (size_t k = 0; k < 4; ++k) sc.effort[k] += std::fabs(s[i].u[k] - model.hover[k]) * dt;
    const double* u = s[i].u;
    if (u[0] <= model.bounds.u1_min_N + tol || u[0] >= model.bounds.u1_max_N - tol)
      ++sc.bound_ticks[0];
    for (size_t k = 1; k < 4; ++k)
      if (std::fabs(u[k]) >= model.bounds.torque_max_Nm - tol) ++sc.bound_ticks[k];
  }
  sc.effort_total = sc.effort[0] + sc.effort[1] + sc.effort[2] + sc.effort[3];
  return sc;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  // Nearest rank: the smallest value with at least p % of the values <= it.
  const double rank = std::ceil(p / 100.0 * static_cast<double>(v.size()));
  size_t idx = rank < 1.0 ? 0 : static_cast<size_t>(rank) - 1;
  if (idx >= v.size()) idx = v.size() - 1;
  return v[idx];
}

}  // namespace nmpcm::metrics
