// The model concept the NMPC and its integrator are written against, so that
// another vehicle can be added without touching the solver.
//
// A model M provides (T = M::Scalar):
//   static constexpr int kNx, kNu;           state and input sizes
//   void f(const T x[kNx], const T u[kNu], T xdot[kNx]) const;
//       continuous-time dynamics xdot = f(x, u)
//   void jacobians(const T x[kNx], const T u[kNu], T dfdx[kNx * kNx], T dfdu[kNx * kNu]) const;
//       dense Jacobians (row-major), for tests and generic tools
//   void f_sens(const T x[kNx], const T u[kNu], const T S[kNx * (kNx + kNu)],
//               T xdot[kNx], T dS[kNx * (kNx + kNu)]) const;
//       xdot = f(x, u) and dS = df/dx * S + df/du * [0 I]: the right-hand side of the
//       forward sensitivity equations for S = d x / d(x0, u). This is where a model
//       exploits its sparsity (identity blocks, zero blocks); the integrator stays generic.
//   void input_bounds(T lo[kNu], T hi[kNu]) const;   hard input bounds
// and optionally
//   static constexpr bool state_coupling(int i, int j);   can f_i depend on x_j (df/dx pattern)
//   void f_sens_structured(x, u, S, xdot, dS) const;
//       f_sens() for the S the integrator passes (d x / d(x0, u) started from [I 0]), free to
//       skip the columns that are structurally zero in such an S. Rk4 uses it when present
//       (call_f_sens below), f_sens() otherwise.
//   static constexpr int kSensCols; static constexpr int kSensCol[kSensCols];
//   void f_sens_compact(x, u, S, xdot, dS) const;   S, dS: kNx x kSensCols
//   void sens_fixed_columns(T dt_s, T AB[kNx * kNw]) const;
//       a model whose sensitivity has columns known in closed form (for the quadrotor those of
//       the initial position and velocity) integrates only the other columns kSensCol
//       (f_sens_compact: f_sens restricted to them) and writes the known ones itself; Rk4
//       takes this path when all three are present (HasCompactSens below).
//   Second-order structure, on top of the compact hooks (HasSecondOrderSens below):
//   static constexpr int kNq;                x = [q (kNq); v (kNx - kNq = kNq)], q' = v exactly
//   static constexpr int kAccDeps; static constexpr int kAccDep[kAccDeps];
//       the rows of x the acceleration v' = a(x, u) depends on (for each q row in the list
//       its v row must be in it too)
//   void accel(x, u, T a[kNq]) const;        a(x, u)
//   void accel_sens(x, u, const T Sd[kAccDeps * kSensCols], T a[kNq], T dA[kNq * kSensCols]) const;
//       a and dA = da/dx S + da/du [0 I] on the compact columns, Sd the kAccDep rows of S.
//   Rk4 then uses the second-order form of RK4 (q_next = q + h v + h^2/6 (a1 + a2 + a3)) and
//   carries the stage sensitivities of the kAccDep rows only.
#pragma once

#include <cmath>

#include <cstddef>
#include <type_traits>
#include <utility>

