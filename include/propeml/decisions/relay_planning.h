#pragma once
/// @file propeml/decisions/relay_planning.h
/// Planning aids on the connectivity map (ROS-free): paths through the
/// explored free space, the nearest place where a robot that lost its link
/// gets it back, and where to drop the next relay.
///
/// The explored free space is the signal map's cells (receiver positions at
/// antenna height over the mapped floor, one per grid bin: signal_map.h). A
/// robot can move between two cells whose bins touch horizontally (the 8
/// neighbours of a bin, any z bin) when their heights differ by at most
/// `max_step_m`; the cost is the straight distance between them. Paths
/// follow these moves, so they go round walls rather than through them, and
/// never leave the explored space.

#include <Eigen/Core>
#include <cstddef>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "propeml/common/cancel.h"
#include "propeml/common/expected.h"
#include "propeml/decisions/radio_graph.h"

namespace propeml {

struct CellGraphParams {
  /// Grid cell edge [m] (SignalMapParams::resolution_m), (0, 20].
  double resolution_m = 1.0;
  /// Largest height difference between neighbouring cells a robot drives [m], (0, 10].
  double max_step_m = 0.6;
  /// A query position is snapped to the nearest cell within this [m], (0, 100].
  double snap_distance_m = 2.0;
  void validate() const;  ///< throws ParamError (`planning.<field>`)
};

/// The moves between the cells of a signal map.
class CellGraph {
 public:
  /// Errors: bad params, a non-finite position.
  static Expected<CellGraph> build(const std::vector<Eigen::Vector3d>& cells, const CellGraphParams& params);

  std::size_t size() const { return cells_.size(); }
  const Eigen::Vector3d& cell(std::size_t i) const { return cells_[i]; }
  /// The nearest cell within snap_distance_m of p, or an error saying how
  /// far the nearest one is ("not in the explored free space"). Of cells
  /// at the same distance, the lowest index. Searches the grid bins around
  /// p outwards (a full scan only when p is far from every bin).
  Expected<std::size_t> snap(const Eigen::Vector3d& p) const;

  /// Shortest path lengths [m] from `start` to every cell (+inf: unreachable)
  /// and the predecessor of each on its path (-1: start or unreachable).
  struct Paths {
    std::vector<double> length_m;
    std::vector<long> previous;
    /// Cell indices from the start to `goal` (empty if unreachable).
    std::vector<std::size_t> to(std::size_t goal) const;
  };
  Paths shortestPaths(std::size_t start) const;

  /// The cells neighbouring cell i and the distances to them.
  const std::vector<std::pair<std::size_t, double>>& neighbours(std::size_t i) const { return adj_[i]; }
  const CellGraphParams& params() const { return params_; }

 private:
  /// The nearest cell to p (finite) and its distance: the bins around p's,
  /// ring by ring, until no farther ring can hold a nearer cell.
  std::pair<std::size_t, double> nearest(const Eigen::Vector3d& p) const;
  /// The same by a scan of every cell.
  std::pair<std::size_t, double> nearestByScan(const Eigen::Vector3d& p) const;

