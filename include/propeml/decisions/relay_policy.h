#pragma once
/// @file propeml/decisions/relay_policy.h
/// Relay policies evaluated on a simulated mission whose radio truth is known
/// (the tool `propeml_relays`). ROS-free.
///
/// The truth: a mission's optional route_points.csv and truth_links.csv
/// (docs/mission_format.md, "Truth links"): points every ~2 m of each robot's
/// route plus the bases, and the ray-traced path gain of every pair of them.
/// The RSS of a link a -> b is P_a + path_gain_db; a pair without a row has
/// no link.
///
/// runRelayPolicy() replays the mission's robot routes and scans in steps of
/// `step_s`, with a relay policy in the loop. Every policy gets the same
/// routes, relay budget and noise (see below); what a robot does differs.
/// - Route time: each robot follows its route (poses.csv) in its own route
///   time, which equals mission time until it walks back to drop a relay
///   (go_back): it then retraces its route at the speed it drove it (the
///   route time runs backwards), drops at the route point it reaches,
///   drives forward again to where it turned and resumes its route there,
///   the time of the walk lost (its route is later by twice the walk; the
///   mission still ends at the same time). It is scored at every step on the
///   way. Its scans enter the map when its route time first passes them.
/// - A robot at route time tau stands at its route point: the nearest (to
///   its position at tau) of its own route points with t_s <= tau; a robot
///   with no such point snaps to the nearest point of all.
/// - The static radios are the bases and the relays dropped, each at a
///   route point, at most `relays_per_robot` per robot, never within
///   min_relay_spacing_m of another static radio.
/// - Every step, every pair among the robots and the static radios is
///   "heard" in each direction as the node would: truth RSS + noise,
///   reported when >= sensitivity_dbm. A pair without a truth row does not
///   hear each other (the truth table leaves out pairs with no path or
///   below its min gain): it is silence like any other. The noise of a
///   report is a function of (seed, transmitter's point, receiver's point,
///   step), not of a shared random stream, so every policy hears the same
///   noise on the same link at the same time whatever it dropped.
/// - Reports go into the radio graph for measurement_window_s, with a
///   report at the noise floor for each silent pair with a static end
///   (withSilence, as the node does; combineWithMeasurements: a measured
///   hop overrides a prediction it contradicts). With a learner, the reports featurised on the map as it
///   is then feed OnlineLearner::addSample, plus a noise-floor sample for a
///   pair silent for augment_silence_s; when addSample says an update is
///   due, updateDue() runs (the node's schedule, learning/update_period_s).
/// - A robot is connected at a step when a path robot -> static radios ->
///   base exists whose every hop has truth RSS (no noise; the weaker
///   direction, min(P_a, P_b) + gain) >= threshold_dbm. Robots do not relay.
/// - With a model (the learner's default model, or `diagnostic_model` for
///   the rules), every robot-step also gets the predicted probability that
///   the robot is connected: the node's radio graph (predictRadioGraph over
///   the static radios and the robots, with the recent reports and silence)
///   and the robot vertex's p_connected; its reliability against the truth
///   goes into RelayPolicyResult::reliability_steps.
///
/// Policies (decided each step per robot on its route with relays left):
/// - kDistance: drop at the robot's point when its path since the last
///   static radio it passed (within pass_radius_m) or dropped reaches
///   distance_m, or when it stands at a junction of the explored free space
///   (countBranches >= junction.min_branches) at least
///   junction_min_spacing_m of path after the last static radio;
/// - kRss (the paper's rule): drop when the noisy measured RSS from every
///   static radio is below rss_drop_dbm (with the noise floor -94 dBm, an
///   SNR threshold of rss_drop_dbm + 94 dB; a silent radio counts as below);
/// - kRssLadder: the robot's k-th relay (k = 1, 2, ...) when the measured
///   RSS from every static radio falls below max(ladder_start_dbm - (k-1)
///   ladder_step_db, ladder_floor_dbm) (-55, -60, ..., -85, -86 dBm);
/// - kMarble (MARBLE's beacon rules, as read from their published beacon
///   monitors): no drop within marble_base_clear_m of a
///   base; the robot's first drop once it has driven marble_first_m of
///   route; after that a drop when no static radio is within
///   marble_spacing_m, at a junction (countBranches) unless one is within
///   marble_junction_clear_m, at a turn (>= marble_turn_move_m moved and >=
///   marble_turn_deg of heading change since the last heading taken) unless
///   one is within marble_turn_clear_m;
/// - kPropeml: every advice.publish_period_s (the node's ~relay_advice period),
///   and at once for a robot that stops hearing the chain (ask_on_loss), the node's advice for the robot's goal
///   (its route advice_lookahead_s ahead: the autonomy's planned path, what
///   a team passes to ~suggest_relay as goals): the radio graph
///   (predictRadioGraph with the recent reports and silence), the
///   connectivity map over signal-map cells (computeConnectivityMap, coarse:
///   cells.resolution_m, at most cells.max_cells; as the node's signal-map
///   worker keeps it: computed every cells.refresh_period_s and again when a
///   static radio is added, the advice between reading the latest one) and
///   adviseRelay with the
///   model's link probability at the relay's power (modelLinkProbability),
///   offering as drop places only the cells near the robot's own past route
///   points (droppable). A relay another robot is walking back to drop is
///   counted as in place (a committed drop: in the graph with predicted links
///   only, not silent, and in the spacing), so two robots in convoy do not
///   both drop at one place; the cells where the robot measured take p from
///   its measurements there (relay_advice.measured_places). The drop point is the robot's past route point
///   nearest the advised cell; the probability that decides is the one at
///   that point, with what the robot measured there (the RSS it heard from
///   each static radio when it passed; silence as the noise floor) instead
///   of the prediction for those radios: below advice.p_drop, no drop; no
///   drop_now at a step whose report heard no static radio at the threshold.
///   A relay is on the air from its drop (RadioVertex::on_air_since_s).
///   drop_now drops at the robot's point; go_back walks back (see route
///   time); keep_going / none_known, or advice that connects no new cell,
///   do nothing. The retreat is the advice's too (RetreatAdvice, with each
///   robot's RouteLinks: what it heard from the static radios at each route
///   point it stood on, silence included, fed as the node feeds its own):
///   an advised retreat walks the robot back to its passed route point at
///   the retreat point and drops there; a drop refused at its point falls
///   back on the retreat point when the advice found one;
/// - kOracle (a reference that knows the truth): with the same actions and
///   budget, a robot drops at its point when it is connected now and would
///   not be at its next step's point (the route ahead, in truth), if a
///   relay there is connected; a robot already not connected walks back to
///   its latest past route point where a relay would be connected.

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"
#include "propeml/map/map_params.h"
#include "propeml/io/mission.h"
#include "propeml/decisions/relay_planning.h"
#include "propeml/decisions/signal_map.h"

