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
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "propeml/common/expected.h"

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
  /// far the nearest one is ("not in the explored free space").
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

 private:
  std::vector<Eigen::Vector3d> cells_;
  std::vector<std::vector<std::pair<std::size_t, double>>> adj_;
  CellGraphParams params_;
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
  double p_drop = 0.9;
  /// A cell counts as connected at this probability, (0, 1].
  double p_min = 0.8;
  /// Above this the robot's own connection is comfortable: keep exploring, [p_drop, 1].
  double p_keep = 0.97;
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
  double ahead_share = 0.5;
  /// Pacing, with a budget in RelayContext: such an early drop (before the
  /// robot's own link fades) is advised only once the time since the robot's
  /// last drop reaches pace_share x (mission time left / relays left), the
  /// even spread of what it carries over what is left; 0: no pacing, [0, 10].
  double pace_share = 0.5;
  void validate() const;  ///< throws ParamError (`relay_advice.<field>`)
};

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
};

enum class RelayAction { kKeepGoing, kDropNow, kGoBack, kNoneKnown };
const char* toString(RelayAction a);

struct RelayAdvice {
  RelayAction action = RelayAction::kNoneKnown;
  Eigen::Vector3d drop_position = Eigen::Vector3d::Zero();  ///< the best drop cell (kDropNow: the robot's)
  double drop_p_connected = 0.0;      ///< that cell's own connection to a base
  double robot_p_connected = 0.0;     ///< the robot's cell's connection now
  std::size_t cells_gained = 0;       ///< target cells a relay there would connect (p >= p_min)
  std::size_t cells_target = 0;       ///< target cells not connected today
  std::vector<Eigen::Vector3d> path;  ///< kGoBack: from the robot's cell to the drop cell
  std::string reason;                 ///< one sentence for the operator
};

/// P(a link between two positions is up), e.g. the default model's
/// linkProbability with a relay's power; must be thread-compatible const.
using LinkProbabilityFn = std::function<double(const Eigen::Vector3d&, const Eigen::Vector3d&)>;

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
