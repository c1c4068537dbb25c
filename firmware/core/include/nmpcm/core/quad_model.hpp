// The paper's 12-state Euler-angle quadrotor (DESIGN.md) as a model for the NMPC
// (see model.hpp for the concept). x = [x y z phi theta psi vx vy vz phid thetad psid]
// (world ENU position and velocity, ZYX Euler angles and their rates), u = [U1 U2 U3 U4]
// (total thrust [N], roll/pitch/yaw torques [N m]).
#pragma once

#include <math.h>  // sincosf / sincos (GNU extension; _GNU_SOURCE on newlib)
#include <cmath>

#include "nmpcm/core/kernels/pack.hpp"
#include "nmpcm/core/quad_params.hpp"

namespace nmpcm::core {

// sin and cos of one angle with one range reduction where the C library has sincos (glibc;
// newlib with _GNU_SOURCE: the cross builds define it); std::sin and std::cos otherwise.
// (GCC forms the same call on glibc from a sin/cos pair by itself; newlib builds do not.)
#if defined(__GLIBC__) || (defined(__NEWLIB__) && defined(_GNU_SOURCE))
inline void sin_cos(float x, float* s, float* c) {
  ::sincosf(x, s, c);
}
inline void sin_cos(double x, double* s, double* c) {
  ::sincos(x, s, c);
}
#else
template <typename T>
inline void sin_cos(T x, T* s, T* c) {
  *s = std::sin(x);
  *c = std::cos(x);
}
#endif

template <typename T>
class QuadModel {
 public:
  using Scalar = T;
  static constexpr int kNx = kStateSize;
  static constexpr int kNu = kInputSize;
  static constexpr int kNw = kNx + kNu;     // columns of the sensitivity matrix [dx/dx0 dx/du]
  static constexpr int kAngleState = kPsi;  // yaw: cost residuals on the circle (model.hpp)

  // Run-time model parameters (Config.mass_kg changes mass_kg).
  struct Params {
    T mass_kg;
    T gravity_mps2;
    T ixx_kgm2;
    T iyy_kgm2;
    T izz_kgm2;
    T u1_min_N;  // hard bounds on the inputs
    T u1_max_N;
    T torque_max_Nm;  // |U2..U4|
  };

  // The paper's parameters from QuadParams.
  static Params default_params() {
    const QuadParams q{};
    return Params{T(q.mass_kg),  T(q.gravity_mps2), T(q.ixx_kgm2), T(q.iyy_kgm2),
                  T(q.izz_kgm2), T(q.u1_min_N),     T(q.u1_max_N), T(q.torque_max_Nm)};
  }

  QuadModel() { set_params(default_params()); }

  // False (and nothing changed) if a parameter is not finite/positive or the bounds are empty.
  bool set_params(const Params& p) {
    const bool ok =
        p.mass_kg > T(0) && p.gravity_mps2 >= T(0) && p.ixx_kgm2 > T(0) && p.iyy_kgm2 > T(0) &&
        p.izz_kgm2 > T(0) && p.u1_min_N <= p.u1_max_N && p.torque_max_Nm >= T(0) &&
        std::isfinite(p.mass_kg) && std::isfinite(p.ixx_kgm2) && std::isfinite(p.iyy_kgm2) &&
        std::isfinite(p.izz_kgm2) && std::isfinite(p.u1_max_N) && std::isfinite(p.torque_max_Nm);
    if (!ok) return false;
    p_ = p;
    inv_m_ = T(1) / p.mass_kg;
    inv_ixx_ = T(1) / p.ixx_kgm2;
    inv_iyy_ = T(1) / p.iyy_kgm2;
    inv_izz_ = T(1) / p.izz_kgm2;
    a_phi_ = (p.iyy_kgm2 - p.izz_kgm2) * inv_ixx_;
    a_theta_ = (p.izz_kgm2 - p.ixx_kgm2) * inv_iyy_;
    a_psi_ = (p.ixx_kgm2 - p.iyy_kgm2) * inv_izz_;
    return true;
  }

  // The current parameters.
  const Params& params() const { return p_; }

  // Hover thrust m g [N].
  T hover_thrust_N() const { return p_.mass_kg * p_.gravity_mps2; }

