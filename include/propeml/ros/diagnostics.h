#pragma once
/// @file diagnostics.h
/// The node's health on /diagnostics (diagnostic_updater; rqt_robot_monitor
/// shows it): integration (lag, drops), learning, signal map. The levels
/// are pure functions of counters, times and thresholds (unit-tested
/// without a roscore); the node feeds them from its status timer.

#include <cstdint>
#include <string>

#include "propeml/common/param_table.h"

namespace propeml {

/// Thresholds of the health levels (key "diagnostics"; a level is WARN at
/// or above *_warn_*, ERROR at or above *_error_*).
struct DiagnosticsParams {
  double lag_warn_s = 2.0;             ///< integration lag of the last scan [s]
  double lag_error_s = 10.0;
  double drop_warn_fraction = 0.05;    ///< scans dropped / received since the last diagnostics update
  double drop_error_fraction = 0.5;
  double learning_warn_periods = 3.0;  ///< no update for this many learning.update_period_s while samples wait
  double learning_error_periods = 10.0;
  double signal_map_warn_periods = 5.0;  ///< signal map older than this many signal_map.refresh_period_s
  double signal_map_error_periods = 20.0;

  /// Ranges (the table) and warn < error; throws ParamError naming `diagnostics.<key>`.
  void validate() const;
};

template <>
const ParamTable<DiagnosticsParams>& paramTable<DiagnosticsParams>();

/// diagnostic_msgs/DiagnosticStatus levels.
enum class HealthLevel : std::uint8_t { kOk = 0, kWarn = 1, kError = 2 };

struct Health {
  HealthLevel level = HealthLevel::kOk;
  std::string message;
};

/// kOk below `warn`, kWarn below `error`, else kError (NaN: kError).
HealthLevel levelFor(double value, double warn, double error);

/// Integration counters at one diagnostics update.
struct IntegrationSnapshot {
  std::uint64_t received = 0;    ///< scans received so far
  std::uint64_t integrated = 0;  ///< scans integrated so far
  std::uint64_t dropped = 0;     ///< scans dropped so far (no transform, queue full, malformed, bad stamp)
  double lag_s = 0.0;            ///< lag of the last scan integrated [s]
};

/// Drops since `before` as a share of the scans received since then, and the
/// last scan's lag if a scan was integrated since then. No scan since: kOk.
Health integrationHealth(const IntegrationSnapshot& now, const IntegrationSnapshot& before,
                         const DiagnosticsParams& p);

/// How long (in update periods) no update ran while samples were waiting:
/// `since_s` is the ROS time of the last update that ran (or the start),
/// `waiting` the samples added since. `last_errors`: the last update kept a
/// model because of an error (at least kWarn). A negative age (ROS time went
/// back) counts as 0.
Health learningHealth(double now_s, double since_s, std::uint64_t waiting, bool last_errors, double update_period_s,
                      const DiagnosticsParams& p);

/// Age of the signal map (since its last refresh, or the start) in refresh
/// periods, once it has inputs (a static radio and a map); a failed last
/// computation is kError.
Health signalMapHealth(double now_s, double since_s, bool has_inputs, const Expected<void>& last_refresh,
                       double refresh_period_s, const DiagnosticsParams& p);

}  // namespace propeml
