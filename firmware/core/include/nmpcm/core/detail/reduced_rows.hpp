// The condensing's and the feedback's products on the relevant states R of the NMPC
// (Nmpc in nmpc.hpp): each structure-exploiting fast path for the model's reduced rows
// (Rk4::integrate_sens_reduced: rows R = Integrator::reduced_row(0..kSmallNr), A's and B's
// structural pattern known at compile time, Pattern) beside its reference twin, the plain
// general form over any R given at run time (rel). A fast path does the same sums in the same
// order as its twin, with the terms of structural zeros left out (the twin adds them as exact
// zeros or skips them at run time), so both give the same bits on the reduced rows.
//   fast path             twin                what
//   diag_block_reduced    diag_block_general  L B and the diagonal block Rh + B' L B
//   lyapunov_reduced      lyapunov_general    L <- Qh + A' L A
//   forward_reduced       forward_general     G <- A G (the forward columns Gamma)
//   block_reduced         block_general       an off-diagonal block G' L B
//   propagate_reduced     propagate_general   e_{k+1} = A e_k + gap_k (feedback)
//   adjoint_reduced       adjoint_general     lam_k += A' lam_{k+1} (feedback)
//   step_reduced          step_general        dx_{k+1} = A dx_k + B du_k + gap_k (feedback)
// Not for direct use outside the core: Nmpc is the interface.
#pragma once

#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/kernels/pack.hpp"
#include "nmpcm/core/model.hpp"

namespace nmpcm::core {

// Whether a model's reduced sensitivity rows (model.hpp, HasReducedSens) are nr states.
template <class Model>
constexpr bool reduced_sens_fits(int nr) {
  if constexpr (HasReducedSens<Model>::value) {
    return 2 * Model::kRedQ == nr;
  } else {
    return false;
  }
}

namespace detail {

// The model's all-rows set (model.hpp HasAllRowsSens), or the model itself without one.
template <class Model, bool = HasAllRowsSens<Model>::value>
struct AllRowsOf {
  using type = Model;
};
template <class Model>
struct AllRowsOf<Model, true> {
  using type = typename Model::AllRows;
};

// The rows of a row set (the reduced hooks' members, model.hpp HasReducedHooks), 0 without.
template <class Set>
constexpr int row_set_size() {
  if constexpr (HasReducedHooks<Set>::value) {
    return 2 * Set::kRedQ;
  } else {
    return 0;
  }
}

// T: scalar; Model, kSteps: the NMPC's model and integrator; kHStride: the row stride of the
// condensed Hessian (Nmpc::kMaxVars); Set: the row set the fast paths run on (its rows
// row(0..kNr) in the integrator's reduced_row order, its column structure from its hooks):
// the model's reduced rows (Set = Model, the paper layout), or all its rows (Set =
// Model::AllRows, model.hpp HasAllRowsSens: the full-state layout).
template <typename T, class Model, int kSteps, int kHStride, class Set = Model>
struct ReducedRows {
  using Integrator = Rk4<Model, kSteps>;
  static constexpr int kNx = Model::kNx;
  static constexpr int kNu = Model::kNu;
  static constexpr int kNw = kNx + kNu;
  // The relevant states R with their count as a compile-time size: kSmallNr when R fits in it
  // (padded with irrelevant states: still exact, they only cost work), all kNx otherwise.
  static constexpr int kSmallNr = kNx < 8 ? kNx : 8;
  // The model's reduced sensitivity rows as R: when they are kSmallNr states (the quadrotor: z,
  // the angles, vz, the rates).
  static constexpr bool kReducedPossible = reduced_sens_fits<Model>(kSmallNr);
  // The fast paths' row set: whether it has the hooks, its size, and its row i's state.
  static constexpr bool kSetOk = row_set_size<Set>() > 0;
  static constexpr int kNr = kSetOk ? row_set_size<Set>() : kSmallNr;
  static constexpr int row(int i) {
    if constexpr (kSetOk) {
      return Integrator::template reduced_row<Set>(i);
    } else {
      return i;
    }
  }

