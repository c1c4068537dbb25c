// Metric definitions on signals whose integrals are known in closed form.
#include "nmpcm/metrics/metrics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace nm = nmpcm::metrics;

namespace {

// Samples e(t) = A exp(-t / tau) on [0, T] at dt.
struct Decay {
  double A = 2.0, tau = 0.7, T = 10.0, dt = 1e-4;
  std::vector<double> t, e, along;
  Decay() {
    const int n = static_cast<int>(std::round(T / dt)) + 1;
    for (int i = 0; i < n; ++i) {
      const double ti = i * dt;
      t.push_back(ti);
      e.push_back(A * std::exp(-ti / tau));
      along.push_back(-A * std::exp(-ti / tau));  // approaching from below: no overshoot
    }
  }
};

}  // namespace

TEST(StepResponse, ExponentialDecayMatchesClosedFormIntegrals) {
  Decay d;
  const auto m = nm::step_response(d.t.data(), d.e.data(), d.along.data(), d.t.size(), d.A, 0.0);
  const double A = d.A, tau = d.tau, T = d.T;
  const double x = std::exp(-T / tau), x2 = std::exp(-2 * T / tau);
  const double iae = A * tau * (1 - x);
  const double ise = A * A * tau / 2 * (1 - x2);
  const double itae = A * tau * tau * (1 - x * (1 + T / tau));
  const double itse = A * A * (tau / 2) * (tau / 2) * (1 - x2 * (1 + 2 * T / tau));
  EXPECT_NEAR(m.iae, iae, 1e-6 * iae);
  EXPECT_NEAR(m.ise, ise, 1e-6 * ise);
  EXPECT_NEAR(m.itae, itae, 1e-6 * itae);
  EXPECT_NEAR(m.itse, itse, 1e-6 * itse);
  // e leaves the 5 % band for the last time at tau ln 20.
  EXPECT_TRUE(m.settled);
  EXPECT_NEAR(m.settling_time_s, tau * std::log(20.0), 1e-6);
  EXPECT_DOUBLE_EQ(m.overshoot_pct, 0.0);
  EXPECT_NEAR(m.final_error, A * x, 1e-12);
}

TEST(StepResponse, RiseTimeOfAFirstOrderStepIsTauLn9) {
  Decay d;
  const auto m = nm::step_response(d.t.data(), d.e.data(), d.along.data(), d.t.size(), d.A, 0.0);
  // progress 1 - exp(-t / tau): 10 % at tau ln(10/9), 90 % at tau ln 10.
  EXPECT_NEAR(m.rise_time_s, d.tau * std::log(9.0), 1e-6);
  // A response that never reaches 90 % has no rise time.
  std::vector<double> e(d.t.size()), along(d.t.size());
  for (size_t i = 0; i < d.t.size(); ++i) {
    along[i] = -d.A * (0.5 + 0.5 * std::exp(-d.t[i] / d.tau));
    e[i] = -along[i];
  }
  const auto h = nm::step_response(d.t.data(), e.data(), along.data(), d.t.size(), d.A, 0.0);
  EXPECT_TRUE(std::isnan(h.rise_time_s));
}

TEST(StepResponse, TimeWeightsStartAtTheStep) {
  // The same decay shifted by t0: the same figures when t_step = t0; samples
  // before the step do not count.
  Decay d;
  const double t0 = 3.0;
  std::vector<double> t = {0.0, 1.0, 2.0}, e = {100, 100, 100}, a = {0, 0, 0};
  for (size_t i = 0; i < d.t.size(); ++i) {
    t.push_back(d.t[i] + t0);
    e.push_back(d.e[i]);
    a.push_back(d.along[i]);
  }
  const auto ref = nm::step_response(d.t.data(), d.e.data(), d.along.data(), d.t.size(), d.A, 0.0);
  const auto m = nm::step_response(t.data(), e.data(), a.data(), t.size(), d.A, t0);
  EXPECT_NEAR(m.iae, ref.iae, 1e-12);
  EXPECT_NEAR(m.itae, ref.itae, 1e-9);
  EXPECT_NEAR(m.itse, ref.itse, 1e-9);
  EXPECT_NEAR(m.settling_time_s, ref.settling_time_s, 1e-9);
}