namespace propeml {

class OnlineLearner;
class PathLossModel;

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
  /// Loads DIR/route_points.csv and DIR/truth_links.csv (the links row by
  /// row: ~24 bytes a row at the peak of the read, the rows as read and then
  /// the sorted links; 8 once loaded). Errors (naming the
  /// file and line): a missing file or column, a bad or non-finite number, a
  /// duplicated point id, a link row naming an unknown point, a == b, or a
  /// pair given twice (the first row that repeats a pair); no point at all.
  static Expected<TruthLinks> load(const std::string& directory);
  /// The same from memory (tests). The same errors.
  static Expected<TruthLinks> create(std::vector<RoutePoint> points, const std::vector<Gain>& gains);

  std::size_t size() const { return points_.size(); }
  const RoutePoint& point(std::size_t i) const { return points_[i]; }
  /// Index of a point id, or -1.
  long find(const std::string& id) const;
  /// Path gain of the pair [dB]: -inf without a row, +inf for i == j (the same place).
  double gainDb(std::size_t i, std::size_t j) const;
  std::size_t links() const { return link_to_.size(); }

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
  // The links by their lower point i (rows): link_to_[k] (the higher point
  // j, ascending within a row) and link_gain_db_[k] for k in
  // [row_start_[i], row_start_[i + 1]).
  std::vector<std::size_t> row_start_;
  std::vector<std::uint32_t> link_to_;
  std::vector<float> link_gain_db_;
  /// A link as read: its points (lower first), gain, and the row it came
  /// from (its line or index; the top bit: the row named the higher point first).
  struct Link {
    std::uint32_t lo, hi;
    float gain_db;
    std::uint32_t row;
  };
  static constexpr std::uint32_t kSwapped = 0x80000000u;
  /// Checks and indexes the points (the ids once each, the robots' points by time).
  static Expected<void> setPoints(TruthLinks& t, std::vector<RoutePoint> points);
  /// The links into the rows; on a pair given twice, its first repetition
  /// in the rows' order (and nothing is set).
  static std::optional<Link> setLinks(TruthLinks& t, std::vector<Link> links);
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

/// What the truth says about a drop point at the time of the drop: its
/// connection through the static radios then in place (the new relay not
/// among them), as a radio of `relay_power_dbm` there.
struct DropTruth {
  /// A hop >= threshold to a static radio that `connected` marks.
  bool connected = false;
  /// Index (in `statics`) of the strongest hop to a connected static radio, -1: none.
  int best_radio = -1;
  /// Its truth RSS [dBm] (-inf: none; may be below the threshold).
  double best_hop_rss_dbm = -std::numeric_limits<double>::infinity();
  /// The strongest hop to any static radio, connected or not (-1 / -inf: none).
  int best_any_radio = -1;
  double best_any_hop_rss_dbm = -std::numeric_limits<double>::infinity();
};

/// truthAtDrop: see DropTruth. `connected` as truthConnectedStatics gives it.
DropTruth truthAtDrop(const TruthLinks& truth, const std::vector<TruthRadio>& statics,
                      const std::vector<bool>& connected, std::size_t point, double relay_power_dbm,
                      double threshold_dbm);

/// A robot's truth link at a step.
enum class TruthLinkState {
  kConnected,  ///< a hop >= threshold to a static radio connected to a base
  kStranded,   ///< hops >= threshold only to static radios not connected to a base
  kNoLink,     ///< no hop >= threshold to any static radio
};

/// The robot's TruthLinkState at `point`; `linked` (optional) gets the
/// indices of the static radios it has a hop >= threshold to.
TruthLinkState truthRobotLinkState(const TruthLinks& truth, const std::vector<TruthRadio>& statics,
                                   const std::vector<bool>& connected, std::size_t point, double tx_power_dbm,
                                   double threshold_dbm, std::vector<std::size_t>* linked = nullptr);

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

enum class RelayPolicyKind { kDistance, kRss, kRssLadder, kMarble, kPropeml, kOracle };
const char* toString(RelayPolicyKind k);
/// Every policy, in the order of the table.
std::vector<RelayPolicyKind> allRelayPolicies();
/// The rules (distance, rss, rss_ladder, marble): their robots never walk back, so their
/// route times, and the maps built from them, are the mission's (runRelayPolicies shares one).
bool followsTheRoutes(RelayPolicyKind k);
/// "distance", "rss", "rss_ladder", "marble", "propeml", "oracle"; an error otherwise.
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
  /// propeml: the robot's goal for the advice (~suggest_relay's goals): where
  /// its own route has it this much later [s] (its planned path; the cells
  /// within advice.goal_radius_m of it are what should stay connected); 0:
  /// no goal, every explored cell not connected is a target. [0, 3600].
  double advice_lookahead_s = 20.0;
  /// propeml: drop_now where the robot's own link fades even when the advice
  /// knows no target cell it would connect (nothing explored ahead yet).
  bool fading_drop = true;
  /// propeml: the advice gets each robot's route with what it measured
  /// there (RelayContext::route), so that it can advise the retreat of a
  /// robot that lost the chain by its own measurements (adviseRelay,
  /// RetreatAdvice: back to the newest place whose measured link makes a
  /// relay there connected, drop there); false: no route, no retreat.
  bool retreat_on_loss = true;
  /// propeml: a robot that hears the chain at this step no longer (no static
  /// radio at the connectivity threshold, where it did at its step before)
  /// asks for advice at once (~suggest_relay), not at the next advice
  /// period; false: every robot is advised at the periods only.
  bool ask_on_loss = true;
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
  /// rss_ladder: the first step [dBm], [-200, 50].
  double ladder_start_dbm = -55.0;
  /// rss_ladder: each further relay this much lower [dB], [0, 100].
  double ladder_step_db = 5.0;
  /// rss_ladder: the lowest step [dBm], [-200, 50].
  double ladder_floor_dbm = -86.0;
  /// marble: the robot's first drop after this much route [m], [0, 1e4].
  double marble_first_m = 100.0;
  /// marble: never a drop within this of a base [m], [0, 1e4].
  double marble_base_clear_m = 10.0;
  /// marble: a drop when no static radio is within this [m], (0, 1e4].
  double marble_spacing_m = 30.0;
  /// marble: a junction drop unless a static radio is within this [m], [0, 1e4].
  double marble_junction_clear_m = 10.0;
  /// marble: a turn drop unless a static radio is within this [m], [0, 1e4].
  double marble_turn_clear_m = 15.0;
  /// marble: a turn is a heading change of at least marble_turn_deg over at least this much movement [m], (0, 100].
  double marble_turn_move_m = 4.0;
  double marble_turn_deg = 30.0;  ///< [0, 180]
  /// No relay is dropped within this of another static radio [m], [0, 100].
  double min_relay_spacing_m = 1.0;
  /// Noise-floor samples for pairs silent this long [s] (0: none), [0, 3600].
  double augment_silence_s = 120.0;
  /// Noise floor of the augmented samples [dBm].
  double noise_floor_dbm = -94.0;
  /// Throws ParamError (`relays.<field>`, or the nested struct's key).
  void validate() const;
};