  // ---- The fast paths on the reduced rows ----

  // The structural pattern of A on the reduced rows R (R = Integrator::reduced_row order, what
  // Nmpc::configure() sets when R is the reduced set): A(i, j) can be nonzero only for i == j or
  // when x_i reads x_j through a chain of the model's state_coupling (over one interval, every
  // chain is taken); dense without state_coupling. An input column a of B on R is nonzero where the
  // model's red_varies says so (an input with no kRedCol column has the identity's column in
  // integrate_sens_reduced: zero).
  struct Pattern {
    bool nz[dim(kNr)][dim(kNr)];
    bool bz[dim(kNr)][dim(kNu)];  // pattern of B on R
    bool gz[dim(kNr)][dim(kNu)];  // pattern of G = Gamma_{k,n} on R
    constexpr Pattern() : nz(), bz(), gz() {
      bool reach[dim(kNx)][dim(kNx)] = {};  // reach[i][j]: x_i depends on x_j
      for (int i = 0; i < kNx; ++i) {
        for (int j = 0; j < kNx; ++j) {
          if constexpr (HasStateCoupling<Model>::value) {
            reach[i][j] = i == j || Model::state_coupling(i, j);
          } else {
            reach[i][j] = true;
          }
        }
      }
      for (int m = 0; m < kNx; ++m)  // transitive closure (Warshall)
        for (int i = 0; i < kNx; ++i)
          for (int j = 0; j < kNx; ++j) reach[i][j] = reach[i][j] || (reach[i][m] && reach[m][j]);
      if constexpr (kSetOk) {
        for (int i = 0; i < kNr; ++i)
          for (int j = 0; j < kNr; ++j) nz[i][j] = reach[row(i)][row(j)];
        // B on R: row i (q or v row of acceleration row i % kRedQ) in input a's column where
        // the model says that row varies (red_varies); G = A..A B: B's pattern through A's.
        for (int j = 0; j < Set::kRedCols; ++j) {
          const int a = Set::kSensCol[Set::kRedCol[j]] - kNx;
          if (a < 0) continue;
          for (int i = 0; i < kNr; ++i) bz[i][a] = Set::red_varies(i % Set::kRedQ, j);
        }
        for (int i = 0; i < kNr; ++i)
          for (int a = 0; a < kNu; ++a)
            for (int m = 0; m < kNr; ++m) gz[i][a] = gz[i][a] || (nz[i][m] && bz[m][a]);
      }
    }
  };

  // Rows l and l + kNr of a product with M over the reduced rows: out[j] = sum_k l[k] M(k, j)
  // and out[kCols + j] the same for the second row, j < kCols, over the k where on(k, j) (in
  // k order); each entry M(k, j) is read once for both rows.
  template <int kCols, class On, class Entry>
  __attribute__((always_inline)) static void two_rows_times(const T* l, On on, Entry m, T* out) {
    const T* l1 = l + kNr;
#pragma GCC unroll 12
    for (int j = 0; j < kCols; ++j) {
      T acc0 = T(0);
      T acc1 = T(0);
#pragma GCC unroll 12
      for (int k = 0; k < kNr; ++k) {
        if (on(k, j)) {
          const T x = m(k, j);
          acc0 += l[k] * x;
          acc1 += l1[k] * x;
        }
      }
      out[j] = acc0;
      out[kCols + j] = acc1;
    }
  }

