// The LQR value function at hover, the textbook terminal cost of a stabilising MPC: P of the
// discrete algebraic Riccati equation (DARE) of one interval's linearisation at hover,
//   P = Q + A' P A - A' P B (R + B' P B)^-1 B' P A.
// docs/controller.md ("Horizon and terminal cost") has what it gave as the full-state NMPC's
// terminal weight: near hover it makes the plan the infinite-horizon LQR's, but with the torque
// bound a 0.2 s plan cannot reach that region from far states, and it diverged there as the
// diagonal weight did; the 1 s horizon is what the firmware flies.
//
// solve_dare(): the structure-preserving doubling algorithm (SDA; Chu, Fan, Lin 2005)
//   A_0 = A, G_0 = B R^-1 B', H_0 = Q;  W = I + G_k H_k
//   A_{k+1} = A_k W^-1 A_k,  G_{k+1} = G_k + A_k W^-1 G_k A_k',  H_{k+1} = H_k + A_k' H_k W^-1 A_k
// H_k -> P quadratically (each step doubles the horizon it sums: 2^k intervals), about 20
// steps where the plain Riccati recursion takes thousands on this model (its slowest closed-loop
// mode is seconds long against a 20 ms interval). Q and R diagonal (the OCP's weights), Q > 0
// and R > 0. No heap, any scalar type; a few hundred thousand multiply-adds for n = 12.
#pragma once

#include <cmath>

#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/kernels/pack.hpp"

