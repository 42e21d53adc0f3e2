#pragma once
/// @file relay_policy.h
/// Relay policies evaluated on a simulated mission whose radio truth is known
/// (issue 10, section 4; the tool `propeml_relays`). ROS-free.
///
/// The truth: a mission's optional route_points.csv and truth_links.csv
/// (docs/mission_format.md, "Truth links"): points every ~2 m of each robot's
/// route plus the bases, and the ray-traced path gain of every pair of them.
/// The RSS of a link a -> b is P_a + path_gain_db; a pair without a row has
/// no link.
///
/// runRelayPolicy() replays the mission's robot routes and scans in time
/// order, in steps of `step_s`, with a relay policy in the loop:
/// - a robot at time t stands at its route point: the nearest (to its
///   poses.csv position) of its own route points already passed (t_s <= t);
///   a robot with no such point (e.g. a table cut short) snaps to the
///   nearest point of all;
/// - the static radios are the bases and the relays the policy dropped, each
///   at a route point, at most `relays_per_robot` per robot;
/// - every step, every ordered pair among the robots and the static radios
///   is "heard" as the node would: truth RSS + N(0, noise_std_db), reported
///   when >= sensitivity_dbm; with a learner these reports (featurised on the
///   map as it is at that time) feed OnlineLearner::addSample, plus a
///   noise-floor sample for a pair silent for augment_silence_s (once per
///   step), and OnlineLearner::update runs every learning update period;
/// - a robot is connected at a step when a path robot -> static radios ->
///   base exists whose every hop has truth RSS (no noise; the weaker
///   direction, min(P_a, P_b) + gain) >= threshold_dbm. Robots do not relay.
///
/// Policies (decided each step per robot with relays left):
/// - kDistance: drop at the robot's point when its path along the route
///   since the last static radio it passed (within pass_radius_m) or dropped
///   reaches distance_m, or when it stands at a junction of the explored
///   free space (countBranches >= junction.min_branches) at least
///   junction_min_spacing_m of path after the last static radio;
/// - kRss: drop when the noisy measured RSS from every static radio is below
///   rss_drop_dbm (a silent radio counts as below);
/// - kPropeml: every advice_period_s, adviseRelay on the signal-map cells
///   (coarse: cells.resolution_m, at most cells.max_cells; the moves of
///   CellGraph with max_step_m 0.6 m per metre of cell edge) with p_connected
///   of each cell from the current default model (solveRadioGraph over the
///   static radios with predicted edges and the recent reports combined in,
///   combineWithMeasurements, a step at which two static radios hear each
///   other in neither direction counting as a report at the noise floor;
///   then connectCell with each cell's links at min(radio power, relay
///   power): a cell's value is that of a relay dropped there, so a second
///   relay beside one gains nothing), recomputed after each drop so that the next robot's
///   advice knows the new relay; drop_now -> drop at the robot's point; go_back X ->
///   drop at the robot's past route point nearest X (the robot is assumed to
///   go back and return instantly: the time it would take is ignored);
///   keep_going / none_known, or advice whose drop connects no new cell
///   (cells_gained 0) -> nothing.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "propeml/expected.h"
#include "propeml/link_features.h"
#include "propeml/map_params.h"
#include "propeml/mission.h"
#include "propeml/relay_planning.h"
#include "propeml/signal_map.h"

namespace propeml {

class OnlineLearner;

/// One point of route_points.csv.
struct RoutePoint {
  std::string id;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  std::string robot_id;  ///< "" for a base
  double t_s = 0.0;      ///< when the robot first passes it (a base: its first pose)
};

/// A mission's truth link table.
class TruthLinks {
 public:
  /// One row of truth_links.csv.
  struct Gain {
    std::string a, b;
    double path_gain_db = 0.0;
  };
  /// Loads DIR/route_points.csv and DIR/truth_links.csv. Errors (naming the
  /// file and line): a missing file or column, a bad or non-finite number, a
  /// duplicated point id, a link row naming an unknown point, a == b, or a
  /// pair given twice; no point at all.
  static Expected<TruthLinks> load(const std::string& directory);
  /// The same from memory (tests). The same errors.
  static Expected<TruthLinks> create(std::vector<RoutePoint> points, const std::vector<Gain>& gains);

