#include "propeml/ros/diagnostics.h"

#include <algorithm>
#include <cmath>

#include "log_util.h"

namespace propeml {

template <>
const ParamTable<DiagnosticsParams>& paramTable<DiagnosticsParams>() {
  using P = DiagnosticsParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"lag_warn_s", &P::lag_warn_s, R::leftOpen(0.0, 1e6), "s", "Integration lag of the last scan: WARN from here", ""},
      {"lag_error_s", &P::lag_error_s, R::leftOpen(0.0, 1e6), "s", "... ERROR from here (> lag_warn_s)", ""},
      {"drop_warn_fraction", &P::drop_warn_fraction, R::leftOpen(0.0, 1.0), "",
       "Scans dropped / received since the last diagnostics update: WARN from here", ""},
      {"drop_error_fraction", &P::drop_error_fraction, R::leftOpen(0.0, 1.0), "",
       "... ERROR from here (> drop_warn_fraction)", ""},
      {"learning_warn_periods", &P::learning_warn_periods, R::leftOpen(0.0, 1e6), "",
       "No learning update for this many update periods while samples wait: WARN", ""},
      {"learning_error_periods", &P::learning_error_periods, R::leftOpen(0.0, 1e6), "",
       "... ERROR (> learning_warn_periods)", ""},
      {"signal_map_warn_periods", &P::signal_map_warn_periods, R::leftOpen(0.0, 1e6), "",
       "Signal map older than this many refresh periods: WARN", ""},
      {"signal_map_error_periods", &P::signal_map_error_periods, R::leftOpen(0.0, 1e6), "",
       "... ERROR (> signal_map_warn_periods)", ""},
  };
  return t;
}

void DiagnosticsParams::validate() const {
  checkRanges(*this, "diagnostics.");
  auto ordered = [](const char* warn_key, double warn, const char* error_key, double error) {
    if (!(error > warn)) {
      throw paramError(std::string("diagnostics.") + error_key, error,
                       std::string("must be > diagnostics.") + warn_key + " (" + fmt(warn, 3) + ")");
    }
  };
  ordered("lag_warn_s", lag_warn_s, "lag_error_s", lag_error_s);
  ordered("drop_warn_fraction", drop_warn_fraction, "drop_error_fraction", drop_error_fraction);
  ordered("learning_warn_periods", learning_warn_periods, "learning_error_periods", learning_error_periods);
  ordered("signal_map_warn_periods", signal_map_warn_periods, "signal_map_error_periods", signal_map_error_periods);
}

HealthLevel levelFor(double value, double warn, double error) {
  if (!(value < error)) return HealthLevel::kError;  // NaN too
  return value < warn ? HealthLevel::kOk : HealthLevel::kWarn;
}

namespace {
HealthLevel worse(HealthLevel a, HealthLevel b) { return std::max(a, b); }
}  // namespace

Health integrationHealth(const IntegrationSnapshot& now, const IntegrationSnapshot& before,
                         const DiagnosticsParams& p) {
  const std::uint64_t received = now.received >= before.received ? now.received - before.received : now.received;
  const std::uint64_t dropped = now.dropped >= before.dropped ? now.dropped - before.dropped : now.dropped;
  const std::uint64_t integrated =
      now.integrated >= before.integrated ? now.integrated - before.integrated : now.integrated;
  Health h;
  if (received == 0 && integrated == 0 && dropped == 0) {
    h.message = "no scan since the last update";
    return h;
  }
  const double fraction = received > 0 ? std::min(1.0, double(dropped) / double(received)) : 1.0;
  h.level = levelFor(fraction, p.drop_warn_fraction, p.drop_error_fraction);
  h.message = std::to_string(dropped) + " of " + std::to_string(received) + " scans dropped";
  if (integrated > 0) {
    h.level = worse(h.level, levelFor(now.lag_s, p.lag_warn_s, p.lag_error_s));
    h.message += ", lag " + fmt(now.lag_s, 3) + " s";
  }
  return h;
}

Health learningHealth(double now_s, double since_s, std::uint64_t waiting, bool last_errors, double update_period_s,
                      const DiagnosticsParams& p) {
  Health h;
  const double periods = std::max(0.0, now_s - since_s) / update_period_s;
  if (waiting > 0) {
    h.level = levelFor(periods, p.learning_warn_periods, p.learning_error_periods);
    h.message = std::to_string(waiting) + " new samples, last update " + fmt(periods, 1) + " periods ago";
  } else {
    h.message = "no new sample since the last update";
  }
  if (last_errors) {
    h.level = worse(h.level, HealthLevel::kWarn);
    h.message += "; the last update kept a model because of an error";
  }
  return h;
}

Health signalMapHealth(double now_s, double since_s, bool has_inputs, const Expected<void>& last_refresh,
                       double refresh_period_s, const DiagnosticsParams& p) {
  Health h;
  if (!last_refresh) {
    h.level = HealthLevel::kError;
    h.message = "not computed: " + last_refresh.error();
    return h;
  }
  if (!has_inputs) {
    h.message = "waiting for a static radio and a map";
    return h;
  }
  const double periods = std::max(0.0, now_s - since_s) / refresh_period_s;
  h.level = levelFor(periods, p.signal_map_warn_periods, p.signal_map_error_periods);
  h.message = "refreshed " + fmt(periods, 1) + " periods ago";
  return h;
}

}  // namespace propeml