namespace nmpcm::core {

/// Why solve_dare() stopped.
enum class DareStatus : uint8_t {
  kConverged,  // relative change of P below tol
  kMaxIterations,
  kSingular,  // a pivot of I + G H vanished (not stabilisable or bad weights)
  kNonFinite,
  kBadWeights,  // a weight not finite or not positive
};

/// The linearisation of one RK4 interval of Model at hover (x = 0, yaw 0, u = [m g 0 0 0]):
/// A (nx x nx) and B (nx x nu), row-major.
template <class Model, int kSteps>
void hover_linearization(const Model& m, typename Model::Scalar ts_s,
                         typename Model::Scalar A[dim(Model::kNx * Model::kNx)],
                         typename Model::Scalar B[dim(Model::kNx * Model::kNu)]) {
  using T = typename Model::Scalar;
  constexpr int nx = Model::kNx, nu = Model::kNu, nw = nx + nu;
  T x[dim(nx)] = {};
  T u[dim(nu)] = {};
  u[0] = m.hover_thrust_N();
  T xn[dim(nx)];
  T AB[dim(nx * nw)];
  Rk4<Model, kSteps>::integrate_sens(m, x, u, ts_s, xn, AB);
  for (int r = 0; r < nx; ++r) {
    for (int c = 0; c < nx; ++c) A[r * nx + c] = AB[r * nw + c];
    for (int c = 0; c < nu; ++c) B[r * nu + c] = AB[r * nw + nx + c];
  }
}

namespace detail {

// Z = W^-1 Y for W (n x n, destroyed) and Y (n x m, overwritten by Z), Gaussian elimination
// with partial pivoting. False if a pivot is zero or not finite.
template <typename T, int n, int m>
bool solve_in_place(T W[dim(n * n)], T Y[dim(n * m)]) {
  for (int k = 0; k < n; ++k) {
    int p = k;
    for (int i = k + 1; i < n; ++i)
      if (std::fabs(W[i * n + k]) > std::fabs(W[p * n + k])) p = i;
    const T piv = W[p * n + k];
    if (!(std::fabs(piv) > T(0)) || !std::isfinite(piv)) return false;
    if (p != k) {
      for (int j = 0; j < n; ++j) {
        const T t = W[k * n + j];
        W[k * n + j] = W[p * n + j];
        W[p * n + j] = t;
      }
      for (int j = 0; j < m; ++j) {
        const T t = Y[k * m + j];
        Y[k * m + j] = Y[p * m + j];
        Y[p * m + j] = t;
      }
    }
    const T inv = T(1) / piv;
    for (int i = k + 1; i < n; ++i) {
      const T f = W[i * n + k] * inv;
      if (f == T(0)) continue;
      for (int j = k; j < n; ++j) W[i * n + j] -= f * W[k * n + j];
      for (int j = 0; j < m; ++j) Y[i * m + j] -= f * Y[k * m + j];
    }
  }
  for (int k = n - 1; k >= 0; --k) {
    const T inv = T(1) / W[k * n + k];
    for (int j = 0; j < m; ++j) {
      T acc = Y[k * m + j];
      for (int i = k + 1; i < n; ++i) acc -= W[k * n + i] * Y[i * m + j];
      Y[k * m + j] = acc * inv;
    }
  }
  return true;
}

}  // namespace detail

/// P (n x n, row-major, symmetric) solving the DARE for A (n x n), B (n x m), Q = diag(q),
/// R = diag(r). iterations (optional) gets the doubling steps taken.
template <typename T, int n, int m>
DareStatus solve_dare(const T A[dim(n * n)], const T B[dim(n * m)], const T q[dim(n)],
                      const T r[dim(m)], T P[dim(n * n)], int max_iterations = 40,
                      T tol = T(sizeof(T) <= 4 ? 1e-6 : 1e-13), int* iterations = nullptr) {
  for (int i = 0; i < n; ++i)
    if (!(q[i] > T(0)) || !std::isfinite(q[i])) return DareStatus::kBadWeights;
  for (int i = 0; i < m; ++i)
    if (!(r[i] > T(0)) || !std::isfinite(r[i])) return DareStatus::kBadWeights;
  T Ak[dim(n * n)], G[dim(n * n)], H[dim(n * n)];
  T W[dim(n * n)], Y[dim(n * 2 * n)], Tmp[dim(n * n)];
  for (int i = 0; i < n * n; ++i) {
    Ak[i] = A[i];
    H[i] = T(0);
  }
  for (int i = 0; i < n; ++i) H[i * n + i] = q[i];
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      T acc = T(0);
      for (int k = 0; k < m; ++k) acc += B[i * m + k] * B[j * m + k] / r[k];
      G[i * n + j] = acc;
    }
  DareStatus status = DareStatus::kMaxIterations;
  int it = 0;
  for (; it < max_iterations; ++it) {
    // W = I + G H; Y = [A_k | G A_k'].
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        T acc = i == j ? T(1) : T(0);
        for (int k = 0; k < n; ++k) acc += G[i * n + k] * H[k * n + j];
        W[i * n + j] = acc;
      }
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        Y[i * 2 * n + j] = Ak[i * n + j];
        T acc = T(0);
        for (int k = 0; k < n; ++k) acc += G[i * n + k] * Ak[j * n + k];
        Y[i * 2 * n + n + j] = acc;
      }
    if (!detail::solve_in_place<T, n, 2 * n>(W, Y)) return DareStatus::kSingular;
    // Z1 = Y[:, :n] = W^-1 A_k, Z2 = Y[:, n:] = W^-1 G A_k'.
    // H += A_k' (H Z1); measure the change.
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        T acc = T(0);
        for (int k = 0; k < n; ++k) acc += H[i * n + k] * Y[k * 2 * n + j];
        Tmp[i * n + j] = acc;
      }
    T change = T(0), size = T(0);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        T acc = T(0);
        for (int k = 0; k < n; ++k) acc += Ak[k * n + i] * Tmp[k * n + j];
        W[i * n + j] = H[i * n + j] + acc;  // W reused for H_{k+1}
        change = std::fabs(acc) > change ? std::fabs(acc) : change;
      }
    // G += A_k Z2; A_k <- A_k Z1.
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        T acc = T(0);
        for (int k = 0; k < n; ++k) acc += Ak[i * n + k] * Y[k * 2 * n + n + j];
        G[i * n + j] += acc;
      }
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        T acc = T(0);
        for (int k = 0; k < n; ++k) acc += Ak[i * n + k] * Y[k * 2 * n + j];
        Tmp[i * n + j] = acc;
      }
    for (int i = 0; i < n * n; ++i) Ak[i] = Tmp[i];
    // Symmetric parts (round-off).
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        H[i * n + j] = T(0.5) * (W[i * n + j] + W[j * n + i]);
        size = std::fabs(H[i * n + j]) > size ? std::fabs(H[i * n + j]) : size;
      }
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j) {
        const T g = T(0.5) * (G[i * n + j] + G[j * n + i]);
        G[i * n + j] = G[j * n + i] = g;
      }
    if (!std::isfinite(size) || !std::isfinite(change)) return DareStatus::kNonFinite;
    if (change <= tol * size) {
      status = DareStatus::kConverged;
      ++it;
      break;
    }
  }
  for (int i = 0; i < n * n; ++i) P[i] = H[i];
  if (iterations != nullptr) *iterations = it;
  return status;
}

}  // namespace nmpcm::core