TEST(StepResponse, UnderdampedSecondOrderOvershoot) {
  // Unit step response of a second-order system: overshoot exp(-pi z / sqrt(1 - z^2)).
  const double z = 0.3, wn = 2.0, wd = wn * std::sqrt(1 - z * z);
  std::vector<double> t, e, a;
  for (int i = 0; i <= 200000; ++i) {
    const double ti = i * 1e-4;
    const double y = 1 - std::exp(-z * wn * ti) *
                             (std::cos(wd * ti) + z / std::sqrt(1 - z * z) * std::sin(wd * ti));
    t.push_back(ti);
    e.push_back(std::fabs(y - 1));
    a.push_back(y - 1);
  }
  const auto m = nm::step_response(t.data(), e.data(), a.data(), t.size(), 1.0, 0.0);
  EXPECT_NEAR(m.overshoot_pct, 100 * std::exp(-M_PI * z / std::sqrt(1 - z * z)), 1e-3);
  EXPECT_TRUE(m.settled);
  // The envelope bound: settles no later than ln(20 / sqrt(1 - z^2)) / (z wn).
  EXPECT_LE(m.settling_time_s, std::log(20 / std::sqrt(1 - z * z)) / (z * wn) + 1e-6);
  EXPECT_GT(m.settling_time_s, 2.0);
}

TEST(StepResponse, NotSettledWhenTheLastSampleIsOutside) {
  std::vector<double> t = {0, 1, 2}, e = {1, 0.5, 0.2}, a = {-1, -0.5, -0.2};
  const auto m = nm::step_response(t.data(), e.data(), a.data(), 3, 1.0, 0.0);
  EXPECT_FALSE(m.settled);
  EXPECT_TRUE(std::isnan(m.settling_time_s));
}

TEST(Tracking, StepDetectionNormAndAxes) {
  // Position follows p = r + (p0 - r) exp(-t / tau) on every axis after the
  // reference switches at t = 1 s; before that the reference is p0.
  const double tau = 0.5, dt = 1e-3;
  const double p0[3] = {0, 0, 0.15}, r[3] = {5, 5, 5};
  std::vector<nm::TrackSample> s;
  for (int i = 0; i <= 11000; ++i) {
    nm::TrackSample x;
    x.t_s = i * dt;
    const bool after = x.t_s >= 1.0 - 1e-12;
    const double f = after ? std::exp(-(x.t_s - 1.0) / tau) : 1.0;
    for (int j = 0; j < 3; ++j) {
      x.ref_pos_W_m[j] = after ? r[j] : p0[j];
      x.pos_W_m[j] = r[j] + (p0[j] - r[j]) * f;
    }
    x.u[0] = 20.0 + (i == 500 ? 6.0 : 0.0);  // one violation
    x.u[3] = -0.05;
    x.armed = true;
    s.push_back(x);
  }
  const auto tr = nm::compute_tracking(s);
  EXPECT_NEAR(tr.t_step_s, 1.0, 1e-9);
  const double step = std::sqrt(25 + 25 + 4.85 * 4.85);
  EXPECT_NEAR(tr.norm.step_size, step, 1e-9);
  EXPECT_NEAR(tr.norm.settling_time_s, tau * std::log(20.0), 1e-4);
  // Over 10 s the decay is complete to e^-20: IAE = step * tau, ISE = step^2 tau / 2.
  EXPECT_NEAR(tr.norm.iae, step * tau, 1e-4);
  EXPECT_NEAR(tr.norm.ise, step * step * tau / 2, 1e-3);
  EXPECT_NEAR(tr.norm.itae, step * tau * tau, 1e-4);
  EXPECT_NEAR(tr.axes[2].iae, 4.85 * tau, 1e-4);
  EXPECT_NEAR(tr.axes[0].step_size, 5.0, 1e-12);
  EXPECT_EQ(tr.input_violations, 1);
  EXPECT_DOUBLE_EQ(tr.u_max[0], 26.0);
  EXPECT_DOUBLE_EQ(tr.u_max[3], 0.05);
}

TEST(Tracking, DisarmedTicksDoNotCountForInputs) {
  std::vector<nm::TrackSample> s(3);
  for (int i = 0; i < 3; ++i) s[static_cast<size_t>(i)].t_s = i;
  s[0].u[0] = 0.0;  // disarmed: rotors off, below U1 min
  s[1].armed = s[2].armed = true;
  s[1].u[0] = s[2].u[0] = 20.0;
  const auto tr = nm::compute_tracking(s);
  EXPECT_EQ(tr.input_violations, 0);
  EXPECT_DOUBLE_EQ(tr.u_max[0], 20.0);
}

