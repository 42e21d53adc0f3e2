#pragma once
/// @file time_jump.h
/// Notices ROS time going backwards (`rosbag play -l` starting over, a
/// restarted simulator): pure and thread-safe, unit-tested without a roscore.

#include <functional>
#include <limits>
#include <mutex>

namespace propeml {

class TimeJumpDetector {
 public:
  /// A jump: `now_s` earlier than the latest time seen by more than
  /// `tolerance_s`.
  explicit TimeJumpDetector(double tolerance_s = 0.0) : tolerance_s_(tolerance_s) {}

  /// Records `now_s`; true (once per jump) if it is a jump back, and then
  /// `from_s` is the latest time before it. Times that go forward or stay
  /// equal are no jump. The first call is never one.
  bool observe(double now_s, double* from_s = nullptr) {
    std::lock_guard<std::mutex> lock(mutex_);
    return observeLocked(now_s, from_s);
  }

  /// observe(clock()), the clock read under the lock: callers on several
  /// threads cannot record their readings out of order.
  bool observe(const std::function<double()>& clock, double* from_s = nullptr) {
    std::lock_guard<std::mutex> lock(mutex_);
    return observeLocked(clock(), from_s);
  }

 private:
  bool observeLocked(double now_s, double* from_s) {
    const bool jumped = now_s < latest_ - tolerance_s_;
    if (jumped && from_s) *from_s = latest_;
    if (jumped || now_s > latest_) latest_ = now_s;
    return jumped;
  }

  std::mutex mutex_;
  double tolerance_s_;
  double latest_ = -std::numeric_limits<double>::infinity();
};

}  // namespace propeml
