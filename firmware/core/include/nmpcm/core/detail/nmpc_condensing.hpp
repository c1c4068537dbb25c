// The NMPC's preparation phase: the relevant states R, integration with sensitivities and
// condensing (backward Lyapunov recursion, forward columns, soft rows, bounds, factorisation).
// Definitions of Nmpc (nmpc.hpp, the interface); included at its end.
#pragma once

#include "nmpcm/core/nmpc.hpp"

namespace nmpcm::core {

// R: the states with a cost weight or a soft bound, closed under the model's coupling (a state
// whose derivative depends on state j makes j relevant). A model without the
// state_coupling() hook (model.hpp) keeps all states.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::select_relevant_states(
    const Settings& c) {
  bool rel[dim(kNx)] = {};
  if constexpr (HasStateCoupling<Model>::value) {
    for (int i = 0; i < kNx; ++i) rel[i] = Qh_[i] != T(0) || QhN_[i] != T(0);
    for (int j = 0; j < c.num_soft; ++j) rel[c.soft[j].state] = true;
    for (bool grown = true; grown;) {
      grown = false;
      for (int i = 0; i < kNx; ++i) {
        if (!rel[i]) continue;
        for (int j = 0; j < kNx; ++j) {
          if (!rel[j] && Model::state_coupling(i, j)) rel[j] = grown = true;
        }
      }
    }
  } else {
    for (int i = 0; i < kNx; ++i) rel[i] = true;
  }
  red_ok_ = false;
  if constexpr (kReducedPossible) {
    // R inside the model's closed reduced set: R is that set, and prepare() integrates
    // only its sensitivity rows (Rk4::integrate_sens_reduced).
    bool inside = true;
    for (int i = 0; i < kNx; ++i) {
      bool in_red = false;
      for (int r = 0; r < kSmallNr; ++r) in_red = in_red || Integrator::reduced_row(r) == i;
      if (rel[i] && !in_red) inside = false;
    }
    if (inside) {
      red_ok_ = true;
      for (int i = 0; i < kNx; ++i) rel[i] = false;
      for (int r = 0; r < kSmallNr; ++r) rel[Integrator::reduced_row(r)] = true;
    }
  }
  nrel_ = 0;
  for (int i = 0; i < kNx; ++i) nrel_ += rel[i] ? 1 : 0;
  // Pad R to kSmallNr with irrelevant states (linearize_and_condense), or take all states.
  for (int i = 0; i < kNx && nrel_ < kSmallNr; ++i) {
    if (!rel[i]) {
      rel[i] = true;
      ++nrel_;
    }
  }
  if (nrel_ > kSmallNr) {
    for (int i = 0; i < kNx; ++i) rel[i] = true;
  }
  nrel_ = 0;
  for (int i = 0; i < kNx; ++i)
    if (rel[i]) rel_[nrel_++] = i;
}

// Integrate all intervals, condense the Hessian and the soft-constraint rows, on the
// relevant states R with their count as a compile-time size (kSmallNr when R fits in it,
// padded with irrelevant states: still exact, they only cost work; all kNx states otherwise).
// reduced: R is the model's reduced set (red_ok_) and only its rows of the sensitivities are
// formed; the other states are simulated (their gaps closed, see linearize_intervals).
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::linearize_and_condense(bool reduced) {
  if (nrel_ == kSmallNr) {
    linearize_and_condense_on<kSmallNr>(reduced);
  } else {
    linearize_and_condense_on<kNx>(false);
  }
}