  std::vector<Eigen::Vector3d> cells_;
  std::vector<std::vector<std::pair<std::size_t, double>>> adj_;
  CellGraphParams params_;
  /// The cells of each horizontal bin (resolution_m), in index order; the bins' range.
  struct BinHash {
    std::size_t operator()(const std::pair<long, long>& b) const {
      return std::hash<long>()(b.first) * 1000003u ^ std::hash<long>()(b.second);
    }
  };
  std::unordered_map<std::pair<long, long>, std::vector<std::size_t>, BinHash> bins_;
  long bin_min_x_ = 0, bin_max_x_ = -1, bin_min_y_ = 0, bin_max_y_ = -1;
};

/// Where a robot gets its link back.
struct NearestConnected {
  bool found = false;              ///< false: no reachable cell has p >= p_min
  std::size_t cell = 0;            ///< the cell reached
  double p_connected = 0.0;        ///< its probability of a connection to a base
  double path_length_m = 0.0;
  std::vector<Eigen::Vector3d> path;  ///< cell positions from the start's cell to it
};

/// The nearest cell (by path length through the explored free space) whose
/// probability of a connection is at least p_min. Errors: p_min outside
/// [0, 1], sizes that do not match, a start outside the explored space.
Expected<NearestConnected> nearestConnected(const CellGraph& graph, const std::vector<double>& p_connected,
                                            const Eigen::Vector3d& start, double p_min);

struct RelayAdviceParams {
  /// A relay is dropped only where its own connection to a base is at least this, (0, 1].
  double p_drop = 0.98;
  /// A cell counts as connected at this probability, (0, 1].
  double p_min = 0.8;
  /// Above this the robot's own connection is comfortable: keep exploring, [p_drop, 1].
  double p_keep = 0.995;
  /// Candidate drop cells evaluated (spread evenly over the reachable candidates), [1, 10000].
  int max_candidates = 40;
  /// Cells farther than this from a candidate are not counted as covered by it [m], (0, 1e4].
  double max_link_distance_m = 150.0;
  /// Goals given: the cells within this of a goal [m] are what should stay connected, (0, 1000].
  double goal_radius_m = 10.0;
  /// Used by the node: ~relay_advice is published every this [s], [0.5, 3600].
  double publish_period_s = 5.0;
  /// No drop cell within this of a static radio given in RelayContext [m]: a
  /// relay there covers nearly what that radio covers already, [0, 1000].
  double min_static_spacing_m = 10.0;
  /// With goals, a robot still well connected (p >= p_keep) is told to drop
  /// now when at least this share of the cells near its goals are not
  /// connected (the link ahead falls) and its own cell would connect them, (0, 1].
  double ahead_share = 0.75;
  /// Pacing, with a budget in RelayContext: such an early drop (before the
  /// robot's own link fades) is advised only once the time since the robot's
  /// last drop reaches pace_share x (mission time left / relays left), the
  /// even spread of what it carries over what is left; 0: no pacing, [0, 10].
  double pace_share = 0.5;
  /// The retreat (RelayContext::route): the robot counts as lost when the
  /// probability that a relay where it stands connects, from what it
  /// measured there, is below this; 0: no retreat, [0, 1].
  double retreat_p_lost = 0.5;
  /// RouteLinks: reports within this of a place are measurements of that
  /// place [m], (0, 100].
  double route_place_radius_m = 1.0;
  /// RouteLinks: at most this many places per robot (the oldest forgotten
  /// first), [1, 1e5].
  int route_max_places = 2000;
  /// With RelayContext::route and radio_graph: the cells of the places the
  /// robot measured take the probability from what it measured there
  /// (measuredRelayProbability) instead of the prediction, for the robot's
  /// own connection and for the drop candidates (evidence over prediction).
  bool measured_places = true;
  void validate() const;  ///< throws ParamError (`relay_advice.<field>`)
};

/// P(a link between two positions is up), e.g. the default model's
/// linkProbability with a relay's power; must be thread-compatible const.
using LinkProbabilityFn = std::function<double(const Eigen::Vector3d&, const Eigen::Vector3d&)>;

/// What a static radio sounded like at one place of a robot's route.
struct HeardRadio {
  double sum_gain_db = 0.0;  ///< path gains of the reports heard (RSS - the transmitter's power)
  std::size_t n = 0;         ///< reports heard
  std::size_t silent = 0;    ///< times the pair was on the air and nothing was heard
};

/// A place of a robot's route and what it measured there.
struct RoutePlace {
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  ///< the first measurement's position
  double first_t_s = 0.0, last_t_s = 0.0;
  std::map<std::string, HeardRadio> heard;  ///< by static radio id
};

/// A robot's recent route with the links it measured to the static radios
/// (bases, relays), the evidence of the retreat (adviseRelay). Bounded: a
/// measurement within place_radius_m of a known place (the one updated last
/// first, then the nearest) goes to it, else it starts a new place; beyond
/// max_places the oldest place is forgotten. Non-finite input is ignored.
/// Not thread-safe (the node guards it).
class RouteLinks {
 public:
  explicit RouteLinks(double place_radius_m = RelayAdviceParams().route_place_radius_m,
                      std::size_t max_places = std::size_t(RelayAdviceParams().route_max_places));
  /// The robot at `at` heard static radio `radio_id` at t_s with this path
  /// gain (the report's RSS minus its transmitter's power; either direction).
  void heard(const Eigen::Vector3d& at, double t_s, const std::string& radio_id, double path_gain_db);
  /// The robot at `at` was on the air at t_s and did not hear `radio_id`.
  void silent(const Eigen::Vector3d& at, double t_s, const std::string& radio_id);
  /// In the order they were first visited (oldest first).
  const std::vector<RoutePlace>& places() const { return places_; }
  /// The place measured last (where the robot stands, as far as its
  /// measurements go), or -1.
  long latest() const { return latest_; }
  /// The nearest place within place_radius_m of p, or -1.
  long near(const Eigen::Vector3d& p) const;
  void clear();