TEST(Percentile, NearestRank) {
  std::vector<double> v;
  for (int i = 100; i >= 1; --i) v.push_back(i);
  EXPECT_DOUBLE_EQ(nm::percentile(v, 50), 50);
  EXPECT_DOUBLE_EQ(nm::percentile(v, 99), 99);
  EXPECT_DOUBLE_EQ(nm::percentile(v, 100), 100);
  EXPECT_DOUBLE_EQ(nm::percentile({7.0}, 99), 7.0);
  EXPECT_TRUE(std::isnan(nm::percentile({}, 50)));
}

// ---- Scoring: figures for every reference -------------------------------------

namespace {

// n ticks at the control period dt from t = 0, times as the report builds them
// (integer microseconds * 1e-6), armed, at hover, on the reference (0, 0, 1).
std::vector<nm::TrackSample> ticks(int n, double dt = 0.02) {
  std::vector<nm::TrackSample> s(static_cast<size_t>(n));
  const long long dt_us = std::llround(dt * 1e6);
  for (int k = 0; k < n; ++k) {
    auto& x = s[static_cast<size_t>(k)];
    x.t_s = static_cast<double>(k * dt_us) * 1e-6;
    x.ref_pos_W_m[2] = 1.0;
    x.pos_W_m[2] = 1.0;
    x.u[0] = nm::InputModel{}.hover[0];
    x.armed = true;
  }
  return s;
}

}  // namespace

TEST(Scoring, ConstantOffsetGivesItsNormOnEveryStatistic) {
  auto s = ticks(200);
  for (auto& x : s) {
    x.pos_W_m[0] = x.ref_pos_W_m[0] + 0.3;
    x.pos_W_m[1] = x.ref_pos_W_m[1] - 0.4;
  }
  const auto sc = nm::compute_scoring(s);
  EXPECT_EQ(sc.set, nm::MetricSet::kStep);  // the reference never changes: a hold
  // No reference change: the window starts at 1 s and runs to the last tick (3.98 s).
  EXPECT_STREQ(sc.start_source, "default");
  EXPECT_DOUBLE_EQ(sc.start_s, 1.0);
  EXPECT_DOUBLE_EQ(sc.end_s, 3.98);
  EXPECT_EQ(sc.samples, 150u);  // ticks 50..199
  for (double v : {sc.norm.rmse, sc.norm.p95, sc.norm.max, sc.norm.final})
    EXPECT_NEAR(v, 0.5, 1e-15);
  EXPECT_NEAR(sc.axes[0].rmse, 0.3, 1e-15);
  EXPECT_NEAR(sc.axes[1].max, 0.4, 1e-15);
  EXPECT_DOUBLE_EQ(sc.axes[2].rmse, 0.0);
  EXPECT_TRUE(sc.axis_scored[0] && sc.axis_scored[1] && sc.axis_scored[2]);
  // At hover every tick: no effort, nothing at a bound.
  EXPECT_DOUBLE_EQ(sc.effort_total, 0.0);
  for (int b : sc.bound_ticks) EXPECT_EQ(b, 0);
}

TEST(Scoring, SineAroundAMovingReferenceHasRmseAOverRoot2) {
  // One full period, 100 ticks: x_ref = t (moves every tick), x = x_ref + A sin(2 pi k / 100).
  // sum_k sin^2(2 pi k / N) = N / 2, so RMSE = A / sqrt(2); the peak k = 25 gives max = A.
  const double A = 0.2;
  const int N = 100;
  auto s = ticks(N + 1);  // tick 0 before the first change
  for (int k = 0; k <= N; ++k) {
    auto& x = s[static_cast<size_t>(k)];
    x.ref_pos_W_m[0] = x.t_s;
    x.pos_W_m[0] = x.ref_pos_W_m[0] + A * std::sin(2 * M_PI * (k - 1) / N);
  }
  const auto sc = nm::compute_scoring(s);
  EXPECT_EQ(sc.set, nm::MetricSet::kTrajectory);
  EXPECT_STREQ(sc.start_source, "first reference change");
  EXPECT_DOUBLE_EQ(sc.start_s, 0.02);  // tick 1
  ASSERT_EQ(sc.samples, static_cast<size_t>(N));
  EXPECT_NEAR(sc.norm.rmse, A / std::sqrt(2.0), 1e-14);
  EXPECT_NEAR(sc.axes[0].rmse, A / std::sqrt(2.0), 1e-14);
  EXPECT_NEAR(sc.norm.max, A, 1e-15);
  EXPECT_NEAR(sc.norm.final, A * std::fabs(std::sin(2 * M_PI * (N - 1) / N)), 1e-15);
}