/// A relay a policy dropped, with the diagnostic of the drop: what the
/// policy predicted about the drop point and what the truth had there.
struct RelayDrop {
  std::string robot_id;
  std::string relay_id;
  double t_s = 0.0;
  std::size_t point = 0;  ///< route point index
  /// "distance", "junction", "rss", "rss_ladder", "marble_first", "marble_spacing",
  /// "marble_junction", "marble_turn", "drop_now", "go_back", "oracle_now", "oracle_back"
  std::string reason;
  /// propeml: the advice's sentence that led to the drop (RelayAdvice::reason,
  /// or the retreat's); "" for the rules and the oracle.
  std::string advice;

  // --- prediction (NaN / "" without a model)
  /// The predicted probability that the drop point is connected to a base
  /// (connectPosition over the node's radio graph of the static radios, with
  /// the recent reports and silence): propeml: its model's at the advised
  /// cell; the rules: the diagnostic model's (runRelayPolicy) at the drop's
  /// route point, computed for information (the rules do not use it).
  double predicted_p_connected = std::numeric_limits<double>::quiet_NaN();
  /// The same model's prediction at the drop's route point (propeml: the
  /// route point nearest the advised cell; the rules: = predicted_p_connected).
  double predicted_p_at_point = std::numeric_limits<double>::quiet_NaN();
  /// The first hop of the prediction at the advised position (connectCell's
  /// first_radio; "" none), its predicted link probability and mean RSS
  /// (the weaker direction) [dBm], and that radio's predicted connection.
  std::string predicted_first_radio;
  double predicted_first_hop_p_link = std::numeric_limits<double>::quiet_NaN();
  double predicted_first_hop_rss_dbm = std::numeric_limits<double>::quiet_NaN();
  double predicted_first_radio_p_connected = std::numeric_limits<double>::quiet_NaN();
  /// propeml: distance from the advised drop position to the drop's route point [m] (the rules: 0).
  double advised_offset_m = 0.0;
  /// propeml: the probability that decided, at the drop's route point with
  /// the robot's own measurements there (NaN for the rules).
  double decided_p_connected = std::numeric_limits<double>::quiet_NaN();
  /// go_back: mission time of the walk back to the drop point [s] (the
  /// robot then drives as long forward again); 0 for a drop where it stands.
  double walk_back_s = 0.0;