  // Offset-free MPC: a constant external acceleration [m/s^2, world] added to the velocity
  // equations (an estimated disturbance force / mass; zero by default). It is constant in x and
  // u, so no Jacobian or sensitivity changes: only the dynamics' values read it
  // (add_disturbance() in f, f_sens, f_sens_structured, f_sens_compact and accel_of).
  void set_disturbance_accel(const T accel_W_mps2[3]) {
    for (int i = 0; i < 3; ++i) disturbance_accel_W_[i] = accel_W_mps2[i];
  }
  const T* disturbance_accel() const { return disturbance_accel_W_; }

  // Hard input bounds lo <= u <= hi.
  void input_bounds(T lo[kNu], T hi[kNu]) const {
    lo[kU1] = p_.u1_min_N;
    hi[kU1] = p_.u1_max_N;
    for (int i = kU2; i <= kU4; ++i) {
      lo[i] = -p_.torque_max_Nm;
      hi[i] = p_.torque_max_Nm;
    }
  }

  // xdot = f(x, u).
  void f(const T x[kNx], const T u[kNu], T xdot[kNx]) const {
    Trig t;
    t.compute(x);
    for (int i = 0; i < 6; ++i) xdot[i] = x[6 + i];
    const T a = u[kU1] * inv_m_;
    xdot[kVx] = (t.sps * t.sph + t.cps * t.sth * t.cph) * a;
    xdot[kVy] = (t.sps * t.sth * t.cph - t.cps * t.sph) * a;
    xdot[kVz] = t.cth * t.cph * a - p_.gravity_mps2;
    add_disturbance(xdot + kVx);
    rot_accel(x, u, xdot);
  }