  // One step of the backward Lyapunov recursion on the reduced rows, L <- Qh + A' L A (Ar: A
  // on R, LA: workspace), with A's structural pattern at compile time: the same sums in the
  // same order as lyapunov_general (structural zeros
  // skipped, the other zero entries add exact zeros). Where a Pack of kNr is scalars (the
  // Cortex-M7) L A is formed entry by entry over A's pattern too; with SSE by whole rows.
  // A(m, c): entry (m, c) of A on R.
  template <class AOf>
  __attribute__((always_inline)) static void lyapunov_reduced(const AOf& A, const T* Qh, T* L,
                                                              T* LA) {
    constexpr int nr = kNr;
    static constexpr Pattern pat{};
    using PR = Pack<T, nr>;
    if constexpr (PR::kVectorized) {
      for (int r = 0; r < nr; ++r) {
        PR acc = PR::zero();
        const T* lr = L + r * nr;
#pragma GCC unroll 12
        for (int m = 0; m < nr; ++m) acc.fma(lr[m], A.row(m));
        acc.store(LA + r * nr);
      }
    } else {
      // Two rows of L at a time: each entry A(m, c) is loaded once for both (the same sums
      // per entry of LA).
      static_assert(nr % 2 == 0, "rows in pairs");
      for (int r = 0; r < nr; r += 2) {
        two_rows_times<nr>(
            L + r * nr, [](int m, int c) { return pat.nz[m][c]; },
            [&A](int m, int c) { return A(m, c); }, LA + r * nr);
      }
    }
#pragma GCC unroll 12
    for (int r = 0; r < nr; ++r) {
      PR acc = PR::zero();
#pragma GCC unroll 12
      for (int m = 0; m < nr; ++m) {
        if (pat.nz[m][r]) acc.fma_from(r, A(m, r), LA + m * nr);
      }
      T* lr = L + r * nr;
      lr[r] = acc[r] + Qh[row(r)];
      for (int c = r + 1; c < nr; ++c) lr[c] = L[c * nr + r] = acc[c];
    }
  }

  // A and B on R: gathered (Ar, Br: rows of nr and nu, what Packs of rows read), or read in
  // place from stage i's [A B] with the reduced rows' map at compile time.
  struct GatheredAB {
    const T* Ar;
    const T* Br;
    T operator()(int m, int c) const { return Ar[m * kNr + c]; }
    const T* row(int m) const { return Ar + m * kNr; }
    T b(int r, int a) const { return Br[r * kNu + a]; }
  };
  struct InPlaceAB {
    const T* AB;
    T operator()(int m, int c) const { return AB[row(m) * kNw + row(c)]; }
    T b(int r, int a) const { return AB[row(r) * kNw + kNx + a]; }
  };

  // L B (into ltb, transposed: nr x nu) and the diagonal block Rh + B' L B (upper triangle
  // into hdiag, rows kHStride apart) on the reduced rows with scalar lanes (Pack<T, nu> not
  // vectorised): B's structural zeros and the lower triangle left out; the same sums in the
  // same order as diag_block_general.
  static void diag_block_reduced(const InPlaceAB& A, const T* L, const T* Rh, T* ltb, T* hdiag) {
    constexpr int nr = kNr;
    static constexpr Pattern pat{};
    // Two rows of L at a time: each entry of B is loaded once for both.
    static_assert(nr % 2 == 0, "rows in pairs");
    for (int c = 0; c < nr; c += 2) {
      two_rows_times<kNu>(
          L + c * nr, [](int r, int a) { return pat.bz[r][a]; },
          [&A](int r, int a) { return A.b(r, a); }, ltb + c * kNu);
    }
#pragma GCC unroll 4
    for (int a = 0; a < kNu; ++a) {
#pragma GCC unroll 4
      for (int b = a; b < kNu; ++b) {
        T acc = a == b ? Rh[a] : T(0);
#pragma GCC unroll 12
        for (int r = 0; r < nr; ++r) {
          if (pat.bz[r][b]) acc += ltb[r * kNu + a] * A.b(r, b);
        }
        hdiag[a * kHStride + b] = acc;
      }
    }
  }