  // --- truth at the drop's time (truthAtDrop: the static radios then in place)
  bool truth_connected = false;
  std::string truth_best_radio;  ///< strongest hop to a connected static radio ("" none)
  double truth_best_hop_rss_dbm = -std::numeric_limits<double>::infinity();
  std::string truth_best_any_radio;  ///< strongest hop to any static radio ("" none)
  double truth_best_any_hop_rss_dbm = -std::numeric_limits<double>::infinity();
  /// Truth RSS of the hop to predicted_first_radio [dBm] (NaN: no first radio)
  /// and whether that radio was connected to a base in truth.
  double truth_first_hop_rss_dbm = std::numeric_limits<double>::quiet_NaN();
  bool truth_first_radio_connected = false;

  /// The p that decided (decided_p_connected; the rules:
  /// predicted_p_connected) >= advice.p_drop (the confidence propeml needs
  /// to drop) but not connected in truth.
  bool false_confident = false;
  /// Robot-steps (any robot) not connected with a hop >= threshold to this
  /// relay (TruthLinkState::kStranded on it).
  std::size_t stranded_robot_steps = 0;
};

/// The drops' diagnostic summed over a run (RelayDrop), and why robots were
/// not connected (TruthLinkState at each robot-step).
struct RelayDiagnostic {
  double p_drop = 0.98;              ///< the confidence threshold used (advice.p_drop)
  std::size_t drops_predicted = 0;   ///< drops with a prediction
  std::size_t drops_connected = 0;   ///< drops connected in truth when dropped
  std::size_t false_confident = 0;   ///< RelayDrop::false_confident
  /// ... of which the predicted first hop was below the threshold in truth
  /// (the model over-predicted that hop), or it was up but its radio was
  /// not connected in truth (an earlier relay's error carried on), or no first radio.
  std::size_t false_confident_first_hop = 0, false_confident_upstream = 0, false_confident_no_first = 0;
  std::size_t disconnected_steps = 0;  ///< robot-steps not connected
  /// ... with no hop to any static radio (and, of those, the robot had relays left)
  std::size_t no_link_steps = 0, no_link_steps_relays_left = 0;
  /// ... with hops only to relays not connected to a base
  std::size_t stranded_steps = 0;
  /// ... of which with a hop to a false-confident relay: the connected
  /// time lost while such relays were the robot's only link.
  std::size_t false_confident_steps = 0;
  /// propeml: advice given (per robot) with the robot's truth at that time;
  /// the robot's predicted connection (RelayAdvice::robot_p_connected) >=
  /// p_drop; ... of which the robot was not connected in truth.
  std::size_t advice_checked = 0, advice_robot_confident = 0, advice_robot_confident_disconnected = 0;
  /// propeml: advice whose robot was not connected in truth, by action.
  std::map<std::string, std::size_t> advice_disconnected;
};

