#pragma once
/// @file propeml/learning/online_schedule.h
/// When the online updates of OnlineLearner happen and what they train on.

#include <limits>

namespace propeml {

/// When the online updates happen and what they train on: OnlineLearner's
/// schedule, so that the node, `propeml_eval --online` and the relay
/// simulation (all of them drive an OnlineLearner) learn at the same
/// instants of sample time from the same samples. The boundaries are the
/// first sample's time + k period_s (k = 1, 2, ...). An update is due at a
/// boundary when the first sample at or after it arrives (before that
/// sample is scored; the node's clock passing it does too:
/// OnlineLearner::tick); it trains on every sample that arrived before, the
/// MLPs on those of the window_s before the boundary (`recent` of
/// PathLossModel::update; with window_s = period_s the samples since the
/// previous update). Boundaries passed at once (a gap in the samples) make
/// one update, at the first of them (the later ones would have no recent
/// sample); the next boundary is the first after the sample.
class OnlineSchedule {
 public:
  /// period_s, window_s > 0 (validated by the callers' parameters).
  OnlineSchedule(double period_s, double window_s) : period_s_(period_s), window_s_(window_s) {}
  /// A sample (or the clock) at t_s: true if an update is due before it, at
  /// boundary(). The first call only starts the schedule at t_s.
  bool due(double t_s);
  /// Whether due() has been called since the start or the last restart().
  bool started() const { return started_; }
  /// The boundary of the update due() made due last (NaN before any).
  double boundary() const { return boundary_; }
  /// The next boundary (NaN before the first sample).
  double next() const { return started_ ? next_ : std::numeric_limits<double>::quiet_NaN(); }
  /// Whether a sample at t_s is one the MLPs train on at the update at boundary():
  /// boundary() - window_s <= t_s < boundary().
  bool recent(double t_s) const { return inWindow(t_s, boundary_, window_s_); }
  /// boundary_s - window_s <= t_s < boundary_s.
  static bool inWindow(double t_s, double boundary_s, double window_s) {
    return t_s >= boundary_s - window_s && t_s < boundary_s;
  }
  /// Forgets the phase: the next due() starts the schedule again (ROS time went back).
  void restart() { started_ = false; }

 private:
  double period_s_, window_s_;
  bool started_ = false;
  double next_ = 0.0;
  double boundary_ = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace propeml