  // G2 = A_k G on the reduced rows with the pattern and the row map known at compile time
  // (the condensing's forward products when AB holds the reduced rows only): the same sums in the
  // same order as forward_general (which skips the entries that are zero at run time; the
  // structural zeros skipped here are among them, the others add exact zeros).
  static void forward_reduced(const T* ABk, const T* G, T* G2) {
    static constexpr Pattern pat{};
    using PU = Pack<T, kNu>;
    if constexpr (PU::kVectorized) {
#pragma GCC unroll 12
      for (int i = 0; i < kNr; ++i) {
        PU acc = PU::zero();
        const T* arow = ABk + row(i) * kNw;
#pragma GCC unroll 12
        for (int m = 0; m < kNr; ++m) {
          if (!pat.nz[i][m]) continue;
          acc.fma(arow[row(m)], G + m * kNu);
        }
        acc.store(G2 + i * kNu);
      }
    } else {  // scalar lanes: G's structural zeros skipped too
      // kB rows at a time: each entry of G is loaded once for all of them.
      constexpr int kB = 4;
      static_assert(kNr % kB == 0, "rows in blocks");
#pragma GCC unroll 12
      for (int i = 0; i < kNr; i += kB) {
        const T* arow[dim(kB)];
        for (int b = 0; b < kB; ++b) arow[b] = ABk + row(i + b) * kNw;
#pragma GCC unroll 4
        for (int a = 0; a < kNu; ++a) {
          T acc[dim(kB)];
          for (int b = 0; b < kB; ++b) acc[b] = T(0);
#pragma GCC unroll 12
          for (int m = 0; m < kNr; ++m) {
            bool any = false;
            for (int b = 0; b < kB; ++b) any = any || (pat.nz[i + b][m] && pat.gz[m][a]);
            if (!any) continue;
            const T g = G[m * kNu + a];
#pragma GCC unroll 3
            for (int b = 0; b < kB; ++b) {
              if (pat.nz[i + b][m] && pat.gz[m][a]) acc[b] += arow[b][row(m)] * g;
            }
          }
          for (int b = 0; b < kB; ++b) G2[(i + b) * kNu + a] = acc[b];
        }
      }
    }
  }

  // The feedback's recursions on the reduced rows with A's pattern at compile time (see
  // forward_reduced): e_{k+1} = A_k e_k + gap_k on R, and lam2 += A_k' lam; the same sums in the
  // same order as propagate_general and adjoint_general, the structural zeros' terms left out.
  static void propagate_reduced(const T* AB, const T* gap, const T* ek, T* en) {
    static constexpr Pattern pat{};
#pragma GCC unroll 12
    for (int i = 0; i < kNr; ++i) {
      const int r = row(i);
      T acc = gap[r];
#pragma GCC unroll 12
      for (int j = 0; j < kNr; ++j) {
        if (pat.nz[i][j]) acc += AB[r * kNw + row(j)] * ek[row(j)];
      }
      en[r] = acc;
    }
  }
  static void adjoint_reduced(const T* AB, const T* lam, T* lam2) {
    static constexpr Pattern pat{};
#pragma GCC unroll 12
    for (int i = 0; i < kNr; ++i) {
      const T l = lam[i];
      const T* arow = AB + row(i) * kNw;
#pragma GCC unroll 12
      for (int j = 0; j < kNr; ++j) {
        if (pat.nz[i][j]) lam2[j] += arow[row(j)] * l;
      }
    }
  }

  // The state step dn = A_k dk + B_k du + gap_k on R (dk, dn, gap: kNx values by state): the
  // same sums in the same order as step_general, the structural zeros of A and B left out.
  static void step_reduced(const T* __restrict AB, const T* __restrict gap, const T* __restrict dk,
                           const T* __restrict du, T* __restrict dn) {
    static constexpr Pattern pat{};
#pragma GCC unroll 12
    for (int i = 0; i < kNr; ++i) {
      const int r = row(i);
      const T* arow = AB + r * kNw;
      T acc = gap[r];
#pragma GCC unroll 12
      for (int j = 0; j < kNr; ++j) {
        if (pat.nz[i][j]) acc += arow[row(j)] * dk[row(j)];
      }
#pragma GCC unroll 4
      for (int a = 0; a < kNu; ++a) {
        if (pat.bz[i][a]) acc += arow[kNx + a] * du[a];
      }
      dn[r] = acc;
    }
  }