/// Adds a finished run's drops up into a RelayDiagnostic's drop counts
/// (drops_*, false_confident*, from each RelayDrop's fields; the step and
/// advice counts are left as they are). `threshold_dbm`: a first hop is up
/// at this truth RSS.
void summarizeDrops(const std::vector<RelayDrop>& drops, double threshold_dbm, RelayDiagnostic& out);

/// Predicted probabilities against outcomes: 10 bins of p.
struct ReliabilityTable {
  static constexpr int kBins = 10;
  std::array<std::size_t, kBins> n{}, n_true{};
  std::array<double, kBins> sum_p{};
  /// One prediction p (clamped to [0, 1]; NaN ignored) and its outcome.
  void add(double p, bool outcome);
  std::size_t total() const;
  /// Expected calibration error: sum over bins of n_b / N |mean p_b - share true_b| (NaN when empty).
  double ece() const;
};

/// One robot at one step of the replay (RelayPolicyResult::timeline).
struct RelayStep {
  double t_s = 0.0;
  std::string robot;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  ///< its route point
  /// "route" (following it), "back" (walking back to drop), "forth" (returning after a drop)
  std::string walk;
  int relays_left = 0;
  /// Predicted p of a connection to a base (the model of reliability_steps); NaN: none
  double p_connected = std::numeric_limits<double>::quiet_NaN();
  bool connected = false;  ///< in truth
  /// propeml: the advice's action for the robot at this step (RelayAction's
  /// name, or "retreat"); "" when it was not advised at this step
  std::string advice;
  /// ... and the robot's own p_connected in that advice (NaN: not advised)
  double advice_robot_p = std::numeric_limits<double>::quiet_NaN();
};

