// Explicit RK4 with forward sensitivities over one shooting interval, kSteps equal steps
// (compile-time, 1..9). Generic over the model concept of model.hpp; the model's f_sens()
// supplies the structure-exploiting Jacobian products.
#pragma once

#include <utility>

#include "nmpcm/core/kernels/pack.hpp"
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
  static void integrate(const Model& m, const T x[dim(kNx)], const T u[dim(kNu)], T dt_s,
                        T x_next[dim(kNx)]) {
    if constexpr (HasSecondOrderSens<Model>::value) {
      integrate_second_order(m, x, u, dt_s, x_next);
    } else {
      integrate_first_order(m, x, u, dt_s, x_next);
    }
  }

  // integrate() in the textbook form x += h/6 (k1 + 2 k2 + 2 k3 + k4) on all kNx states.
  static void integrate_first_order(const Model& m, const T x[dim(kNx)], const T u[dim(kNu)],
                                    T dt_s, T x_next[dim(kNx)]) {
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
    if constexpr (HasSecondOrderSens<Model>::value) {
      integrate_sens_second_order(m, x, u, dt_s, x_next, AB);
    } else if constexpr (HasCompactSens<Model>::value) {
      integrate_sens_compact(m, x, u, dt_s, x_next, AB);
    } else {
      integrate_sens_full(m, x, u, dt_s, x_next, AB);
    }
  }

  // Rows of integrate_sens_reduced()'s sensitivity (a model with HasReducedSens): the q rows
  // kRedQRow, then their v rows.
  template <class M = Model>
  static constexpr int reduced_row(int i) {
    return i < M::kRedQ ? M::kRedQRow[i] : M::kRedQRow[i - M::kRedQ] + M::kNq;
  }

  // integrate_sens() with only the 2 kRedQ rows reduced_row(i) of AB formed (model.hpp,
  // HasReducedSens): the same second-order recursion on those rows, bit-identical to the
  // corresponding rows of integrate_sens(). x_next is complete; the other rows of AB are left
  // as they were, except in the closed-form columns (sens_fixed_columns).
  //
  // Two passes. The states first, with the model's reduced Jacobian at each of the 4 kSteps
  // stages (they do not depend on the sensitivities). Then the sensitivity column by column:
  // each column is an independent linear recursion whose 2 kRedQ entries stay in registers
  // over the whole interval (no stage matrices in memory), kW columns at a time in the lanes
  // of a vector where there is one (x86-64, float). Rows that do not vary in a column
  // (red_varies) keep the identity's values and cost nothing; of the stage values only those
  // the model reads survive the compiler's dead-code elimination.
  template <class M = Model>
  static void integrate_sens_reduced(const M& m, const T x[dim(kNx)], const T u[dim(kNu)], T dt_s,
                                     T x_next[dim(kNx)], T AB[dim(kNx * kNw)]) {
    constexpr int nq = M::kNq;
    static_assert(2 * nq == kNx, "second-order model: x = [q; v]");
    const T h = dt_s / T(kSteps);
    const T h2 = h * T(0.5);
    const T h6 = h / T(6);
    const T hh6 = h * h6;
    typename M::RedJac jac[dim(4 * kSteps)];
    T xs[dim(kNx)];
    T a[dim(nq)];
    T asum[dim(nq)];
    T vsum[dim(nq)];
    for (int i = 0; i < kNx; ++i) x_next[i] = x[i];
    for (int s = 0; s < kSteps; ++s) {
      typename M::RedJac* js = jac + 4 * s;
      m.accel_red(x_next, u, a, &js[0]);
      for (int i = 0; i < nq; ++i) {
        asum[i] = a[i];
        vsum[i] = a[i];
        xs[i] = x_next[i] + h2 * x_next[nq + i];
        xs[nq + i] = x_next[nq + i] + h2 * a[i];
      }
      const auto inner_stage = [&](T step, typename M::RedJac* j) {
        m.accel_red(xs, u, a, j);
        for (int i = 0; i < nq; ++i) {
          asum[i] += a[i];
          vsum[i] += T(2) * a[i];
          xs[i] = x_next[i] + step * xs[nq + i];
          xs[nq + i] = x_next[nq + i] + step * a[i];
        }
      };
      inner_stage(h2, &js[1]);
      inner_stage(h, &js[2]);
      m.accel_red(xs, u, a, &js[3]);
      for (int i = 0; i < nq; ++i) {
        x_next[i] += h * x_next[nq + i] + hh6 * asum[i];
        x_next[nq + i] += h6 * (vsum[i] + a[i]);
      }
    }
    m.sens_fixed_columns(dt_s, AB);
    // The compact columns that are not integrated: the identity's.
    for (int c = 0; c < M::kSensCols; ++c) {
      bool integrated = false;
      for (int j = 0; j < M::kRedCols; ++j) integrated = integrated || M::kRedCol[j] == c;
      if (integrated) continue;
      for (int r = 0; r < 2 * M::kRedQ; ++r)
        AB[reduced_row<M>(r) * kNw + M::kSensCol[c]] =
            M::kSensCol[c] == reduced_row<M>(r) ? T(1) : T(0);
    }
    const RedStep st{h, h2, h6, hh6};
    red_groups<M>(m, jac, st, AB, std::make_integer_sequence<int, red_group_count<M>()>{});
  }

  // integrate_sens() column by column on every row (a model with HasAllRowsSens, model.hpp):
  // integrate_sens_reduced() on the model's all-rows set, bit-identical to integrate_sens()
  // and complete (every row and column of AB written).
  template <class M = Model>
  static void integrate_sens_columns(const M& m, const T x[dim(kNx)], const T u[dim(kNu)], T dt_s,
                                     T x_next[dim(kNx)], T AB[dim(kNx * kNw)]) {
    const typename M::AllRows rows = m.all_rows();
    integrate_sens_reduced(rows, x, u, dt_s, x_next, AB);
  }

  // integrate_sens() on all kNw columns of the sensitivity.
  static void integrate_sens_full(const Model& m, const T x[dim(kNx)], const T u[dim(kNu)], T dt_s,
                                  T x_next[dim(kNx)], T AB[dim(kNx * kNw)]) {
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

  // integrate_sens() for a model with closed-form sensitivity columns (model.hpp): the same
  // RK4 recursion on the kSensCols integrated columns only, then both parts written to AB.
  // (Public as a reference for tests; integrate_sens() picks the cheapest path.)
  template <class M = Model>
  static void integrate_sens_compact(const M& m, const T x[dim(kNx)], const T u[dim(kNu)], T dt_s,
                                     T x_next[dim(kNx)], T AB[dim(kNx * kNw)]) {
    integrate_sens_compact_impl(m, x, u, dt_s, x_next, AB);
  }

 private:
  // Second-order models (model.hpp): x = [q; v], q' = v. RK4's stages then reduce to
  //   q_i = q + c_i h v_{i-1},  v_i = v + c_i h a_{i-1}   (c = 1/2, 1/2, 1)
  //   q+ = q + h v + h^2/6 (a1 + a2 + a3),  v+ = v + h/6 (a1 + 2 a2 + 2 a3 + a4)
  // (the same map as the textbook form, in exact arithmetic). The sensitivities follow the same
  // linear recursion; since a reads only the kAccDep rows, only those rows' stage values are
  // formed, and the RK4 combination touches kNx rows once per step instead of at every stage.
  template <class M = Model>
  static void integrate_second_order(const M& m, const T x[dim(kNx)], const T u[dim(kNu)], T dt_s,
                                     T x_next[dim(kNx)]) {
    constexpr int nq = M::kNq;
    static_assert(2 * nq == kNx, "second-order model: x = [q; v]");
    const T h = dt_s / T(kSteps);
    const T h2 = h * T(0.5);
    const T h6 = h / T(6);
    const T hh6 = h * h6;
    T xs[dim(kNx)];
    T a[dim(nq)];
    T asum[dim(nq)];  // a1 + a2 + a3
    T vsum[dim(nq)];  // a1 + 2 a2 + 2 a3
    for (int i = 0; i < kNx; ++i) x_next[i] = x[i];
    for (int s = 0; s < kSteps; ++s) {
      m.accel(x_next, u, a);
      for (int i = 0; i < nq; ++i) {
        asum[i] = a[i];
        vsum[i] = a[i];
        xs[i] = x_next[i] + h2 * x_next[nq + i];
        xs[nq + i] = x_next[nq + i] + h2 * a[i];
      }
      // Stages 2 and 3 weigh 2 in RK4's sums; the next stage's state is x + step * (this stage).
      const auto inner_stage = [&](T step) {
        m.accel(xs, u, a);
        for (int i = 0; i < nq; ++i) {
          asum[i] += a[i];
          vsum[i] += T(2) * a[i];
          xs[i] = x_next[i] + step * xs[nq + i];
          xs[nq + i] = x_next[nq + i] + step * a[i];
        }
      };
      inner_stage(h2);
      inner_stage(h);
      m.accel(xs, u, a);
      for (int i = 0; i < nq; ++i) {
        x_next[i] += h * x_next[nq + i] + hh6 * asum[i];
        x_next[nq + i] += h6 * (vsum[i] + a[i]);
      }
    }
  }

  // For each kAccDep entry d: the kAccDep index of its v row when d is a q row, -1 otherwise.
  template <class M>
  struct DepPartner {
    int idx[dim(M::kAccDeps)];
    bool complete;
    constexpr DepPartner() : idx(), complete(true) {
      for (int d = 0; d < M::kAccDeps; ++d) {
        idx[d] = -1;
        if (M::kAccDep[d] < M::kNq) {
          for (int e = 0; e < M::kAccDeps; ++e)
            if (M::kAccDep[e] == M::kAccDep[d] + M::kNq) idx[d] = e;
          if (idx[d] < 0) complete = false;
        }
      }
    }
  };

  template <class M = Model>
  static void integrate_sens_second_order(const M& m, const T x[dim(kNx)], const T u[dim(kNu)],
                                          T dt_s, T x_next[dim(kNx)], T AB[dim(kNx * kNw)]) {
    constexpr int nq = M::kNq;
    constexpr int nc = M::kSensCols;
    constexpr int nd = M::kAccDeps;
    static_assert(2 * nq == kNx, "second-order model: x = [q; v]");
    constexpr DepPartner<M> partner{};
    static_assert(partner.complete, "kAccDep: every q row needs its v row");
    const T h = dt_s / T(kSteps);
    const T h2 = h * T(0.5);
    const T h6 = h / T(6);
    const T hh6 = h * h6;
    T xs[dim(kNx)];
    T a[dim(nq)];
    T asum[dim(nq)];
    T vsum[dim(nq)];
    T S[dim(kNx * nc)];    // sensitivity of the compact columns at the step's start
    T D[2][dim(nd * nc)];  // stage values of the kAccDep rows of S (ping-pong)
    T dA[dim(nq * nc)];    // stage sensitivity of the acceleration
    T Asum[dim(nq * nc)];  // dA1 + dA2 + dA3
    T Vsum[dim(nq * nc)];  // dA1 + 2 dA2 + 2 dA3
    for (int i = 0; i < kNx; ++i) x_next[i] = x[i];
    for (int r = 0; r < kNx; ++r)
      for (int c = 0; c < nc; ++c) S[r * nc + c] = M::kSensCol[c] == r ? T(1) : T(0);
    // D_i[d] = S[row d] + ch * (q row: D_{i-1}[partner d]; v row: dA_{i-1}[row d - nq]).
    auto stage_rows = [&](const T* __restrict Dprev, T ch, T* __restrict Dnext) {
      for (int d = 0; d < nd; ++d) {
        const int r = M::kAccDep[d];
        const T* src = r < nq ? Dprev + partner.idx[d] * nc : dA + (r - nq) * nc;
        const T* s0 = S + r * nc;
        T* out = Dnext + d * nc;
        for (int c = 0; c < nc; ++c) out[c] = s0[c] + ch * src[c];
      }
    };
    for (int s = 0; s < kSteps; ++s) {
      for (int d = 0; d < nd; ++d)
        for (int c = 0; c < nc; ++c) D[0][d * nc + c] = S[M::kAccDep[d] * nc + c];
      m.accel_sens(x_next, u, D[0], a, dA);
      for (int i = 0; i < nq; ++i) {
        asum[i] = a[i];
        vsum[i] = a[i];
        xs[i] = x_next[i] + h2 * x_next[nq + i];
        xs[nq + i] = x_next[nq + i] + h2 * a[i];
      }
      for (int i = 0; i < nq * nc; ++i) {
        Asum[i] = dA[i];
        Vsum[i] = dA[i];
      }
      // Stages 2 and 3 weigh 2 in RK4's sums; the next stage's state is x + step * (this stage).
      const auto inner_stage = [&](T step) {
        for (int i = 0; i < nq; ++i) {
          asum[i] += a[i];
          vsum[i] += T(2) * a[i];
          xs[i] = x_next[i] + step * xs[nq + i];
          xs[nq + i] = x_next[nq + i] + step * a[i];
        }
        for (int i = 0; i < nq * nc; ++i) {
          Asum[i] += dA[i];
          Vsum[i] += T(2) * dA[i];
        }
      };
      stage_rows(D[0], h2, D[1]);
      m.accel_sens(xs, u, D[1], a, dA);
      inner_stage(h2);
      stage_rows(D[1], h2, D[0]);
      m.accel_sens(xs, u, D[0], a, dA);
      inner_stage(h);
      stage_rows(D[0], h, D[1]);
      m.accel_sens(xs, u, D[1], a, dA);
      for (int i = 0; i < nq; ++i) {
        x_next[i] += h * x_next[nq + i] + hh6 * asum[i];
        x_next[nq + i] += h6 * (vsum[i] + a[i]);
      }
      for (int i = 0; i < nq * nc; ++i) {
        S[i] += h * S[nq * nc + i] + hh6 * Asum[i];
        S[nq * nc + i] += h6 * (Vsum[i] + dA[i]);
      }
    }
    m.sens_fixed_columns(dt_s, AB);
    for (int r = 0; r < kNx; ++r)
      for (int c = 0; c < nc; ++c) AB[r * kNw + M::kSensCol[c]] = S[r * nc + c];
  }

  // integrate_sens_reduced()'s column groups: the kRedCols integrated columns, kW lanes per
  // group; the columns that vary in every row (j < kRedColsRot) and the others in separate
  // groups, so a group's rows either all vary or are the identity's.
  using RedLanes = Lanes<T>;
  static constexpr int kW = RedLanes::kW;
  struct RedStep {
    T h, h2, h6, hh6;
  };
  template <class M>
  static constexpr int red_group_count() {
    return (M::kRedColsRot + kW - 1) / kW + (M::kRedCols - M::kRedColsRot + kW - 1) / kW;
  }
  // Column (kRedCol index) of lane l of group g, or -1 (padding lane).
  template <class M>
  static constexpr int red_group_col(int g, int l) {
    constexpr int g_rot = (M::kRedColsRot + kW - 1) / kW;
    const int j = g < g_rot ? g * kW + l : M::kRedColsRot + (g - g_rot) * kW + l;
    const int end = g < g_rot ? M::kRedColsRot : M::kRedCols;
    return j < end ? j : -1;
  }
  // What group g's lanes hold, at compile time: initial values (the identity's), per
  // acceleration row whether it varies in some lane and whether some lane has a direct input
  // term on it, and the lanes with that input term.
  template <class M, int g>
  struct RedGroupInfo {
    T init[dim(2 * M::kRedQ)][dim(kW)];
    T in_mask[dim(M::kRedQ)][dim(kW)];
    bool varies[dim(M::kRedQ)];
    bool input[dim(M::kRedQ)];
    constexpr RedGroupInfo() : init(), in_mask(), varies(), input() {
      for (int l = 0; l < kW; ++l) {
        const int j = red_group_col<M>(g, l);
        const int c = j >= 0 ? M::kSensCol[M::kRedCol[j]] : -1;
        for (int r = 0; r < 2 * M::kRedQ; ++r) init[r][l] = c == reduced_row<M>(r) ? T(1) : T(0);
        for (int r = 0; r < M::kRedQ; ++r) {
          const bool in = j >= 0 && M::red_input_in(r, j);
          in_mask[r][l] = in ? T(1) : T(0);
          input[r] = input[r] || in;
          varies[r] = varies[r] || (j >= 0 && M::red_varies(r, j));
        }
      }
    }
  };

  template <class M, int... G>
  static void red_groups(const M& m, const typename M::RedJac* jac, const RedStep& st,
                         T AB[dim(kNx * kNw)], std::integer_sequence<int, G...>) {
    (red_group<M, G>(m, jac, st, AB), ...);
  }

  // The RK4 recursion of integrate_sens_second_order() on the reduced rows of the columns of
  // group g, entry for entry the same operations.
  template <class M, int g>
  static void red_group(const M& m, const typename M::RedJac* jac, const RedStep& st,
                        T AB[dim(kNx * kNw)]) {
    using V = typename RedLanes::V;
    constexpr int rq = M::kRedQ;
    static constexpr RedGroupInfo<M, g> info{};
    V S[dim(2 * rq)];
    V mask[dim(rq)];
    for (int r = 0; r < 2 * rq; ++r) S[r] = RedLanes::load(info.init[r]);
    for (int r = 0; r < rq; ++r) mask[r] = RedLanes::load(info.in_mask[r]);
    V* Sq = S;
    V* Sv = S + rq;
    const auto rhs = [&](const typename M::RedJac& j, const V* q, const V* v, V* dA) {
      M::red_sens(j, q, v, dA);
#pragma GCC unroll 8
      for (int r = 0; r < rq; ++r) {
        if (!info.input[r]) continue;
        if constexpr (kW == 1) {
          dA[r] += m.red_input(j, r);
        } else {
          dA[r] += m.red_input(j, r) * mask[r];
        }
      }
    };
    for (int s = 0; s < kSteps; ++s) {
      const typename M::RedJac* js = jac + 4 * s;
      V dA[dim(rq)], Asum[dim(rq)], Vsum[dim(rq)], Dq[dim(rq)], Dv[dim(rq)];
      rhs(js[0], Sq, Sv, dA);
#pragma GCC unroll 8
      for (int r = 0; r < rq; ++r) {
        Asum[r] = dA[r];
        Vsum[r] = dA[r];
        const bool var = info.varies[r];
        Dq[r] = var ? Sq[r] + st.h2 * Sv[r] : Sq[r];
        Dv[r] = var ? Sv[r] + st.h2 * dA[r] : Sv[r];
      }
      const auto inner = [&](const typename M::RedJac& j, T step) {
        rhs(j, Dq, Dv, dA);
#pragma GCC unroll 8
        for (int r = 0; r < rq; ++r) {
          Asum[r] += dA[r];
          Vsum[r] += T(2) * dA[r];
          if (info.varies[r]) {
            Dq[r] = Sq[r] + step * Dv[r];
            Dv[r] = Sv[r] + step * dA[r];
          }
        }
      };
      inner(js[1], st.h2);
      inner(js[2], st.h);
      rhs(js[3], Dq, Dv, dA);
#pragma GCC unroll 8
      for (int r = 0; r < rq; ++r) {
        if (!info.varies[r]) continue;
        Sq[r] += st.h * Sv[r] + st.hh6 * Asum[r];
        Sv[r] += st.h6 * (Vsum[r] + dA[r]);
      }
    }
    for (int r = 0; r < 2 * rq; ++r) {
      T out[dim(kW)];
      RedLanes::store(S[r], out);
      for (int l = 0; l < kW; ++l) {
        const int j = red_group_col<M>(g, l);
        if (j >= 0) AB[reduced_row<M>(r) * kNw + M::kSensCol[M::kRedCol[j]]] = out[l];
      }
    }
  }

  template <class M = Model>
  static void integrate_sens_compact_impl(const M& m, const T x[dim(kNx)], const T u[dim(kNu)],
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
