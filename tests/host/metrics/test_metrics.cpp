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