 private:
  RoutePlace* placeAt(const Eigen::Vector3d& at, double t_s);
  double radius_m_;
  std::size_t max_places_;
  std::vector<RoutePlace> places_;
  long latest_ = -1;
};

/// How a relay's links are judged from what a robot measured (the retreat).
struct MeasuredLinkParams {
  double relay_tx_power_dbm = 20.0;  ///< the relay the robot would drop
  /// Noise of one report [dB] (RadioGraphParams::measurement_std_db): a mean of n has std / sqrt(n), > 0.
  double measurement_std_db = 3.0;
  double noise_floor_dbm = -94.0;    ///< a radio only silent at a place: a report at this, as transmitted
  double min_link_distance_m = 0.05;  ///< closer to a radio than this: linked (FeatureParams)
};

/// P(a relay at `position` reaches a base), from what the robot measured at
/// `place` (null: nothing measured): connectCell over the graph's bases and
/// relays with, for each, the link's probability from the place's
/// measurements (the mean path gain heard, std measurement_std_db /
/// sqrt(n), at min(radio's power, relay's power); only silence: a report at
/// the noise floor) and where the place has none of that radio, p_link's
/// prediction (p_link(radio, position), at the relay's power).
double measuredRelayProbability(const RadioGraph& graph, const RoutePlace* place, const Eigen::Vector3d& position,
                                const LinkProbabilityFn& p_link, const MeasuredLinkParams& params);

/// What the advice may know beyond the map; every field optional.
struct RelayContext {
  /// The cells where the robot can drop a relay (one flag per cell, e.g. the
  /// places it has been); null: every cell.
  const std::vector<bool>* droppable = nullptr;
  /// The static radios in place (bases, relays): no drop cell within
  /// min_static_spacing_m of one.
  std::vector<Eigen::Vector3d> statics;
  /// The budget: relays the robot still carries (<= 0: not given, no pacing).
  int relays_left = 0;
  /// Mission time left [s] (not > 0: not given, no pacing).
  double time_left_s = 0.0;
  /// Time since the robot's last drop, or since the mission started [s] (NaN: not given, no pacing).
  double since_last_drop_s = std::numeric_limits<double>::quiet_NaN();
  /// Whether pacing applies: all three budget fields given.
  bool hasBudget() const { return relays_left > 0 && time_left_s > 0 && since_last_drop_s >= 0; }
  /// The retreat (adviseRelay): the robot's recent route with what it
  /// measured there, and the radio graph of the static radios (the one the
  /// cells' p_connected came from); both needed, and relays_left > 0.
  const RouteLinks* route = nullptr;
  const RadioGraph* radio_graph = nullptr;
  MeasuredLinkParams measured;
  /// Polled before the advice and per drop candidate weighed (each costs
  /// targets x p_link): once set, adviseRelay returns kCancelledError.
  const CancelToken* cancel = nullptr;
};

enum class RelayAction { kKeepGoing, kDropNow, kGoBack, kNoneKnown };
const char* toString(RelayAction a);

/// Where a robot that lost the chain walks back to drop a relay.
struct RetreatAdvice {
  /// The robot is lost by its own measurements: a relay where it last
  /// measured would reach a base with p (robot_p_measured) < retreat_p_lost.
  bool lost = false;
  /// Lost, and a place of its route qualifies (point below).
  bool found = false;
  /// Walk back to `point` and drop there: found, and the advice has no
  /// go_back to a drop its measurements trust (RelayAdvice::action is then
  /// what it was; the retreat replaces it).
  bool advised = false;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  double p_connected = 0.0;  ///< a relay there, from what the robot measured there
  double robot_p_measured = std::numeric_limits<double>::quiet_NaN();
  double since_s = 0.0;  ///< how long ago the robot measured there (the newest measurement there) [s]
  std::string reason;
};

struct RelayAdvice {
  RelayAction action = RelayAction::kNoneKnown;
  Eigen::Vector3d drop_position = Eigen::Vector3d::Zero();  ///< the best drop cell (kDropNow: the robot's)
  double drop_p_connected = 0.0;      ///< that cell's own connection to a base
  double robot_p_connected = 0.0;     ///< the robot's cell's connection now
  std::size_t cells_gained = 0;       ///< target cells a relay there would connect (p >= p_min)
  std::size_t cells_target = 0;       ///< target cells not connected today
  std::vector<Eigen::Vector3d> path;  ///< kGoBack: from the robot's cell to the drop cell
  std::string reason;                 ///< one sentence for the operator
  RetreatAdvice retreat;              ///< with RelayContext::route
};

/// Where the robot at `robot` should drop its next relay.
/// - Targets: the reachable cells not connected today (p < p_min): with
///   goals, those within goal_radius_m of a goal; without, all of them (the
///   explored space ahead of the robot).
/// - Candidates: the reachable cells whose own connection is >= p_drop,
///   droppable (RelayContext::droppable) and not within min_static_spacing_m
///   of a static radio (RelayContext::statics: a relay next to one connects
///   little new); at most max_candidates of them, spread evenly by path
///   distance from the robot (the robot's own cell always included when it
///   qualifies).
/// - A candidate's value: the targets within max_link_distance_m that a
///   relay there would connect, p_link(candidate, target) * p(candidate) >=
///   p_min. The best: most cells, then the shortest way back.
/// - The action, from the robot's own connection p:
///   - below p_drop -> kGoBack to the best candidate (it can no longer drop
///     where it stands);
///   - at or above p_keep -> kKeepGoing, unless the link ahead falls: with
///     goals, at least ahead_share of the cells near the goals are targets
///     (not connected), the robot's own cell qualifies and is worth >= 90 %
///     of the best candidate and connects at least one target -> kDropNow
///     while the robot can still drop where it stands (a walk back later
///     costs its time and the time disconnected on the way). With a budget
///     (RelayContext::hasBudget) this early drop is paced: only once
///     since_last_drop_s >= pace_share * time_left_s / relays_left, so that
///     a robot does not spend its relays back to back early in the mission
///     and keeps them for the passages still ahead; otherwise kKeepGoing
///     with the reason saying when the pace allows the next one;
///   - in between (the link fades) -> kDropNow if the robot's cell
///     qualifies and is worth at least 90 % of the best candidate, else
///     kGoBack. The fading link is never paced.
///   No candidate: kNoneKnown.
/// - The retreat (RetreatAdvice; with RelayContext::route and radio_graph,
///   relays_left > 0 and retreat_p_lost > 0): evidence over an unsure
///   prediction. The robot's own p is measuredRelayProbability at the place
///   it measured last (RouteLinks::latest(); what it heard where it stands);
///   below retreat_p_lost it is lost (a drop there would not connect,
///   whatever the map predicts). Its retreat point is then the newest place
///   of its route (by the time it last measured there), other than that one and not within min_static_spacing_m
///   of a static radio, where a relay would reach a base with p >= p_drop
///   from what the robot measured there. The retreat is advised unless the
///   action is kGoBack to a drop that connects a target cell and whose p
///   from the measurements at the place nearest it (RouteLinks::near; else
///   the prediction) is >= p_drop: the robot walks back to the retreat point
///   along its route and drops there. The action and its fields stay as
///   computed above.
/// Errors: bad params, sizes that do not match, a robot outside the
/// explored space, a static radio or goal not finite.
Expected<RelayAdvice> adviseRelay(const CellGraph& graph, const std::vector<double>& p_connected,
                                  const Eigen::Vector3d& robot, const std::vector<Eigen::Vector3d>& goals,
                                  const LinkProbabilityFn& p_link, const RelayAdviceParams& params,
                                  const RelayContext& context);
/// The same with only the droppable flags (null: every cell) and nothing else known.
Expected<RelayAdvice> adviseRelay(const CellGraph& graph, const std::vector<double>& p_connected,
                                  const Eigen::Vector3d& robot, const std::vector<Eigen::Vector3d>& goals,
                                  const LinkProbabilityFn& p_link, const RelayAdviceParams& params,
                                  const std::vector<bool>* droppable = nullptr);

}  // namespace propeml