  // The block H_{n,k-1} = G' LtB_{k-1} (rows n nu + b, b < nu; hblk: its first entry in H)
  // with G's structural zeros skipped: the same sums in the same order as block_general.
  static void block_reduced(const T* G, const T* ltb, T* hblk) {
    static constexpr Pattern pat{};
    using PU = Pack<T, kNu>;
    PU hb[dim(kNu)];
    for (int b = 0; b < kNu; ++b) hb[b] = PU::zero();
#pragma GCC unroll 12
    for (int i = 0; i < kNr; ++i) {
      const PU li = PU::load(ltb + i * kNu);
#pragma GCC unroll 4
      for (int b = 0; b < kNu; ++b) {
        if (pat.gz[i][b]) hb[b].fma(G[i * kNu + b], li);
      }
    }
    for (int b = 0; b < kNu; ++b) hb[b].store(hblk + b * kHStride);
  }

  // ---- The reference twins: the plain general forms over the relevant states rel[0..nr) ----
  // (Nmpc's condensing and feedback run them for every R that is not the reduced set, and for
  // the reduced set where a Pack of nu is a vector; tests/core/test_reduced_rows.cpp compares
  // every fast path above with its twin bit for bit.) In all of them: ABk is stage k's
  // [A_k B_k] (kNx x kNw, row-major); Ar, Br are A_k, B_k on R, gathered (nr x nr, nr x kNu).

  // Ar, Br: rows and columns rel of A_k, rows rel of B_k.
  template <int nr>
  __attribute__((always_inline)) static void gather_general(const T* ABk, const int* rel, T* Ar,
                                                            T* Br) {
    for (int r = 0; r < nr; ++r) {
      const T* row = ABk + rel[r] * kNw;
      for (int c = 0; c < nr; ++c) Ar[r * nr + c] = row[rel[c]];
      for (int a = 0; a < kNu; ++a) Br[r * kNu + a] = row[kNx + a];
    }
  }

  // L B (into ltb, nr x nu) and the diagonal block Rh + B' L B (upper triangle into hdiag,
  // rows kHStride apart): the twin of diag_block_reduced.
  template <int nr>
  __attribute__((always_inline)) static void diag_block_general(const T* Br, const T* L,
                                                                const T* Rh, T* ltb, T* hdiag) {
    using PU = Pack<T, kNu>;
    for (int c = 0; c < nr; ++c) {
      PU acc = PU::zero();
      const T* lc = L + c * nr;  // L symmetric: (L B)[c][:] = sum_r L[c][r] B[r][:]
      for (int r = 0; r < nr; ++r) acc.fma(lc[r], Br + r * kNu);
      acc.store(ltb + c * kNu);
    }
    for (int a = 0; a < kNu; ++a) {
      T init[dim(kNu)] = {};
      init[a] = Rh[a];
      PU acc = PU::load(init);
      for (int r = 0; r < nr; ++r) acc.fma(ltb[r * kNu + a], Br + r * kNu);
      T* hrow = hdiag + a * kHStride;
      hrow[a] = acc[a];
      for (int b = a + 1; b < kNu; ++b) hrow[b] = acc[b];  // the QP reads the upper triangle
    }
  }