  std::size_t size() const { return points_.size(); }
  const RoutePoint& point(std::size_t i) const { return points_[i]; }
  /// Index of a point id, or -1.
  long find(const std::string& id) const;
  /// Path gain of the pair [dB]: -inf without a row, +inf for i == j (the same place).
  double gainDb(std::size_t i, std::size_t j) const;
  std::size_t links() const { return gain_.size(); }

  /// The nearest point to p of all.
  std::size_t nearest(const Eigen::Vector3d& p) const;
  /// The robot's route point at t_s: the nearest to p among the robot's points
  /// with t_s <= t; the nearest of all if it has none.
  std::size_t robotPoint(const std::string& robot_id, const Eigen::Vector3d& p, double t_s) const;
  /// The robot's points with t_s <= t (in time order).
  std::vector<std::size_t> passedPoints(const std::string& robot_id, double t_s) const;

 private:
  std::vector<RoutePoint> points_;
  std::map<std::string, std::size_t> index_;
  std::map<std::string, std::vector<std::size_t>> by_robot_;  // sorted by t_s
  std::unordered_map<std::uint64_t, float> gain_;
  static std::uint64_t key(std::size_t i, std::size_t j);
};

/// A static radio at a route point.
struct TruthRadio {
  std::size_t point = 0;
  double tx_power_dbm = 20.0;
  bool is_base = false;
};

/// Truth RSS of a hop between two radios [dBm]: min(P_a, P_b) + gain (+inf at the same point, -inf without a link).
double truthHopRssDbm(const TruthLinks& truth, std::size_t point_a, double power_a_dbm, std::size_t point_b,
                      double power_b_dbm);

/// Which static radios reach a base through static radios, every hop's truth
/// RSS >= threshold_dbm (a breadth-first search from the bases).
std::vector<bool> truthConnectedStatics(const TruthLinks& truth, const std::vector<TruthRadio>& statics,
                                        double threshold_dbm);

/// Whether a robot at `point` (power `tx_power_dbm`) has a hop >= threshold
/// to a static radio that `connected` (truthConnectedStatics) marks.
bool truthRobotConnected(const TruthLinks& truth, const std::vector<TruthRadio>& statics,
                         const std::vector<bool>& connected, std::size_t point, double tx_power_dbm,
                         double threshold_dbm);

/// The junction test of the distance policy.
struct JunctionParams {
  /// Radius of the ring around the robot's cell [m], (0, 100].
  double ring_radius_m = 8.0;
  /// The ring's cells: horizontal distance from the robot's cell within
  /// ring_radius_m +- ring_width_m / 2 [m], (0, 20].
  double ring_width_m = 2.0;
  /// ... and reachable from the robot's cell by a path of at most this many
  /// times ring_radius_m (no branch behind a wall), [1, 10].
  double max_path_factor = 2.0;
  /// A junction has at least this many branches, [2, 16].
  int min_branches = 3;
  /// A branch is a connected group of at least this many ring cells (smaller: noise), [1, 100].
  int min_branch_cells = 2;
  void validate() const;  ///< throws ParamError (`junction.<field>`)
};

/// The number of separate branches of free space leaving `cell`: the
/// connected groups (CellGraph moves between ring cells) of the ring cells
/// (see JunctionParams), groups smaller than min_branch_cells ignored. A
/// corridor gives 2, a dead end 1, a T or a crossing 3 or 4, a wide open
/// room 1 (one ring all round). Cell out of range: 0.
int countBranches(const CellGraph& graph, std::size_t cell, const JunctionParams& params);

enum class RelayPolicyKind { kDistance, kRss, kPropeml };
const char* toString(RelayPolicyKind k);
/// "distance", "rss", "propeml"; an error otherwise.
Expected<RelayPolicyKind> parseRelayPolicy(const std::string& name);

struct RelayPolicyParams {
  RelayPolicyKind policy = RelayPolicyKind::kDistance;
  /// Relays each robot carries, [0, 100].
  int relays_per_robot = 3;
  /// A hop is up when its truth RSS is at least this [dBm], [-200, 50].
  double threshold_dbm = -85.0;
  /// Replay step (the report period of the mission) [s], [0.1, 60].
  double step_s = 2.0;
  /// Measurement noise of a report [dB] (the simulator's), [0, 20].
  double noise_std_db = 2.0;
  /// Reports below this are not heard [dBm], [-200, 50].
  double sensitivity_dbm = -92.0;
  /// Transmit power of a dropped relay [dBm], [-50, 50].
  double relay_tx_power_dbm = 17.0;
  /// Seed of the measurement noise.
  int seed = 1;
  /// distance: drop after this much path since the last static radio [m], (0, 1e4].
  double distance_m = 30.0;
  /// distance: a robot within this of a static radio's point passes it (the path restarts) [m], [0, 100].
  double pass_radius_m = 3.0;
  /// distance: a junction drop needs at least this much path since the last static radio [m], [0, 1e4].
  double junction_min_spacing_m = 10.0;
  /// distance: the junction test's cells are recomputed every this [s], [0.1, 3600].
  double junction_period_s = 4.0;
  JunctionParams junction;
  /// rss: drop when the measured RSS from every static radio is below this [dBm], [-200, 50].
  double rss_drop_dbm = -75.0;
  /// propeml: advice every this much mission time [s], [0.1, 3600].
  double advice_period_s = 10.0;
  /// propeml: the advice's settings.
  RelayAdviceParams advice;
  /// propeml and the junction test: the signal-map cells (coarse by
  /// default: 2 m, at most 3000, to bound the cost of an advice).
  SignalMapParams cells = [] {
    SignalMapParams p;
    p.resolution_m = 2.0;
    p.max_cells = 3000;
    return p;
  }();
  /// propeml: learning updates every this much mission time [s], [1, 3600].
  double learning_update_period_s = 60.0;
  /// Noise-floor samples for pairs silent this long [s] (0: none), [0, 3600].
  double augment_silence_s = 120.0;
  /// Noise floor of the augmented samples [dBm].
  double noise_floor_dbm = -94.0;
  /// Throws ParamError (`relays.<field>`, or the nested struct's key).
  void validate() const;
};

/// A relay a policy dropped.
struct RelayDrop {
  std::string robot_id;
  std::string relay_id;
  double t_s = 0.0;
  std::size_t point = 0;  ///< route point index
  std::string reason;     ///< "distance", "junction", "rss", "drop_now", "go_back"
};

struct RelayPolicyResult {
  std::size_t robot_steps = 0;      ///< (robot, step) with the robot's position known
  std::size_t connected_steps = 0;  ///< ... of which the robot was connected to a base
  std::map<std::string, std::size_t> robot_steps_by_robot, connected_steps_by_robot;
  std::vector<RelayDrop> drops;
  std::size_t steps = 0;
  std::size_t samples_measured = 0, samples_augmented = 0;  ///< fed to the learner
  std::size_t learner_updates = 0;
  std::map<std::string, std::size_t> advice;  ///< propeml: advice counts by action
  std::size_t advice_errors = 0;             ///< propeml: advice that failed (robot off the cells, ...)
  std::size_t junction_tests = 0;
  double seconds_map = 0.0, seconds_learning = 0.0, seconds_policy = 0.0;  ///< wall time by part
  std::vector<std::string> warnings;
  /// connected_steps / robot_steps (0 without a robot step).
  double connectedFraction() const {
    return robot_steps ? double(connected_steps) / double(robot_steps) : 0.0;
  }
};

/// Runs one policy on a mission (see the file comment). `learner` is needed
/// by kPropeml (its models advise and learn online); for the rules it may be
/// null (nothing is learned: the rules do not use a model). The mission's
/// own relays and rss.csv are not used. A base is the route point of its id,
/// else the point nearest its first pose. Errors: bad params, no base or no
/// robot, a base with neither, kPropeml without a learner.
Expected<RelayPolicyResult> runRelayPolicy(const Mission& mission, const TruthLinks& truth,
                                           const RelayPolicyParams& params, const MapParams& map_params,
                                           const FeatureParams& feature_params, OnlineLearner* learner);

}  // namespace propeml
