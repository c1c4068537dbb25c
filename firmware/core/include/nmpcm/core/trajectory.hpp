// A piecewise-polynomial reference held on the MCU: a bounded table of segments and its
// evaluation at a time of the trajectory's clock, as a core::RefPoint (position, velocity,
// acceleration, yaw, yaw rate; attitude segments: roll, pitch, altitude, yaw).
//
// Segment i covers [start_i, start_i + duration_i) of the clock (start_i = sum of the
// earlier durations, integer microseconds: the boundaries are exact on every side of the
// link). Per axis a polynomial of degree kTrajDegree in the local time tau [s] in
// [0, duration]. Before 0 the first point applies; after the last segment either the last
// point is held (derivatives zero) or, for a periodic trajectory, the clock wraps to the
// start of segment loop_from. A looped trajectory may carry a loop offset (x, y, z, yaw),
// added once per lap taken: lap n (n >= 0 wraps) is the loop's segments displaced by
// n * offset, so a climbing helix is one lap of segments climbing offset z per lap.
// The laps are counted as an integer in the cursor and the displacement is n * offset,
// one product (n is exact in T up to 2^24 laps in float: a 1 s lap for 194 days), not a
// sum over the laps; the derivatives are the segment's. Evaluation is Horner per axis; the
// segment search walks on from a cursor, so the N + 1 increasing stage times of one
// preview cost one search. No heap, no exceptions, any scalar type (float on the MCU).
#pragma once

#include <cstddef>
#include <cstdint>

#include "nmpcm/core/ref_point.hpp"

namespace nmpcm::core {

inline constexpr int kTrajDegree = 5;
inline constexpr int kTrajCoeffs = kTrajDegree + 1;
inline constexpr int kTrajAxes = 4;  // x, y, z, yaw (attitude: roll, pitch, z, yaw)

/// Segment flags (the wire's SegmentFlag values).
enum TrajFlag : uint8_t {
  kTrajAttitude = 1u << 0,  // axes roll, pitch, z, yaw
  kTrajSmooth = 1u << 1,    // derivatives meaningful (a trajectory, not a held step)
};

template <typename T>
struct TrajSegment {
  uint32_t duration_us = 0;  // [us] > 0
  uint8_t flags = 0;         // TrajFlag bits
  T c[kTrajAxes][kTrajCoeffs] = {};
};

/// Where the last evaluation found its segment (one per caller that evaluates in order).
struct TrajCursor {
  int index = 0;
  uint32_t laps = 0;      // [-] whole loop periods taken off the clock (saturates at UINT32_MAX)
  uint64_t start_us = 0;  // [us] start of segment `index` on the trajectory clock
  uint64_t lap_us = 0;    // [us] the laps' time (looped trajectories)
};

/// A table of at most kMaxSegments segments. Fill with clear() + push(); evaluate with at().
template <typename T, int kMaxSegments>
class Trajectory {
 public:
  static_assert(kMaxSegments >= 1 && kMaxSegments <= 255, "segment index is a uint8_t");
  static constexpr int kCapacity = kMaxSegments;
  static constexpr int kNoLoop = -1;

  void clear() {
    n_ = 0;
    total_us_ = 0;
    loop_from_ = kNoLoop;
    loop_start_us_ = 0;
    for (T& o : offset_) o = static_cast<T>(0);
    has_offset_ = false;
  }
  /// Appends s; false when the table is full or s.duration_us is 0.
  bool push(const TrajSegment<T>& s) {
    if (n_ >= kMaxSegments || s.duration_us == 0) return false;
    seg_[n_++] = s;
    total_us_ += s.duration_us;
    return true;
  }
  /// After the last segment, repeat from segment i (kNoLoop: hold the last point). False if
  /// i is not a segment of the table.
  bool set_loop(int i) {
    if (i == kNoLoop) {
      loop_from_ = kNoLoop;
      return true;
    }
    if (i < 0 || i >= n_) return false;
    loop_from_ = i;
    loop_start_us_ = 0;
    for (int k = 0; k < i; ++k) loop_start_us_ += seg_[k].duration_us;
    return true;
  }
  /// The displacement per lap of a looped table: x, y, z [m], yaw [rad] (attitude
  /// segments take z and yaw). Without a loop it has no effect. Cleared by clear().
  void set_loop_offset(const T offset[kTrajAxes]) {
    has_offset_ = false;
    for (int a = 0; a < kTrajAxes; ++a) {
      offset_[a] = offset[a];
      if (offset[a] != static_cast<T>(0)) has_offset_ = true;
    }
  }
  const T* loop_offset() const { return offset_; }
  int size() const { return n_; }
  bool empty() const { return n_ == 0; }
  int loop_from() const { return loop_from_; }
  uint64_t total_us() const { return total_us_; }
  const TrajSegment<T>& segment(int i) const { return seg_[i]; }