struct RelayPolicyResult {
  std::size_t robot_steps = 0;      ///< (robot, step) with the robot's position known
  std::size_t connected_steps = 0;  ///< ... of which the robot was connected to a base
  std::map<std::string, std::size_t> robot_steps_by_robot, connected_steps_by_robot;
  std::vector<RelayDrop> drops;
  /// Every robot-step in time order, robots in mission order within a step.
  std::vector<RelayStep> timeline;
  RelayDiagnostic diagnostic;
  std::size_t steps = 0;
  std::size_t samples_measured = 0, samples_augmented = 0;  ///< fed to the learner
  std::size_t learner_updates = 0;
  std::map<std::string, std::size_t> advice;  ///< propeml: advice counts by action
  std::size_t advice_errors = 0;             ///< propeml: advice that failed (robot off the cells, ...)
  std::size_t junction_tests = 0;
  /// Predicted p_connected of every robot-step (RelayPolicyResult's model:
  /// the learner's default, or the diagnostic model) against the truth.
  ReliabilityTable reliability_steps;
  /// The same at each drop (predicted_p_at_point against truth_connected).
  ReliabilityTable reliability_drops;
  /// propeml: advice to drop that the p at the drop point (with the robot's
  /// measurements) refused, and go_back advice with no free route point.
  std::size_t advice_refused_at_point = 0, advice_no_free_point = 0;
  /// propeml: drop_now advice not taken because the robot's report of that
  /// step heard no static radio at the connectivity threshold.
  std::size_t advice_refused_unheard = 0;
  /// propeml: walks back to the newest point with a measured link (RelayPolicyParams::retreat_on_loss).
  std::size_t advice_retreats = 0;
  /// Mission time robots spent walking back and forth for go_back drops [s].
  double walk_s = 0.0;
  double seconds_map = 0.0, seconds_learning = 0.0, seconds_policy = 0.0;  ///< wall time by part
  /// ... of which (policy) propeml's connectivity maps, and the scoring of the robot-steps [s]
  double seconds_connectivity = 0.0, seconds_score = 0.0;
  /// propeml: connectivity maps computed, their (cell, radio) links and the
  /// links whose features the previous map's (its SignalMapCache) gave.
  std::size_t connectivity_maps = 0, connectivity_links = 0, connectivity_links_reused = 0;
  /// ... of the links, those whose prediction, or (predicted anew) mean,
  /// novelty term or novelty search the previous map gave
  /// (SignalMap::predictions_reused, means_reused, novelties_reused,
  /// novelties_updated).
  std::size_t connectivity_predictions_reused = 0, connectivity_means_reused = 0, connectivity_novelties_reused = 0,
              connectivity_novelties_updated = 0;
  /// ... their cells, and of those the ones at a cell of the map before (SignalMap::cells_matched).
  std::size_t connectivity_cells = 0, connectivity_cells_matched = 0;
  /// ... of those maps, how many had more candidate cells than cells.max_cells
  /// (they keep the cells nearest the robots), and the most candidates of one.
  std::size_t connectivity_maps_truncated = 0, connectivity_most_candidate_cells = 0;
  /// Wall time of the whole run (runRelayPolicies: of this policy's steps; 0 from runRelayPolicy).
  double seconds_total = 0.0;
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
///
/// The diagnostic (RelayDrop's fields, RelayPolicyResult::diagnostic): at
/// each drop, the truth (truthAtDrop) and the prediction: kPropeml's from
/// its learner's default model as the advice had it; a rule's, only with
/// `diagnostic_model` (e.g. the starting models' default, not learning),
/// from that model and the static radios then in place, the same radio
/// graph and connectCell as kPropeml's (without reports between static
/// radios: a rule's run does not simulate them). It changes no decision.
Expected<RelayPolicyResult> runRelayPolicy(const Mission& mission, const TruthLinks& truth,
                                           const RelayPolicyParams& params, const MapParams& map_params,
                                           const FeatureParams& feature_params, OnlineLearner* learner,
                                           const PathLossModel* diagnostic_model = nullptr);

/// One policy of runRelayPolicies(): runRelayPolicy()'s arguments.
struct RelayPolicyRun {
  RelayPolicyParams params;
  OnlineLearner* learner = nullptr;
  const PathLossModel* diagnostic_model = nullptr;
};

/// runRelayPolicy() for each run, step by step side by side (each run's
/// result is the same as on its own). The rules' robots never walk back, so
/// their route times, hence their maps, are the same: they share one map,
/// its scans integrated once (by the first rule run) instead of once per
/// rule; propeml and oracle keep their own. Every run needs the same step_s.
/// Memory: one map for the rules plus one per propeml / oracle run, all at once.
Expected<std::vector<RelayPolicyResult>> runRelayPolicies(const Mission& mission, const TruthLinks& truth,
                                                          const std::vector<RelayPolicyRun>& runs,
                                                          const MapParams& map_params,
                                                          const FeatureParams& feature_params);

}  // namespace propeml
