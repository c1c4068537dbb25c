// Explicit RK4 with forward sensitivities over one shooting interval, kSteps equal steps
// (compile-time, 1..9). Generic over the model concept of model.hpp; the model's f_sens()
// supplies the structure-exploiting Jacobian products.
#pragma once

#include "nmpcm/core/model.hpp"

namespace nmpcm::core {

template <class Model, int kSteps>
class Rk4 {
  static_assert(kSteps >= 1 && kSteps <= 9, "integrator steps per interval: 1..9");

 public:
  using T = typename Model::Scalar;
  static constexpr int kNx = Model::kNx;
  static constexpr int kNu = Model::kNu;
  static constexpr int kNw = kNx + kNu;
  static constexpr int kStepCount = kSteps;

  // x_next = phi(x, u) over dt_s (no sensitivities).
  static void integrate(const Model& m, const T x[dim(kNx)], const T u[dim(kNu)], T dt_s, T x_next[dim(kNx)]) {
    const T h = dt_s / T(kSteps);
    const T h2 = h * T(0.5);
    const T h6 = h / T(6);
    T xs[dim(kNx)];
    T k[dim(kNx)];
    T acc[dim(kNx)];
    for (int i = 0; i < kNx; ++i) x_next[i] = x[i];
    for (int s = 0; s < kSteps; ++s) {
      m.f(x_next, u, k);
      for (int i = 0; i < kNx; ++i) {
        acc[i] = k[i];
        xs[i] = x_next[i] + h2 * k[i];
      }
      m.f(xs, u, k);
      for (int i = 0; i < kNx; ++i) {
        acc[i] += T(2) * k[i];
        xs[i] = x_next[i] + h2 * k[i];
      }
      m.f(xs, u, k);
      for (int i = 0; i < kNx; ++i) {
        acc[i] += T(2) * k[i];
        xs[i] = x_next[i] + h * k[i];
      }
      m.f(xs, u, k);
      for (int i = 0; i < kNx; ++i) x_next[i] += h6 * (acc[i] + k[i]);
    }
  }

  // x_next = phi(x, u) and AB = [d phi/dx | d phi/du] (kNx x kNw, row-major), the exact
  // derivative of the discrete RK4 map (what the OCP and IPOPT use).
  static void integrate_sens(const Model& m, const T x[dim(kNx)], const T u[dim(kNu)], T dt_s,
                             T x_next[dim(kNx)], T AB[dim(kNx * kNw)]) {
    if constexpr (HasCompactSens<Model>::value) {
      integrate_sens_compact(m, x, u, dt_s, x_next, AB);
    } else {
      integrate_sens_full(m, x, u, dt_s, x_next, AB);
    }
  }

  // integrate_sens() on all kNw columns of the sensitivity.
  static void integrate_sens_full(const Model& m, const T x[dim(kNx)], const T u[dim(kNu)],
                                  T dt_s, T x_next[dim(kNx)], T AB[dim(kNx * kNw)]) {
    constexpr int kS = kNx * kNw;
    const T h = dt_s / T(kSteps);
    const T h2 = h * T(0.5);
    const T h6 = h / T(6);
    T xs[dim(kNx)];
    T k[dim(kNx)];
    T acc[dim(kNx)];
    T Ss[dim(kS)];
    T dS[dim(kS)];
    T Sacc[dim(kS)];
    for (int i = 0; i < kNx; ++i) x_next[i] = x[i];
    for (int i = 0; i < kS; ++i) AB[i] = T(0);
    for (int i = 0; i < kNx; ++i) AB[i * kNw + i] = T(1);
    for (int s = 0; s < kSteps; ++s) {
      call_f_sens(m, x_next, u, AB, k, dS);
      for (int i = 0; i < kNx; ++i) {
        acc[i] = k[i];
        xs[i] = x_next[i] + h2 * k[i];
      }
      for (int i = 0; i < kS; ++i) {
        Sacc[i] = dS[i];
        Ss[i] = AB[i] + h2 * dS[i];
      }
      call_f_sens(m, xs, u, Ss, k, dS);
      for (int i = 0; i < kNx; ++i) {
        acc[i] += T(2) * k[i];
        xs[i] = x_next[i] + h2 * k[i];
      }
      for (int i = 0; i < kS; ++i) {
        Sacc[i] += T(2) * dS[i];
        Ss[i] = AB[i] + h2 * dS[i];
      }
      call_f_sens(m, xs, u, Ss, k, dS);
      for (int i = 0; i < kNx; ++i) {
        acc[i] += T(2) * k[i];
        xs[i] = x_next[i] + h * k[i];
      }
      for (int i = 0; i < kS; ++i) {
        Sacc[i] += T(2) * dS[i];
        Ss[i] = AB[i] + h * dS[i];
      }
      call_f_sens(m, xs, u, Ss, k, dS);
      for (int i = 0; i < kNx; ++i) x_next[i] += h6 * (acc[i] + k[i]);
      for (int i = 0; i < kS; ++i) AB[i] += h6 * (Sacc[i] + dS[i]);
    }
  }

