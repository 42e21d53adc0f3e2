#pragma once
/// @file propeml/common/param_table.h
/// One declaration per parameter. Every Params struct of the core has a
/// table (paramTable<P>()) listing, for each of its keys, the member it
/// fills, its range, its unit and its documentation. The struct holds the
/// default (its member initialiser); the table is the source of everything
/// else:
/// - `validate()` checks the ranges with checkRanges() (and only the rules a
///   range cannot say itself, e.g. free_threshold < occupied_threshold);
/// - the ROS parameter loader reads exactly the table's keys;
/// - config/propeml.yaml and the README's parameter table are checked
///   against the tables by test/core/test_param_table.cpp (the README rows
///   are printed by `markdownRow`, so they can be regenerated).
///
/// A nested struct (LearningParams::mlp, ReplayParams::tracks) has its own
/// table, under its own key prefix.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

#include "propeml/common/expected.h"

namespace propeml {

/// The allowed interval of a numeric parameter; an infinite end is no bound.
struct ParamRange {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false;  ///< lo itself is not allowed
  bool hi_open = false;  ///< hi itself is not allowed

  /// [lo, hi]
  static ParamRange closed(double lo, double hi) { return {lo, hi, false, false}; }
  /// (lo, hi]
  static ParamRange leftOpen(double lo, double hi) { return {lo, hi, true, false}; }
  /// [lo, hi)
  static ParamRange rightOpen(double lo, double hi) { return {lo, hi, false, true}; }
  /// (lo, hi)
  static ParamRange open(double lo, double hi) { return {lo, hi, true, true}; }
  /// >= lo
  static ParamRange atLeast(double lo) { return {lo, std::numeric_limits<double>::infinity(), false, false}; }
  /// No bound (a string or a bool).
  static ParamRange any() { return {}; }

  bool bounded() const { return std::isfinite(lo) || std::isfinite(hi); }
  /// False for NaN.
  bool contains(double v) const {
    if (std::isnan(v)) return false;
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  /// "[0.2, 1.5]", "(0, 1)", ">= 1", "> 0"; "" when unbounded.
  std::string text() const;
};

/// Formats a bound compactly: 0.5, 1e5, 2.4e9, 1e-8, -94.
std::string formatParamNumber(double v);
/// Formats a double as YAML 1.1 (rosparam) reads a float: always a point in
/// the mantissa and a signed exponent: 0.5, 60.0, -94.0, 2.4e+9, 1.0e-8.
std::string formatYamlDouble(double v);

/// One parameter of the Params struct P.
template <class P>
struct ParamDecl {
  // std::size_t members (SignalMapParams::max_cells) use the std::uint64_t alternative (the same type here).
  using Member = std::variant<double P::*, int P::*, bool P::*, std::string P::*, std::uint64_t P::*>;
  static_assert(std::is_same<std::size_t, std::uint64_t>::value, "size_t must be uint64_t");
  std::string key;   ///< key within its section, e.g. "resolution_m"
  Member member;     ///< the struct member it fills
  ParamRange range;  ///< numeric parameters: the allowed values
  std::string unit;  ///< "m", "s", "dB", "dBm", "Hz", "px", ... ("" : none)
  std::string doc;   ///< one line (the README's column); may be empty
  /// Set when the rule is not a range (e.g. "must be one of ..."): shown in
  /// the type column instead of the range, checked by validate() itself.
  std::string rule;

  /// "double", "int", "bool" or "string".
  std::string typeName() const {
    switch (member.index()) {
      case 0:
        return "double";
      case 2:
        return "bool";
      case 3:
        return "string";
      default:
        return "int";
    }
  }
  bool numeric() const { return member.index() != 2 && member.index() != 3; }
  /// The member's value in `p` as a double (numeric parameters).
  double number(const P& p) const {
    switch (member.index()) {
      case 0:
        return p.*std::get<0>(member);
      case 1:
        return double(p.*std::get<1>(member));
      case 4:
        return double(p.*std::get<4>(member));
      default:
        return std::numeric_limits<double>::quiet_NaN();
    }
  }
  // GCC 12 inlines every alternative of the switch below for a struct
  // without a string member (NodeSamplingParams: one double) and warns that
  // the string branch would read past it (-Warray-bounds); that branch runs
  // only for a string member.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Warray-bounds"
#endif
  /// The value in `p` as config/propeml.yaml writes it: 0.5, 2.4e+9, 100, true, "", nn_all.
  std::string valueText(const P& p) const {
    switch (member.index()) {
      case 2:
        return (p.*std::get<2>(member)) ? "true" : "false";
      case 3: {
        const std::string& s = p.*std::get<3>(member);
        return s.empty() ? "\"\"" : s;
      }
      case 0:
        return formatYamlDouble(number(p));
      case 1:
        return std::to_string(p.*std::get<1>(member));
      default:
        return std::to_string(p.*std::get<4>(member));
    }
  }
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
  /// The README's type column: "double [m], [0.2, 1.5]", "int, [1, 8]", "bool".
  std::string typeText() const {
    std::string t = typeName();
    if (!unit.empty()) t += " [" + unit + "]";
    const std::string r = !rule.empty() ? rule : range.text();
    if (!r.empty()) t += ", " + r;
    return t;
  }
};

template <class P>
using ParamTable = std::vector<ParamDecl<P>>;

/// The table of P; specialised for every Params struct in the .cpp file of
/// the module that owns the struct, next to its validate(): MapParams
/// (map/occupancy_map.cpp), ScanStoreParams (map/scan_store.cpp),
/// FeatureParams (features/link_features.cpp),
/// TrackParams (io/mission.cpp), ReplayParams (learning/replay.cpp),
/// MlpParams (models/models.cpp), UncertaintyParams (models/calibration.cpp),
/// LearningParams (learning/online_learner.cpp), SignalMapParams
/// (decisions/signal_map.cpp), RadioGraphParams (decisions/radio_graph.cpp),
/// CellGraphParams and RelayAdviceParams (decisions/relay_planning.cpp),
/// JunctionParams and RelayPolicyParams (decisions/relay_policy.cpp),
/// TopViewParams (draw/top_view.cpp), and the ROS wrapper's
/// DiagnosticsParams (ros/diagnostics.cpp), NodeParams, NodeSamplingParams
/// and ShutdownParams (ros/node_params.cpp).
template <class P>
const ParamTable<P>& paramTable();

/// Throws ParamError `<prefix><key> = <value>: must be in <range> <unit>`
/// for the first numeric parameter of `p` outside its range (NaN included).
template <class P>
void checkRanges(const P& p, const std::string& prefix) {
  for (const ParamDecl<P>& d : paramTable<P>()) {
    if (!d.numeric() || !d.range.bounded()) continue;
    const double v = d.number(p);
    if (d.range.contains(v)) continue;
    const std::string range = d.range.text();
    std::string req = "must be " + std::string(range[0] == '[' || range[0] == '(' ? "in " : "") + range;
    if (!d.unit.empty()) req += " " + d.unit;
    std::ostringstream value;
    if (d.member.index() == 0) {
      value << v;
    } else {
      value << static_cast<long long>(v);
    }
    throw ParamError(prefix + d.key + " = " + value.str() + ": " + req);
  }
}

/// The README row of one parameter: | `<section>/<key>` | `<default>` | <type> | <doc> |
template <class P>
std::string markdownRow(const ParamDecl<P>& d, const std::string& section) {
  static const P defaults{};
  return "| `" + section + d.key + "` | `" + d.valueText(defaults) + "` | " + d.typeText() + " | " + d.doc + " |";
}

}  // namespace propeml