TEST(Scoring, P95IsTheNearestRankOfTheErrorNorm) {
  // Errors 0, 0.01, ..., 1.00 m (101 values, shuffled): the 96th smallest is 0.95.
  auto s = ticks(151);
  for (size_t k = 51; k < s.size(); ++k)
    s[k].pos_W_m[1] = 0.01 * static_cast<double>((k * 37) % 100 + 1);
  const auto sc = nm::compute_scoring(s);
  ASSERT_EQ(sc.samples, 101u);            // t = 1.00 s (tick 50, error 0) .. 3.00 s
  EXPECT_NEAR(sc.norm.p95, 0.95, 1e-12);  // rank ceil(0.95 * 101) = 96 of {0, 0.01, ..., 1}
  EXPECT_NEAR(sc.norm.max, 1.0, 1e-12);
}

TEST(Scoring, YawErrorIsTakenOnTheCircle) {
  EXPECT_NEAR(nm::wrap_pi(1.5 * M_PI), -0.5 * M_PI, 1e-15);
  EXPECT_NEAR(nm::wrap_pi(-1.5 * M_PI), 0.5 * M_PI, 1e-15);
  EXPECT_NEAR(nm::wrap_pi(2 * M_PI + 0.1), 0.1, 1e-15);
  EXPECT_NEAR(nm::wrap_pi(-0.3), -0.3, 0.0);
  // The reference sweeps across +pi (3.0 -> 3.4 rad, unwrapped); the vehicle is
  // 0.05 rad ahead and reports its yaw in [-pi, pi]: the error is 0.05 rad, not ~2 pi.
  auto s = ticks(101);
  for (size_t k = 0; k < s.size(); ++k) {
    s[k].ref_yaw_rad = 3.0 + 0.004 * static_cast<double>(k);
    s[k].euler_rad[2] = nm::wrap_pi(s[k].ref_yaw_rad + 0.05);
  }
  ASSERT_LT(s.back().euler_rad[2], 0.0);  // it did cross
  const auto sc = nm::compute_scoring(s);
  EXPECT_NEAR(sc.yaw.rmse, 0.05, 1e-12);
  EXPECT_NEAR(sc.yaw.max, 0.05, 1e-12);
  EXPECT_TRUE(std::isnan(sc.attitude[2].rmse));  // not an attitude reference
}

TEST(Scoring, InputAtItsBoundForKTicks) {
  const nm::InputModel m;
  auto s = ticks(50);
  for (int k = 10; k < 17; ++k)
    s[static_cast<size_t>(k)].u[0] = m.bounds.u1_max_N;  // 7 ticks at U1 max
  s[20].u[0] = m.bounds.u1_min_N;                        // 1 at U1 min
  s[21].u[0] = m.bounds.u1_max_N - 0.01;                 // near, not at
  for (int k = 30; k < 33; ++k)
    s[static_cast<size_t>(k)].u[2] = -m.bounds.torque_max_Nm;  // 3 at -U3 max
  s[40].u[3] = static_cast<double>(0.1f);  // the bound after float on the wire: still at it
  s[41].armed = false;                     // disarmed: rotors off, not the controller's input
  s[41].u[0] = 0.0;
  const auto sc = nm::compute_scoring(s, nm::WindowRequest{}, m);
  EXPECT_EQ(sc.bound_ticks[0], 8);
  EXPECT_EQ(sc.bound_ticks[1], 0);
  EXPECT_EQ(sc.bound_ticks[2], 3);
  EXPECT_EQ(sc.bound_ticks[3], 1);
  // Effort: each tick's |u - u_hover| held for one 20 ms period.
  const double dt = 0.02, h = m.hover[0];
  const double e1 = (7 * (25.0 - h) + (h - 17.5) + (25.0 - 0.01 - h)) * dt;
  const double e3 = 3 * 0.1 * dt, e4 = static_cast<double>(0.1f) * dt;
  EXPECT_NEAR(sc.effort[0], e1, 1e-12);
  EXPECT_DOUBLE_EQ(sc.effort[1], 0.0);
  EXPECT_NEAR(sc.effort[2], e3, 1e-15);
  EXPECT_NEAR(sc.effort[3], e4, 1e-15);
  EXPECT_NEAR(sc.effort_total, e1 + e3 + e4, 1e-12);
}