  // L <- Qh + A' L A on R (Qh indexed by state, rel[r] for row r; LA: workspace): the twin of
  // lyapunov_reduced.
  template <int nr>
  __attribute__((always_inline)) static void lyapunov_general(const T* Ar, const T* Qh,
                                                              const int* rel, T* L, T* LA) {
    using PR = Pack<T, nr>;
    // LA = L * A by contiguous rows: LA[r][:] = sum_m L[r][m] A[m][:].
    for (int r = 0; r < nr; ++r) {
      PR acc = PR::zero();
      const T* lr = L + r * nr;
      for (int m = 0; m < nr; ++m) acc.fma(lr[m], Ar + m * nr);
      acc.store(LA + r * nr);
    }
    // L = Qh + A' LA: row r = sum_m A[m][r] LA[m][:], upper triangle (columns >= r; a
    // vector pack forms the whole row), then mirrored.
    for (int r = 0; r < nr; ++r) {
      PR acc = PR::zero();
      for (int m = 0; m < nr; ++m) {
        const T a = Ar[m * nr + r];
        if (a == T(0)) continue;  // structural zeros of A (about half for the quadrotor)
        acc.fma_from(r, a, LA + m * nr);
      }
      T* lr = L + r * nr;
      lr[r] = acc[r] + Qh[rel[r]];
      for (int c = r + 1; c < nr; ++c) lr[c] = L[c * nr + r] = acc[c];
    }
  }

  // G2 = A_k G on R (G, G2: nr x nu), the entries of A that are zero at run time skipped: the
  // twin of forward_reduced.
  template <int nr>
  __attribute__((always_inline)) static void forward_general(const T* ABk, const int* rel,
                                                             const T* G, T* G2) {
    using PU = Pack<T, kNu>;
    for (int i = 0; i < nr; ++i) {
      PU acc = PU::zero();
      const T* arow = ABk + rel[i] * kNw;
      for (int m = 0; m < nr; ++m) {
        const T a = arow[rel[m]];
        if (a == T(0)) continue;
        acc.fma(a, G + m * kNu);
      }
      acc.store(G2 + i * kNu);
    }
  }

  // The block G' LtB (rows kHStride apart from hblk): the twin of block_reduced.
  template <int nr>
  __attribute__((always_inline)) static void block_general(const T* G, const T* ltb, T* hblk) {
    using PU = Pack<T, kNu>;
    PU hb[dim(kNu)];
    for (int b = 0; b < kNu; ++b) hb[b] = PU::zero();
    for (int i = 0; i < nr; ++i) {
      const PU li = PU::load(ltb + i * kNu);
      const T* gi = G + i * kNu;
      for (int b = 0; b < kNu; ++b) hb[b].fma(gi[b], li);
    }
    for (int b = 0; b < kNu; ++b) hb[b].store(hblk + b * kHStride);
  }

  // en = A_k ek + gap on R (ek, en, gap: kNx values, indexed by state): the twin of
  // propagate_reduced.
  template <int nr>
  __attribute__((always_inline)) static void propagate_general(const T* ABk, const int* rel,
                                                               const T* gap, const T* ek, T* en) {
    for (int i = 0; i < nr; ++i) {
      const int r = rel[i];
      T acc = gap[r];
      for (int j = 0; j < nr; ++j) acc += ABk[r * kNw + rel[j]] * ek[rel[j]];
      en[r] = acc;
    }
  }

  // dn = A_k dk + B_k du + gap on R (by state): the twin of step_reduced.
  template <int nr>
  __attribute__((always_inline)) static void step_general(const T* ABk, const int* rel,
                                                          const T* gap, const T* dk, const T* du,
                                                          T* dn) {
    for (int i = 0; i < nr; ++i) {
      const int r = rel[i];
      T acc = gap[r];
      for (int j = 0; j < nr; ++j) acc += ABk[r * kNw + rel[j]] * dk[rel[j]];
      for (int a = 0; a < kNu; ++a) acc += ABk[r * kNw + kNx + a] * du[a];
      dn[r] = acc;
    }
  }

  // lam2 += A_k' lam on R (lam, lam2: nr values, index i for state rel[i]): the twin of
  // adjoint_reduced.
  template <int nr>
  __attribute__((always_inline)) static void adjoint_general(const T* ABk, const int* rel,
                                                             const T* lam, T* lam2) {
    for (int i = 0; i < nr; ++i) {
      const T l = lam[i];
      const T* arow = ABk + rel[i] * kNw;
      for (int j = 0; j < nr; ++j) lam2[j] += arow[rel[j]] * l;
    }
  }
};

}  // namespace detail
}  // namespace nmpcm::core