  // Dense Jacobians df/dx (12 x 12) and df/du (12 x 4), row-major.
  void jacobians(const T x[kNx], const T u[kNu], T dfdx[kNx * kNx], T dfdu[kNx * kNu]) const {
    for (int i = 0; i < kNx * kNx; ++i) dfdx[i] = T(0);
    for (int i = 0; i < kNx * kNu; ++i) dfdu[i] = T(0);
    for (int i = 0; i < 6; ++i) dfdx[i * kNx + 6 + i] = T(1);
    Trig t;
    t.compute(x);
    T ja[3][3];
    T jt[3];
    trans_jac(t, u[kU1], ja, jt);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) dfdx[(kVx + r) * kNx + kPhi + c] = ja[r][c];
      dfdu[(kVx + r) * kNu + kU1] = jt[r];
    }
    T jw[3][3];
    rot_jac(x, jw);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) dfdx[(kPhiDot + r) * kNx + kPhiDot + c] = jw[r][c];
    }
    dfdu[kPhiDot * kNu + kU2] = inv_ixx_;
    dfdu[kThetaDot * kNu + kU3] = inv_iyy_;
    dfdu[kPsiDot * kNu + kU4] = inv_izz_;
  }

  // Forward-sensitivity right-hand side, structure exploited: the 6 kinematic rows are copies
  // of the velocity rows of S, the translational accelerations depend only on the angles and
  // U1, the rotational ones only on the rates and (diagonally) on the torques.
  void f_sens(const T x[kNx], const T u[kNu], const T S[kNx * kNw], T xdot[kNx],
              T dS[kNx * kNw]) const {
    Trig t;
    t.compute(x);
    for (int i = 0; i < 6; ++i) xdot[i] = x[6 + i];
    const T a = u[kU1] * inv_m_;
    xdot[kVx] = (t.sps * t.sph + t.cps * t.sth * t.cph) * a;
    xdot[kVy] = (t.sps * t.sth * t.cph - t.cps * t.sph) * a;
    xdot[kVz] = t.cth * t.cph * a - p_.gravity_mps2;
    add_disturbance(xdot + kVx);
    rot_accel(x, u, xdot);

    for (int i = 0; i < 6 * kNw; ++i) dS[i] = S[6 * kNw + i];
    T ja[3][3];
    T jt[3];
    trans_jac(t, u[kU1], ja, jt);
    const T* s_ang = S + kPhi * kNw;
    for (int r = 0; r < 3; ++r) {
      T* out = dS + (kVx + r) * kNw;
      for (int c = 0; c < kNw; ++c) {
        out[c] = ja[r][0] * s_ang[c] + ja[r][1] * s_ang[kNw + c] + ja[r][2] * s_ang[2 * kNw + c];
      }
      out[kNx + kU1] += jt[r];
    }
    T jw[3][3];
    rot_jac(x, jw);
    const T* s_rate = S + kPhiDot * kNw;
    for (int r = 0; r < 3; ++r) {
      T* out = dS + (kPhiDot + r) * kNw;
      for (int c = 0; c < kNw; ++c) {
        out[c] = jw[r][0] * s_rate[c] + jw[r][1] * s_rate[kNw + c] + jw[r][2] * s_rate[2 * kNw + c];
      }
    }
    dS[kPhiDot * kNw + kNx + kU2] += inv_ixx_;
    dS[kThetaDot * kNw + kNx + kU3] += inv_iyy_;
    dS[kPsiDot * kNw + kNx + kU4] += inv_izz_;
  }

  // f_sens() for an S with the structure every sensitivity d x / d(x0, u) of this model has
  // when it starts from [I 0] (what Rk4::integrate_sens passes): the rate rows are zero
  // outside the rate and torque columns, and the angle rows (hence the velocity rows' product)
  // outside the angle, rate and torque columns. The products are taken over those columns
  // only; the other entries of the two product blocks are exactly zero and written as such.
  // Same result as f_sens() for such an S (the skipped terms are exact zeros).
  void f_sens_structured(const T x[kNx], const T u[kNu], const T S[kNx * kNw], T xdot[kNx],
                         T dS[kNx * kNw]) const {
    Trig t;
    t.compute(x);
    for (int i = 0; i < 6; ++i) xdot[i] = x[6 + i];
    const T a = u[kU1] * inv_m_;
    xdot[kVx] = (t.sps * t.sph + t.cps * t.sth * t.cph) * a;
    xdot[kVy] = (t.sps * t.sth * t.cph - t.cps * t.sph) * a;
    xdot[kVz] = t.cth * t.cph * a - p_.gravity_mps2;
    add_disturbance(xdot + kVx);
    rot_accel(x, u, xdot);

    for (int i = 0; i < 6 * kNw; ++i) dS[i] = S[6 * kNw + i];
    T ja[3][3];
    T jt[3];
    trans_jac(t, u[kU1], ja, jt);
    // Columns where the angle rows of S can be nonzero: angles, rates, torques.
    constexpr int kAngCols[9] = {kPhi,    kTheta,    kPsi,      kPhiDot,  kThetaDot,
                                 kPsiDot, kNx + kU2, kNx + kU3, kNx + kU4};
    const T* s_ang = S + kPhi * kNw;
    for (int r = 0; r < 3; ++r) {
      T* out = dS + (kVx + r) * kNw;
      for (int c = 0; c < kNw; ++c) out[c] = T(0);
      for (int j = 0; j < 9; ++j) {
        const int c = kAngCols[j];
        out[c] = ja[r][0] * s_ang[c] + ja[r][1] * s_ang[kNw + c] + ja[r][2] * s_ang[2 * kNw + c];
      }
      out[kNx + kU1] += jt[r];
    }
    // Columns where the rate rows of S can be nonzero: rates, torques.
    constexpr int kRateCols[6] = {kPhiDot, kThetaDot, kPsiDot, kNx + kU2, kNx + kU3, kNx + kU4};
    T jw[3][3];
    rot_jac(x, jw);
    const T* s_rate = S + kPhiDot * kNw;
    for (int r = 0; r < 3; ++r) {
      T* out = dS + (kPhiDot + r) * kNw;
      for (int c = 0; c < kNw; ++c) out[c] = T(0);
      for (int j = 0; j < 6; ++j) {
        const int c = kRateCols[j];
        out[c] = jw[r][0] * s_rate[c] + jw[r][1] * s_rate[kNw + c] + jw[r][2] * s_rate[2 * kNw + c];
      }
    }
    dS[kPhiDot * kNw + kNx + kU2] += inv_ixx_;
    dS[kThetaDot * kNw + kNx + kU3] += inv_iyy_;
    dS[kPsiDot * kNw + kNx + kU4] += inv_izz_;
  }

  // Compact sensitivities (optional model hook, see model.hpp): of the 16 columns of
  // S = d x / d(x0, u), those of the initial position and velocity are known in closed form for
  // this model (accelerations do not depend on position or velocity): d x / d p0 = [I; 0; 0; 0]
  // and d x / d v0 = [t I; 0; I; 0]. Only the other kSensCols columns are integrated.
  static constexpr int kSensCols = 10;
  static constexpr int kSensCol[kSensCols] = {kPhi,    kTheta,    kPsi,      kPhiDot,   kThetaDot,
                                              kPsiDot, kNx + kU1, kNx + kU2, kNx + kU3, kNx + kU4};

  // f_sens() on the integrated columns only: S and dS are kNx x kSensCols (row-major, columns
  // in kSensCol order), S has the structure of a sensitivity started from [I 0] (the rate rows
  // are zero in the angle and U1 columns, the angle rows in the U1 column).
  void f_sens_compact(const T x[kNx], const T u[kNu], const T S[kNx * kSensCols], T xdot[kNx],
                      T dS[kNx * kSensCols]) const {
    constexpr int nc = kSensCols;
    Trig t;
    t.compute(x);
    for (int i = 0; i < 6; ++i) xdot[i] = x[6 + i];
    const T a = u[kU1] * inv_m_;
    xdot[kVx] = (t.sps * t.sph + t.cps * t.sth * t.cph) * a;
    xdot[kVy] = (t.sps * t.sth * t.cph - t.cps * t.sph) * a;
    xdot[kVz] = t.cth * t.cph * a - p_.gravity_mps2;
    add_disturbance(xdot + kVx);
    rot_accel(x, u, xdot);

    for (int i = 0; i < 6 * nc; ++i) dS[i] = S[6 * nc + i];
    T ja[3][3];
    T jt[3];
    trans_jac(t, u[kU1], ja, jt);
    const T* s_ang = S + kPhi * nc;
    for (int r = 0; r < 3; ++r) {
      T* out = dS + (kVx + r) * nc;
      for (int c = 0; c < nc; ++c) {
        out[c] = ja[r][0] * s_ang[c] + ja[r][1] * s_ang[nc + c] + ja[r][2] * s_ang[2 * nc + c];
      }
      out[6] += jt[r];  // U1 column
    }
    T jw[3][3];
    rot_jac(x, jw);
    const T* s_rate = S + kPhiDot * nc;
    for (int r = 0; r < 3; ++r) {
      T* out = dS + (kPhiDot + r) * nc;
      for (int c = 0; c < 3; ++c) out[c] = T(0);
      out[6] = T(0);
      for (int c = 3; c < nc; ++c) {
        if (c == 6) continue;
        out[c] = jw[r][0] * s_rate[c] + jw[r][1] * s_rate[nc + c] + jw[r][2] * s_rate[2 * nc + c];
      }
    }
    dS[kPhiDot * nc + 7] += inv_ixx_;
    dS[kThetaDot * nc + 8] += inv_iyy_;
    dS[kPsiDot * nc + 9] += inv_izz_;
  }

  // Structural pattern of df/dx (model.hpp): position' = velocity, angles' = rates, the
  // translational accelerations read the angles, the rotational ones the rates.
  static constexpr bool state_coupling(int i, int j) {
    if (i < 6) return j == i + 6;
    if (i < 9) return j >= kPhi && j <= kPsi;
    return j >= kPhiDot && j <= kPsiDot;
  }

  // Second-order structure (model.hpp): x = [q; v] with q = [position, angles] and
  // v = [velocity, Euler rates] = q'. The accelerations read only the angles and the rates.
  static constexpr int kNq = 6;
  static constexpr int kAccDeps = 6;
  static constexpr int kAccDep[kAccDeps] = {kPhi, kTheta, kPsi, kPhiDot, kThetaDot, kPsiDot};

  // a = v' = [translational acceleration, Euler-rate derivatives].
  void accel(const T x[kNx], const T u[kNu], T a[kNq]) const {
    Trig t;
    t.compute(x);
    accel_of(t, x, u, a);
  }

  // a and dA = da/dx S + da/du [0 I] on the compact columns (kSensCol order); Sd: the angle
  // rows then the rate rows of S (kAccDep order), kAccDeps x kSensCols, with the structure
  // of f_sens_compact's S (rate rows zero in the angle and U1 columns, angle rows in U1).
  // The known zeros of the Jacobian (d(vz')/d psi, the rates' diagonal) are not multiplied.
  // (__restrict: dA never aliases the inputs; it lets the compiler keep Sd in registers.)
  void accel_sens(const T x[kNx], const T u[kNu], const T* __restrict Sd, T a[kNq],
                  T* __restrict dA) const {
    constexpr int nc = kSensCols;
    Trig t;
    t.compute(x);
    accel_of(t, x, u, a);
    T ja[3][3];
    T jt[3];
    trans_jac(t, u[kU1], ja, jt);
    const T* sphi = Sd;
    const T* sth = Sd + nc;
    const T* sps = Sd + 2 * nc;
    for (int r = 0; r < 2; ++r) {
      T* out = dA + r * nc;
      for (int c = 0; c < nc; ++c)
        out[c] = ja[r][0] * sphi[c] + ja[r][1] * sth[c] + ja[r][2] * sps[c];
      out[6] = jt[r];  // U1 column (the angle rows are zero there)
    }
    {
      T* out = dA + 2 * nc;
      for (int c = 0; c < nc; ++c) out[c] = ja[2][0] * sphi[c] + ja[2][1] * sth[c];
      out[6] = jt[2];
    }
    rate_sens(x, Sd + 3 * nc, dA + 3 * nc);
  }

  // Reduced sensitivities (optional model hook, model.hpp): z, the angles and their rates
  // (with vz) form a closed subsystem: their derivatives depend on neither x, y nor vx, vy
  // (translation invariance in the plane). A cost and soft bounds on these states only (the
  // paper's NMPC-PID layout) need the sensitivity rows of these 8 states: q rows kRedQRow and
  // their v rows, in the order z, phi, theta, psi, vz, p, q, r.
  static constexpr int kRedQ = 4;
  static constexpr int kRedQRow[kRedQ] = {kZ, kPhi, kTheta, kPsi};
  // On those rows the sensitivity is sparser still, column by column (kSensCol indices):
  // the rotational subsystem (angles, rates) reads neither the angles nor U1, and vz' not psi.
  // So the psi column is the identity's (d x_r / d psi0 = 1 for psi, 0 else) and is not
  // integrated; the kRedCols others are, the first kRedColsRot of them (initial rates and
  // torques) in every reduced row, the last three (initial phi, theta and U1) only in z and vz
  // (the angle and rate rows keep the identity's values there).
  static constexpr int kRedCols = 9;
  static constexpr int kRedColsRot = 6;
  static constexpr int kRedCol[kRedCols] = {3, 4, 5, 7, 8, 9, 0, 1, 6};
  // Whether acceleration row r (0: vz', 1..3: the rate derivatives) of the reduced rows varies
  // in integrated column j (kRedCol index); q row r varies where v row r does.
  static constexpr bool red_varies(int r, int j) { return j < kRedColsRot || r == 0; }
  // Whether acceleration row r has a direct input term in column j: the input whose column j
  // is drives one row (U1: vz', U2..U4: the rates).
  static constexpr bool red_input_in(int r, int j) {
    return kRedCol[j] >= 6 && kRedCol[j] - 6 == r;
  }
  static_assert(kSensCol[6] == kNx + kU1, "kSensCol 6..9: U1..U4");

  // The reduced rows' Jacobian at one point: d(vz')/d(phi, theta, U1) and
  // d(rate')/d(rates) (the other entries are zero or the constant 1/I of the torques).
  struct RedJac {
    T vz_phi, vz_theta, vz_u1;
    T p_q, p_r, q_p, q_r, r_p, r_q;
  };

  // a = v' (all kNq, the states are integrated in full) and the reduced Jacobian at x, u:
  // the entries trans_jac() and rot_jac() give, by the same expressions.
  void accel_red(const T x[kNx], const T u[kNu], T a[kNq], RedJac* j) const {
    Trig t;
    t.compute(x);
    accel_of(t, x, u, a);
    const T ua = u[kU1] * inv_m_;
    j->vz_phi = -t.cth * t.sph * ua;
    j->vz_theta = -t.sth * t.cph * ua;
    j->vz_u1 = t.cth * t.cph * inv_m_;
    const T p = x[kPhiDot];
    const T q = x[kThetaDot];
    const T r = x[kPsiDot];
    j->p_q = a_phi_ * r;
    j->p_r = a_phi_ * q;
    j->q_p = a_theta_ * r;
    j->q_r = a_theta_ * p;
    j->r_p = a_psi_ * q;
    j->r_q = a_psi_ * p;
  }

  // dA = d(vz', rate')/d(column) from the stage values of the reduced q rows (z, angles) and v
  // rows (vz, rates) of one column, or of several lanes of columns (V: T, or a vector of T),
  // without the input terms (red_input()). Same arithmetic as accel_sens()'s rows.
  template <class V>
  static void red_sens(const RedJac& j, const V q[kRedQ], const V v[kRedQ], V dA[kRedQ]) {
    dA[0] = j.vz_phi * q[1] + j.vz_theta * q[2];
    dA[1] = j.p_q * v[2] + j.p_r * v[3];
    dA[2] = j.q_p * v[1] + j.q_r * v[3];
    dA[3] = j.r_p * v[1] + j.r_q * v[2];
  }

  // The input term d(acceleration row r)/d(its input) (red_input_in()).
  T red_input(const RedJac& j, int r) const {
    return r == 0 ? j.vz_u1 : (r == 1 ? inv_ixx_ : (r == 2 ? inv_iyy_ : inv_izz_));
  }

  // The closed-form columns of AB = [d phi/dx | d phi/du] (kNx x kNw) after dt_s: position
  // and velocity columns.
  void sens_fixed_columns(T dt_s, T AB[kNx * kNw]) const {
    for (int r = 0; r < kNx; ++r) {
      for (int c = kX; c <= kZ; ++c) AB[r * kNw + c] = r == c ? T(1) : T(0);
      for (int c = kVx; c <= kVz; ++c) {
        AB[r * kNw + c] = r == c ? T(1) : (r == c - kVx ? dt_s : T(0));
      }
    }
  }

  // All rows, column by column (optional model hook, model.hpp HasAllRowsSens): the reduced
  // hooks' form above for the row set of all 12 states, q rows x, y, z and the angles, v rows
  // the velocity and the rates (reduced_row(i) = i). What the full-state layout condenses on:
  // Rk4::integrate_sens_reduced<AllRows> forms every row of AB, column by column, with the
  // same sums as integrate_sens() (bit for bit). Per column: the torques and the initial rates
  // vary in every row (kRedColsRot); the initial angles and U1 only in the position and
  // velocity rows (the rotational subsystem reads neither), the angle rows keep the identity's
  // values and the rate rows zero there. The acceleration terms come from the model's own
  // accel_of() and trans_jac(), so a term added to the translational accelerations that does
  // not depend on x (an external force) changes a and nothing here.
  class AllRows {
   public:
    using Scalar = T;
    static constexpr int kNx = QuadModel::kNx;
    static constexpr int kNu = QuadModel::kNu;
    static constexpr int kNq = QuadModel::kNq;
    static constexpr int kSensCols = QuadModel::kSensCols;
    static constexpr const int* kSensCol = QuadModel::kSensCol;
    static constexpr int kRedQ = 6;
    static constexpr int kRedQRow[kRedQ] = {kX, kY, kZ, kPhi, kTheta, kPsi};
    static constexpr int kRedCols = 10;
    static constexpr int kRedColsRot = 6;
    static constexpr int kRedCol[kRedCols] = {3, 4, 5, 7, 8, 9, 0, 1, 2, 6};
    static constexpr bool red_varies(int r, int j) { return j < kRedColsRot || r < 3; }
    // U1 drives the three translational accelerations, U2..U4 one rate each.
    static constexpr bool red_input_in(int r, int j) {
      return kRedCol[j] == 6 ? r < 3 : (kRedCol[j] >= 7 && kRedCol[j] - 7 + 3 == r);
    }
    // The Jacobian at one point: d(translational acceleration)/d(angles) (ja[2][2] is zero
    // and not read), d/dU1, and d(rate')/d(rates) off the diagonal.
    struct RedJac {
      T ja[3][3];
      T jt[3];
      T p_q, p_r, q_p, q_r, r_p, r_q;
    };

    explicit AllRows(const QuadModel& m) : m_(&m) {}

    void accel_red(const T x[kNx], const T u[kNu], T a[kNq], RedJac* j) const {
      Trig t;
      t.compute(x);
      m_->accel_of(t, x, u, a);
      m_->trans_jac(t, u[kU1], j->ja, j->jt);
      T jw[3][3];
      m_->rot_jac(x, jw);
      j->p_q = jw[0][1];
      j->p_r = jw[0][2];
      j->q_p = jw[1][0];
      j->q_r = jw[1][2];
      j->r_p = jw[2][0];
      j->r_q = jw[2][1];
    }
    // accel_sens()'s rows in one column (or lanes of columns), by the same expressions.
    template <class V>
    __attribute__((always_inline)) static void red_sens(const RedJac& j, const V q[kRedQ],
                                                        const V v[kRedQ], V dA[kRedQ]) {
      dA[0] = j.ja[0][0] * q[3] + j.ja[0][1] * q[4] + j.ja[0][2] * q[5];
      dA[1] = j.ja[1][0] * q[3] + j.ja[1][1] * q[4] + j.ja[1][2] * q[5];
      dA[2] = j.ja[2][0] * q[3] + j.ja[2][1] * q[4];
      dA[3] = j.p_q * v[4] + j.p_r * v[5];
      dA[4] = j.q_p * v[3] + j.q_r * v[5];
      dA[5] = j.r_p * v[3] + j.r_q * v[4];
    }
    T red_input(const RedJac& j, int r) const {
      return r < 3 ? j.jt[r] : (r == 3 ? m_->inv_ixx_ : (r == 4 ? m_->inv_iyy_ : m_->inv_izz_));
    }
    void sens_fixed_columns(T dt_s, T AB[kNx * kNw]) const { m_->sens_fixed_columns(dt_s, AB); }

   private:
    const QuadModel* m_;
  };
  AllRows all_rows() const { return AllRows(*this); }

 private:
  struct Trig {
    T sph, cph, sth, cth, sps, cps;
    void compute(const T x[kNx]) {
      sin_cos(x[kPhi], &sph, &cph);
      sin_cos(x[kTheta], &sth, &cth);
      sin_cos(x[kPsi], &sps, &cps);
    }
  };

  // The rate rows of accel_sens() (dR: 3 x kSensCols): d(rate')/d(rates) S + d(rate')/du on
  // the compact columns; Srate: the rate rows of S (p, q, r), 3 x kSensCols. S's rate rows are
  // zero in the angle and U1 columns (f_sens_compact's structure), so are the outputs there.
  void rate_sens(const T x[kNx], const T* __restrict Srate, T* __restrict dR) const {
    constexpr int ld = kSensCols;
    const T p = x[kPhiDot];
    const T q = x[kThetaDot];
    const T r = x[kPsiDot];
    const T* sp = Srate;
    const T* sq = Srate + ld;
    const T* sr = Srate + 2 * ld;
    T* o0 = dR;
    T* o1 = dR + ld;
    T* o2 = dR + 2 * ld;
    const T j01 = a_phi_ * r, j02 = a_phi_ * q;
    const T j10 = a_theta_ * r, j12 = a_theta_ * p;
    const T j20 = a_psi_ * q, j21 = a_psi_ * p;
    for (int c = 0; c < 3; ++c) o0[c] = o1[c] = o2[c] = T(0);
    o0[6] = o1[6] = o2[6] = T(0);
    for (int c = 3; c < 6; ++c) {
      o0[c] = j01 * sq[c] + j02 * sr[c];
      o1[c] = j10 * sp[c] + j12 * sr[c];
      o2[c] = j20 * sp[c] + j21 * sq[c];
    }
    for (int c = 7; c < kSensCols; ++c) {
      o0[c] = j01 * sq[c] + j02 * sr[c];
      o1[c] = j10 * sp[c] + j12 * sr[c];
      o2[c] = j20 * sp[c] + j21 * sq[c];
    }
    o0[7] += inv_ixx_;
    o1[8] += inv_iyy_;
    o2[9] += inv_izz_;
  }

  void accel_of(const Trig& t, const T x[kNx], const T u[kNu], T a[kNq]) const {
    const T ua = u[kU1] * inv_m_;
    a[0] = (t.sps * t.sph + t.cps * t.sth * t.cph) * ua;
    a[1] = (t.sps * t.sth * t.cph - t.cps * t.sph) * ua;
    a[2] = t.cth * t.cph * ua - p_.gravity_mps2;
    add_disturbance(a);
    const T p = x[kPhiDot];
    const T q = x[kThetaDot];
    const T r = x[kPsiDot];
    a[3] = a_phi_ * q * r + u[kU2] * inv_ixx_;
    a[4] = a_theta_ * r * p + u[kU3] * inv_iyy_;
    a[5] = a_psi_ * p * q + u[kU4] * inv_izz_;
  }

  // The disturbance term of the velocity equations (set_disturbance_accel()).
  void add_disturbance(T accel_W[3]) const {
    accel_W[0] += disturbance_accel_W_[0];
    accel_W[1] += disturbance_accel_W_[1];
    accel_W[2] += disturbance_accel_W_[2];
  }

  void rot_accel(const T x[kNx], const T u[kNu], T xdot[kNx]) const {
    const T p = x[kPhiDot];
    const T q = x[kThetaDot];
    const T r = x[kPsiDot];
    xdot[kPhiDot] = a_phi_ * q * r + u[kU2] * inv_ixx_;
    xdot[kThetaDot] = a_theta_ * r * p + u[kU3] * inv_iyy_;
    xdot[kPsiDot] = a_psi_ * p * q + u[kU4] * inv_izz_;
  }

  // d(translational acceleration)/d(phi, theta, psi) and d/dU1.
  void trans_jac(const Trig& t, T u1, T ja[3][3], T jt[3]) const {
    const T a = u1 * inv_m_;
    ja[0][0] = (t.sps * t.cph - t.cps * t.sth * t.sph) * a;
    ja[0][1] = t.cps * t.cth * t.cph * a;
    ja[0][2] = (t.cps * t.sph - t.sps * t.sth * t.cph) * a;
    ja[1][0] = (-t.sps * t.sth * t.sph - t.cps * t.cph) * a;
    ja[1][1] = t.sps * t.cth * t.cph * a;
    ja[1][2] = (t.cps * t.sth * t.cph + t.sps * t.sph) * a;
    ja[2][0] = -t.cth * t.sph * a;
    ja[2][1] = -t.sth * t.cph * a;
    ja[2][2] = T(0);
    jt[0] = (t.sps * t.sph + t.cps * t.sth * t.cph) * inv_m_;
    jt[1] = (t.sps * t.sth * t.cph - t.cps * t.sph) * inv_m_;
    jt[2] = t.cth * t.cph * inv_m_;
  }

  // d(rotational acceleration)/d(phid, thetad, psid).
  void rot_jac(const T x[kNx], T jw[3][3]) const {
    const T p = x[kPhiDot];
    const T q = x[kThetaDot];
    const T r = x[kPsiDot];
    jw[0][0] = T(0);
    jw[0][1] = a_phi_ * r;
    jw[0][2] = a_phi_ * q;
    jw[1][0] = a_theta_ * r;
    jw[1][1] = T(0);
    jw[1][2] = a_theta_ * p;
    jw[2][0] = a_psi_ * q;
    jw[2][1] = a_psi_ * p;
    jw[2][2] = T(0);
  }

  Params p_{};
  T inv_m_{}, inv_ixx_{}, inv_iyy_{}, inv_izz_{};
  T a_phi_{}, a_theta_{}, a_psi_{};  // (Iyy - Izz)/Ixx etc.
  T disturbance_accel_W_[3] = {};    // [m/s^2, world] set_disturbance_accel()
};

}  // namespace nmpcm::core