  /// The reference at t_us of the trajectory clock (negative: before the start). Requires a
  /// non-empty table; cur is advanced (any cursor works, a stale one only costs a search).
  RefPoint<T> at(int64_t t_us, TrajCursor* cur) const {
    uint64_t t = t_us < 0 ? 0u : static_cast<uint64_t>(t_us);
    bool hold_end = false;
    uint32_t laps = 0;  // of this t (0 before the first wrap, whatever the cursor holds)
    if (t >= total_us_) {
      if (loop_from_ == kNoLoop) {
        hold_end = true;
      } else {
        // Into [loop start, end) by whole periods: the cursor keeps the laps taken, so
        // increasing times cost a subtraction per lap, not a 64-bit division per stage.
        const uint64_t period = total_us_ - loop_start_us_;
        uint64_t lap = cur->lap_us;
        laps = cur->laps;
        if (lap > t - loop_start_us_) {  // the cursor is a lap ahead of t
          lap = 0;
          laps = 0;
        }
        uint64_t te = t - lap;
        if (te >= total_us_) {
          const uint64_t n = te - total_us_ < period ? 1u : (te - loop_start_us_) / period;
          lap += n * period;
          te -= n * period;
          laps = n > UINT32_MAX - laps ? UINT32_MAX : laps + static_cast<uint32_t>(n);
        }
        cur->lap_us = lap;
        cur->laps = laps;
        t = te;
      }
    }
    if (hold_end) {
      cur->index = n_ - 1;
      cur->start_us = total_us_ - seg_[n_ - 1].duration_us;
      return eval(seg_[n_ - 1], seg_[n_ - 1].duration_us, true);
    }
    if (cur->index < 0 || cur->index >= n_ || t < cur->start_us) {
      cur->index = 0;
      cur->start_us = 0;
    }
    while (t >= cur->start_us + seg_[cur->index].duration_us) {
      cur->start_us += seg_[cur->index].duration_us;
      ++cur->index;
    }
    RefPoint<T> r = eval(seg_[cur->index], static_cast<uint32_t>(t - cur->start_us), false);
    if (has_offset_ && laps != 0) displace(&r, static_cast<T>(laps));
    return r;
  }

 private:
  // r moved by n laps' offset: position (z only for an attitude point) and yaw.
  void displace(RefPoint<T>* r, T n) const {
    for (int i = r->attitude ? 2 : 0; i < 3; ++i) r->pos_W[i] += n * offset_[i];
    r->yaw += n * offset_[3];
  }

  // Segment s at local time tau_us; held: the point at tau with derivatives zero.
  static RefPoint<T> eval(const TrajSegment<T>& s, uint32_t tau_us, bool held) {
    const T tau = static_cast<T>(tau_us) * static_cast<T>(1e-6);
    T v[kTrajAxes], d1[kTrajAxes], d2[kTrajAxes];
    for (int a = 0; a < kTrajAxes; ++a) {
      const T* c = s.c[a];
      T p = c[kTrajDegree], dp = static_cast<T>(kTrajDegree) * c[kTrajDegree],
        ddp = static_cast<T>(kTrajDegree * (kTrajDegree - 1)) * c[kTrajDegree];
      for (int k = kTrajDegree - 1; k >= 0; --k) {
        p = p * tau + c[k];
        if (k >= 1) dp = dp * tau + static_cast<T>(k) * c[k];
        if (k >= 2) ddp = ddp * tau + static_cast<T>(k * (k - 1)) * c[k];
      }
      v[a] = p;
      d1[a] = held ? static_cast<T>(0) : dp;
      d2[a] = held ? static_cast<T>(0) : ddp;
    }
    RefPoint<T> r{};
    r.smooth = (s.flags & kTrajSmooth) != 0;
    r.attitude = (s.flags & kTrajAttitude) != 0;
    if (r.attitude) {
      r.att[0] = v[0];
      r.att[1] = v[1];
      r.pos_W[2] = v[2];
      r.vel_W[2] = d1[2];
      r.acc_W[2] = d2[2];
    } else {
      for (int i = 0; i < 3; ++i) {
        r.pos_W[i] = v[i];
        r.vel_W[i] = d1[i];
        r.acc_W[i] = d2[i];
      }
    }
    r.yaw = v[3];
    r.yaw_rate = d1[3];
    return r;
  }

  TrajSegment<T> seg_[static_cast<size_t>(kMaxSegments)]{};
  int n_ = 0;
  int loop_from_ = kNoLoop;
  uint64_t total_us_ = 0;
  uint64_t loop_start_us_ = 0;
  T offset_[kTrajAxes] = {};  // [m, m, m, rad] per lap
  bool has_offset_ = false;
};

}  // namespace nmpcm::core