// prepare()'s condensing: the integration, the backward recursion, the forward columns and
// the bounds; the phases in functions of their own are forced inline (no call, no copy).
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
template <int nr>
inline void Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::linearize_and_condense_on(bool reduced) {
  linearize_intervals<nr>(reduced);
  T* H = qp_.H();
  condense_backward<nr>(H);
  // Forward columns (R and the Packs as in condense_backward): G = Gamma_{k,n} =
  // A_{k-1}..A_{n+1} B_n (only one kept), the off-diagonal blocks H_{k-1,n} = B_{k-1}' L_k G
  // and the soft rows sign * G[state] of stage k. G holds the rows R only, compactly (row i
  // for state rel_[i], the soft states are in R). Here, not in a function of its own: forced
  // inline as one, GCC schedules its loops worse for the Cortex-M7 (+240 instructions/RTI).
  T* Aqp = qp_.row_store();
  T Ga[dim(nr * kNu)];
  T Gb[dim(nr * kNu)];
  T* G = Ga;  // this stage's G; G2 receives the next (the two swap)
  T* G2 = Gb;
  int rel[dim(nr)];  // R in a local: GCC keeps it apart from the stores to H and G
  for (int i = 0; i < nr; ++i) rel[i] = rel_[i];
  int soft_pos[dim(kMaxSoft)];
  for (int j = 0; j < ns_; ++j) {
    soft_pos[j] = 0;
    for (int i = 0; i < nr; ++i)
      if (rel_[i] == settings_.soft[j].state) soft_pos[j] = i;
  }
  for (int n = 0; n < N_; ++n) {
    const T* ABn = AB_ + n * kNx * kNw;
    for (int i = 0; i < nr; ++i)
      for (int a = 0; a < kNu; ++a) G[i * kNu + a] = ABn[rel_[i] * kNw + kNx + a];
    for (int k = n + 1; k <= N_; ++k) {
      for (int j = 0; j < ns_; ++j) {
        T* row = Aqp + soft_row_offset(k, j) + n * kNu;
        const T* gs = G + soft_pos[j] * kNu;
        for (int a = 0; a < kNu; ++a) row[a] = gs[a];
      }
      if (k - 1 > n) {
        // Row b of the block (row n nu + b of H, upper triangle): sum_i G[i][b] LtB[i][:].
        const T* ltb = ltb_store() + (k - 1) * kNu * kNx;
        T* hblk = H + n * kNu * kMaxVars + (k - 1) * kNu;
        bool done = false;
        if constexpr (kReducedPossible && nr == kSmallNr) {
          if (ab_reduced_) {
            Rows::block_reduced(G, ltb, hblk);
            done = true;
          }
        }
        if constexpr (kAllRowsPossible && nr == kNx) {
          AllRows::block_reduced(G, ltb, hblk);
          done = true;
        }
        if (!done) Rows::template block_general<nr>(G, ltb, hblk);
      }
      if (k < N_) {
        const T* ABk = AB_ + k * kNx * kNw;
        bool done = false;
        if constexpr (kReducedPossible && nr == kSmallNr) {
          if (ab_reduced_) {
            Rows::forward_reduced(ABk, G, G2);
            done = true;
          }
        }
        if constexpr (kAllRowsPossible && nr == kNx) {
          AllRows::forward_reduced(ABk, G, G2);
          done = true;
        }
        if (!done) Rows::template forward_general<nr>(ABk, rel, G, G2);
        T* const t = G;
        G = G2;
        G2 = t;
      }
    }
  }
  finish_condensing(H);
}

// [A_k B_k] (AB_) and the gaps phi(x_k, u_k) - x_{k+1} (gap_) of every interval.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
template <int nr>
__attribute__((always_inline)) inline void
Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::linearize_intervals(bool reduced) {
  const T ts = settings_.ts_s;
  ab_reduced_ = false;
  if constexpr (kReducedPossible && nr == kSmallNr) {
    if (reduced) {
      // Only the rows R of [A_k B_k]. The states outside R affect neither the cost, the soft
      // rows nor the dynamics of R: they follow a simulation of the iterate (x_{k+1} =
      // phi(x_k, u_k) on them, gaps zero, no step: compute_step()), so states() stays a
      // consistent trajectory without their sensitivities.
      ab_reduced_ = true;
      bool in_r[dim(kNx)] = {};
      for (int i = 0; i < nr; ++i) in_r[rel_[i]] = true;
      for (int k = 0; k < N_; ++k) {
        T xn[dim(kNx)];
        Integrator::integrate_sens_reduced(model_, xs_ + k * kNx, us_ + k * kNu, ts, xn,
                                           AB_ + k * kNx * kNw);
        T* xk1 = xs_ + (k + 1) * kNx;
        for (int i = 0; i < kNx; ++i) {
          if (in_r[i]) {
            gap_[k * kNx + i] = xn[i] - xk1[i];
          } else {
            xk1[i] = xn[i];
            gap_[k * kNx + i] = T(0);
          }
        }
      }
    }
  }
  if (!ab_reduced_) {
    for (int k = 0; k < N_; ++k) {
      T xn[dim(kNx)];
      // All rows: column by column where the model has the hook (the same bits).
      if constexpr (kAllRowsPossible) {
        Integrator::integrate_sens_columns(model_, xs_ + k * kNx, us_ + k * kNu, ts, xn,
                                           AB_ + k * kNx * kNw);
      } else {
        Integrator::integrate_sens(model_, xs_ + k * kNx, us_ + k * kNu, ts, xn,
                                   AB_ + k * kNx * kNw);
      }
      for (int i = 0; i < kNx; ++i) gap_[k * kNx + i] = xn[i] - xs_[(k + 1) * kNx + i];
    }
  }
}