 private:
  // integrate_sens() for a model with closed-form sensitivity columns (model.hpp): the same
  // RK4 recursion on the kSensCols integrated columns only, then both parts written to AB.
  template <class M = Model>
  static void integrate_sens_compact(const M& m, const T x[dim(kNx)], const T u[dim(kNu)],
                                     T dt_s, T x_next[dim(kNx)], T AB[dim(kNx * kNw)]) {
    constexpr int nc = M::kSensCols;
    constexpr int kS = kNx * nc;
    const T h = dt_s / T(kSteps);
    const T h2 = h * T(0.5);
    const T h6 = h / T(6);
    T xs[dim(kNx)];
    T k[dim(kNx)];
    T acc[dim(kNx)];
    T S[dim(kS)];
    T Ss[dim(kS)];
    T dS[dim(kS)];
    T Sacc[dim(kS)];
    for (int i = 0; i < kNx; ++i) x_next[i] = x[i];
    for (int r = 0; r < kNx; ++r)
      for (int c = 0; c < nc; ++c) S[r * nc + c] = M::kSensCol[c] == r ? T(1) : T(0);
    for (int s = 0; s < kSteps; ++s) {
      m.f_sens_compact(x_next, u, S, k, dS);
      for (int i = 0; i < kNx; ++i) {
        acc[i] = k[i];
        xs[i] = x_next[i] + h2 * k[i];
      }
      for (int i = 0; i < kS; ++i) {
        Sacc[i] = dS[i];
        Ss[i] = S[i] + h2 * dS[i];
      }
      m.f_sens_compact(xs, u, Ss, k, dS);
      for (int i = 0; i < kNx; ++i) {
        acc[i] += T(2) * k[i];
        xs[i] = x_next[i] + h2 * k[i];
      }
      for (int i = 0; i < kS; ++i) {
        Sacc[i] += T(2) * dS[i];
        Ss[i] = S[i] + h2 * dS[i];
      }
      m.f_sens_compact(xs, u, Ss, k, dS);
      for (int i = 0; i < kNx; ++i) {
        acc[i] += T(2) * k[i];
        xs[i] = x_next[i] + h * k[i];
      }
      for (int i = 0; i < kS; ++i) {
        Sacc[i] += T(2) * dS[i];
        Ss[i] = S[i] + h * dS[i];
      }
      m.f_sens_compact(xs, u, Ss, k, dS);
      for (int i = 0; i < kNx; ++i) x_next[i] += h6 * (acc[i] + k[i]);
      for (int i = 0; i < kS; ++i) S[i] += h6 * (Sacc[i] + dS[i]);
    }
    m.sens_fixed_columns(dt_s, AB);
    for (int r = 0; r < kNx; ++r)
      for (int c = 0; c < nc; ++c) AB[r * kNw + M::kSensCol[c]] = S[r * nc + c];
  }
};

}  // namespace nmpcm::core