namespace nmpcm::core {

// Array extent from an int size. Sizes are int (they mix with int loop indices); an extent
// that depends on a template parameter would otherwise be an implicit sign conversion.
constexpr size_t dim(int n) {
  return static_cast<size_t>(n);
}

// Generic f_sens from the dense Jacobians, for models that do not hand-code the product.
// dS (nx x nw) = A (nx x nx) * S (nx x nw) + [0 | B] with nw = nx + nu.
template <class Model>
void dense_f_sens(const Model& model, const typename Model::Scalar* x,
                  const typename Model::Scalar* u, const typename Model::Scalar* S,
                  typename Model::Scalar* xdot, typename Model::Scalar* dS) {
  using T = typename Model::Scalar;
  constexpr int nx = Model::kNx;
  constexpr int nu = Model::kNu;
  constexpr int nw = nx + nu;
  T A[dim(nx * nx)];
  T B[dim(nx * nu)];
  model.f(x, u, xdot);
  model.jacobians(x, u, A, B);
  for (int r = 0; r < nx; ++r) {
    for (int c = 0; c < nw; ++c) {
      T acc = c >= nx ? B[r * nu + (c - nx)] : T(0);
      for (int k = 0; k < nx; ++k) acc += A[r * nx + k] * S[k * nw + c];
      dS[r * nw + c] = acc;
    }
  }
}

// Detection of Model::f_sens_structured.
template <class Model, class = void>
struct HasStructuredSens : std::false_type {};
template <class Model>
struct HasStructuredSens<Model, std::void_t<decltype(std::declval<const Model&>().f_sens_structured(
                                    static_cast<const typename Model::Scalar*>(nullptr),
                                    static_cast<const typename Model::Scalar*>(nullptr),
                                    static_cast<const typename Model::Scalar*>(nullptr),
                                    static_cast<typename Model::Scalar*>(nullptr),
                                    static_cast<typename Model::Scalar*>(nullptr)))>>
    : std::true_type {};

// Detection of the compact-sensitivity hooks.
template <class Model, class = void>
struct HasCompactSens : std::false_type {};
template <class Model>
struct HasCompactSens<Model, std::void_t<decltype(Model::kSensCols), decltype(Model::kSensCol[0]),
                                         decltype(std::declval<const Model&>().f_sens_compact(
                                             static_cast<const typename Model::Scalar*>(nullptr),
                                             static_cast<const typename Model::Scalar*>(nullptr),
                                             static_cast<const typename Model::Scalar*>(nullptr),
                                             static_cast<typename Model::Scalar*>(nullptr),
                                             static_cast<typename Model::Scalar*>(nullptr))),
                                         decltype(std::declval<const Model&>().sens_fixed_columns(
                                             typename Model::Scalar(0),
                                             static_cast<typename Model::Scalar*>(nullptr)))>>
    : std::true_type {};

// Detection of the second-order hooks.
template <class Model, class = void>
struct HasSecondOrderSens : std::false_type {};
template <class Model>
struct HasSecondOrderSens<
    Model, std::void_t<decltype(Model::kNq), decltype(Model::kAccDeps), decltype(Model::kAccDep[0]),
                       decltype(std::declval<const Model&>().accel(
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<typename Model::Scalar*>(nullptr))),
                       decltype(std::declval<const Model&>().accel_sens(
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<typename Model::Scalar*>(nullptr),
                           static_cast<typename Model::Scalar*>(nullptr)))>>
    : std::bool_constant<HasCompactSens<Model>::value> {};

// Detection of the reduced-sensitivity hooks (on top of the second-order ones):
//   static constexpr int kRedQ; static constexpr int kRedQRow[kRedQ];
//       q rows whose sensitivities, with those of their v rows, form a closed subsystem: the
//       accelerations of kRedQRow depend only on these 2 kRedQ states (and u). (For the
//       quadrotor: z, the angles, vz and the rates.)
//   static constexpr int kRedCols, kRedCol[kRedCols];  the integrated columns (kSensCol
//       indices); the other compact columns are the identity's on the reduced rows;
//   static constexpr bool red_varies(r, j);  whether acceleration row r (kRedQRow order)
//       varies in column kRedCol[j] (where it does not, the rows keep the identity's values);
//   static constexpr bool red_input_in(r, j);  whether acceleration row r has a direct input
//       term in column j;
//   struct RedJac;  void accel_red(x, u, T a[kNq], RedJac*) const;  a in full and the
//       reduced rows' Jacobian at (x, u);
//   template <class V> static void red_sens(const RedJac&, const V q[kRedQ],
//       const V v[kRedQ], V dA[kRedQ]);  the accelerations' sensitivities in one column (or
//       lanes of columns) from the q and v rows' stage values, without the input terms;
//   T red_input(const RedJac&, int r) const;  the input term of acceleration row r.
// Rk4::integrate_sens_reduced() then forms only those 2 kRedQ rows of the sensitivity, column
// by column; the NMPC uses it when its cost and soft bounds read only these states.
template <class Model, class = void>
struct HasReducedHooks : std::false_type {};
template <class Model>
struct HasReducedHooks<
    Model, std::void_t<decltype(Model::kRedQ), decltype(Model::kRedQRow[0]),
                       decltype(Model::kRedCols), decltype(Model::kRedCol[0]),
                       decltype(Model::red_varies(0, 0)), decltype(Model::red_input_in(0, 0)),
                       decltype(std::declval<const Model&>().accel_red(
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<typename Model::Scalar*>(nullptr),
                           static_cast<typename Model::RedJac*>(nullptr))),
                       decltype(Model::template red_sens<typename Model::Scalar>(
                           std::declval<const typename Model::RedJac&>(),
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<const typename Model::Scalar*>(nullptr),
                           static_cast<typename Model::Scalar*>(nullptr))),
                       decltype(std::declval<const Model&>().red_input(
                           std::declval<const typename Model::RedJac&>(), 0))>> : std::true_type {};
template <class Model>
struct HasReducedSens
    : std::bool_constant<HasReducedHooks<Model>::value && HasSecondOrderSens<Model>::value> {};

// Detection of the all-rows hook (on top of the reduced ones): Model::AllRows, a row set with
// the reduced hooks' members (kRedQ = kNq, kRedQRow = 0..kNq-1, and the rest as above, plus
// kNx, kNu, kNq, kSensCols, kSensCol and sens_fixed_columns) covering every state, and
// `AllRows all_rows() const`. Rk4::integrate_sens_columns() then forms every row of the
// sensitivity column by column; the NMPC uses it and the condensing's compile-time patterns
// (detail/reduced_rows.hpp) when it condenses on all states.
template <class Model, class = void>
struct HasAllRowsSens : std::false_type {};
template <class Model>
struct HasAllRowsSens<
    Model, std::void_t<typename Model::AllRows, decltype(std::declval<const Model&>().all_rows())>>
    : std::bool_constant<HasReducedSens<Model>::value &&
                         HasReducedHooks<typename Model::AllRows>::value &&
                         2 * Model::AllRows::kRedQ == Model::kNx> {};

// Detection of Model::state_coupling(i, j): static constexpr, true when f_i can depend on x_j
// (the structural pattern of df/dx). The NMPC condenses on the states its cost and
// constraints can see through it.
template <class Model, class = void>
struct HasStateCoupling : std::false_type {};
template <class Model>
struct HasStateCoupling<Model, std::void_t<decltype(Model::state_coupling(0, 0))>>
    : std::true_type {};

// Model::kAngleState (optional): the index of a state that lives on the circle (the
// quadrotor's yaw). The NMPC takes that state's cost residual wrapped to [-pi, pi], so a
// reference across +-pi is reached the short way. -1 (the default): none.
template <class Model, class = void>
struct AngleState : std::integral_constant<int, -1> {};
template <class Model>
struct AngleState<Model, std::void_t<decltype(Model::kAngleState)>>
    : std::integral_constant<int, Model::kAngleState> {};

// A residual of the angle state wrapped to [-pi, pi]: unchanged (bit for bit) inside it.
// Far outside it (an untrusted reference or a diverged iterate) one fmod first, so the loops
// below run at most a few times; a non-finite residual is returned as it is (the NMPC's
// NaN checks see it).
template <typename T>
T wrap_residual(T d) {
  const T pi = T(3.14159265358979323846);
  if (!(std::fabs(d) < T(16) * pi)) {
    if (!std::isfinite(d)) return d;
    d = std::fmod(d, T(2) * pi);
  }
  while (d > pi) d -= T(2) * pi;
  while (d < -pi) d += T(2) * pi;
  return d;
}

// The sensitivity right-hand side the integrator uses: the structured one when the model has it.
template <class Model>
void call_f_sens(const Model& model, const typename Model::Scalar* x,
                 const typename Model::Scalar* u, const typename Model::Scalar* S,
                 typename Model::Scalar* xdot, typename Model::Scalar* dS) {
  if constexpr (HasStructuredSens<Model>::value) {
    model.f_sens_structured(x, u, S, xdot, dS);
  } else {
    model.f_sens(x, u, S, xdot, dS);
  }
}

}  // namespace nmpcm::core