TEST(Scoring, TheLastTickHoldsItsInputForThePreviousInterval) {
  auto s = ticks(3);
  for (auto& x : s) x.u[0] += 1.0;
  const auto sc = nm::compute_scoring(s);
  EXPECT_NEAR(sc.effort[0], 3 * 1.0 * 0.02, 1e-15);
}

TEST(Scoring, AWindowCutsTheSignal) {
  // Error 1 m before 2 s, 3 m on [2, 4] s, 10 m after: the window [2, 4] sees only 3.
  auto s = ticks(300);
  for (auto& x : s)
    x.pos_W_m[2] = x.ref_pos_W_m[2] + (x.t_s < 2.0 - 1e-9 ? 1.0 : x.t_s <= 4.0 + 1e-9 ? 3.0 : 10.0);
  nm::WindowRequest w;
  w.start_s = 2.0;
  w.end_s = 4.0;
  const auto sc = nm::compute_scoring(s, w);
  EXPECT_STREQ(sc.start_source, "scenario");
  EXPECT_EQ(sc.samples, 101u);  // 2.00, 2.02, ..., 4.00 (both ends counted)
  for (double v : {sc.norm.rmse, sc.norm.p95, sc.norm.max, sc.norm.final})
    EXPECT_NEAR(v, 3.0, 1e-15);
  // Input figures are over the whole run, not the window.
  s[5].u[1] = 0.05;
  EXPECT_NEAR(nm::compute_scoring(s, w).effort[1], 0.05 * 0.02, 1e-15);
  // A window past the end holds no sample: no figure.
  w.start_s = 10.0;
  w.end_s = 11.0;
  const auto empty = nm::compute_scoring(s, w);
  EXPECT_EQ(empty.samples, 0u);
  EXPECT_TRUE(std::isnan(empty.norm.rmse));
  EXPECT_TRUE(std::isnan(empty.yaw.max));
}

TEST(Scoring, StepStartsAtTheChangeAndAttitudeScoresAngles) {
  // A step at 0.5 s: one change, a step; the window starts there.
  auto st = ticks(100);
  for (size_t k = 25; k < st.size(); ++k) st[k].ref_pos_W_m[0] = 1.0;
  const auto ss = nm::compute_scoring(st);
  EXPECT_EQ(ss.set, nm::MetricSet::kStep);
  EXPECT_DOUBLE_EQ(ss.start_s, 0.5);
  EXPECT_NEAR(ss.norm.rmse, 1.0, 1e-15);  // the vehicle never moved
  // Two holds (waypoints): a trajectory.
  for (size_t k = 60; k < st.size(); ++k) st[k].ref_pos_W_m[1] = 1.0;
  EXPECT_EQ(nm::classify_reference(st), nm::MetricSet::kTrajectory);

  // Attitude references: roll 0.1 rad asked, 0.07 flown; pitch asked 0, flown -0.02;
  // x, y are not referenced (the vehicle drifts 2 m), altitude 0.1 m low.
  auto a = ticks(100);
  for (auto& x : a) {
    x.attitude_ref = true;
    x.ref_att_rad[0] = 0.1;
    x.euler_rad[0] = 0.07;
    x.euler_rad[1] = -0.02;
    x.pos_W_m[0] = 2.0;
    x.pos_W_m[2] = 0.9;
  }
  const auto sa = nm::compute_scoring(a);
  EXPECT_EQ(sa.set, nm::MetricSet::kAttitude);
  EXPECT_NEAR(sa.attitude[0].rmse, 0.03, 1e-15);
  EXPECT_NEAR(sa.attitude[1].max, 0.02, 1e-15);
  EXPECT_DOUBLE_EQ(sa.attitude[2].rmse, 0.0);
  EXPECT_FALSE(sa.axis_scored[0] || sa.axis_scored[1]);
  EXPECT_TRUE(std::isnan(sa.axes[0].rmse));
  EXPECT_NEAR(sa.norm.rmse, 0.1, 1e-15);  // |z - z_ref| alone
  EXPECT_STREQ(nm::metric_set_name(sa.set), "attitude");
}