// Only the relevant states R (configure(): the states the cost and the soft rows read,
// closed under the model's coupling) enter the condensed QP: rows R of A_k have nonzeros in
// the columns R only, so all products below run over R (8 of 12 states in the paper
// layout: z, vz, the angles and the rates). Ar, Br: rows/columns R of A_i, B_i.
// Backward Lyapunov recursion on R: L_N = QhN, L_i = Qh + A_i' L_{i+1} A_i (symmetric:
// the upper triangle is formed and mirrored); with it LtB_i = L_{i+1} B_i (nr x nu, the
// transpose of B_i' L_{i+1}) and the diagonal blocks H_ii = Rh + B_i' L_{i+1} B_i.
// The products run on rows of nu (or nr) values as one Pack (kernels/pack.hpp): one SSE
// register per 4 floats on x86, scalars on the Cortex-M7, the same sums either way.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
template <int nr>
__attribute__((always_inline)) inline void
Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::condense_backward(T* H) {
  using PU = Pack<T, kNu>;
  T L[dim(kNx * kNx)];
  T LA[dim(kNx * kNx)];
  for (int i = 0; i < nr * nr; ++i) L[i] = T(0);
  for (int i = 0; i < nr; ++i) L[i * nr + i] = QhN_[rel_[i]];
  for (int i = N_ - 1; i >= 0; --i) {
    T* ltb = ltb_store() + i * kNu * kNx;
    T* hdiag = H + i * kNu * kMaxVars + i * kNu;
    if constexpr (kReducedPossible && nr == kSmallNr && !PU::kVectorized) {
      if (ab_reduced_) {  // scalar lanes: everything in place, over the patterns
        const typename Rows::InPlaceAB A{AB_ + i * kNx * kNw};
        Rows::diag_block_reduced(A, L, Rh_, ltb, hdiag);
        if (i == 0) break;
        Rows::lyapunov_reduced(A, Qh_, L, LA);
        continue;
      }
    }
    if constexpr (kAllRowsPossible && nr == kNx && !PU::kVectorized) {
      // All rows (R = all states in order): in place, over the all-rows patterns.
      const typename AllRows::InPlaceAB A{AB_ + i * kNx * kNw};
      AllRows::diag_block_reduced(A, L, Rh_, ltb, hdiag);
      if (i == 0) break;
      AllRows::lyapunov_reduced(A, Qh_, L, LA);
      continue;
    }
    T Ar[dim(nr * nr)];
    T Br[dim(nr * kNu)];
    Rows::template gather_general<nr>(AB_ + i * kNx * kNw, rel_, Ar, Br);
    Rows::template diag_block_general<nr>(Br, L, Rh_, ltb, hdiag);
    if (i == 0) break;
    if constexpr (kReducedPossible && nr == kSmallNr) {
      if (ab_reduced_) {
        Rows::lyapunov_reduced(typename Rows::GatheredAB{Ar, Br}, Qh_, L, LA);
        continue;
      }
    }
    if constexpr (kAllRowsPossible && nr == kNx) {
      AllRows::lyapunov_reduced(typename AllRows::GatheredAB{Ar, Br}, Qh_, L, LA);
      continue;
    }
    Rows::template lyapunov_general<nr>(Ar, Qh_, rel_, L, LA);
  }
}

// The slack block of H, the input bounds of the step, and the QP's factorisation.
template <typename T, int kMaxHorizon, int kIntegratorSteps, class Model>
__attribute__((always_inline)) inline void
Nmpc<T, kMaxHorizon, kIntegratorSteps, Model>::finish_condensing(T* H) {
  // Slack block: diagonal 2 l2, no coupling with the inputs.
  const int s0 = N_ * kNu;
  for (int j = 0; j < ns_; ++j) {
    T* hr = H + (s0 + j) * kMaxVars;
    for (int c = s0 + j; c < nvars_; ++c) hr[c] = T(0);  // upper triangle only
    for (int r = 0; r < s0; ++r) H[r * kMaxVars + s0 + j] = T(0);
    hr[s0 + j] = T(2) * settings_.slack_l2;
  }
  // Input bounds of the step.
  T* lb = qp_.lb();
  T* ub = qp_.ub();
  for (int k = 0; k < N_; ++k) {
    for (int a = 0; a < kNu; ++a) {
      lb[k * kNu + a] = ulo_[a] - us_[k * kNu + a];
      ub[k * kNu + a] = uhi_[a] - us_[k * kNu + a];
    }
  }
  for (int j = 0; j < ns_; ++j) {
    lb[s0 + j] = T(0);
    ub[s0 + j] = kQpInfinity;
  }
  // H, A and the input bounds are final: factorise and re-add the warm-start active set
  // here, so feedback() only builds the gradient and bounds and iterates.
  qp_.prepare_factorization(warm_);
  prepared_ = true;
}

}  // namespace nmpcm::core
