#pragma once
/// @file propeml/decisions/connectivity_map.h
/// The radio graph of a team predicted on the map, and the connection of a
/// receiver position through it (docs/connectivity.md). ROS-free; the
/// model-free graph is radio_graph.h, the planning aids relay_planning.h.
///
/// Thread safety: the map is read through OccupancyMap's thread-safe
/// queries (LinkFeatureExtractor::compute), so these may run while scans are
/// integrated; `model` must not change meanwhile (PathLossModel's predict is
/// const).

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"
#include "propeml/models/models.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/decisions/radio_graph.h"
#include "propeml/decisions/relay_planning.h"
#include "propeml/decisions/signal_map.h"

namespace propeml {

/// The link a (transmitter) -> b (receiver) predicted with `model`: the RSS
/// of the weaker direction (min(P_a, P_b) - path loss), its std and p_link at
/// `threshold_dbm`. Errors: the features' (ends too close or too far, not
/// addressable).
Expected<RadioEdge> predictEdge(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                const PathLossModel& model, const RadioVertex& a, const RadioVertex& b,
                                double threshold_dbm);

/// The radio graph of `vertices`: an edge per pair (robot-robot pairs
/// left out: robots do not relay) predicted by predictEdge (a pair whose
/// features fail has no predicted edge), the recent measurements combined
/// in (combineWithMeasurements: a measured pair without a prediction gets
/// its edge from the measurements alone), then solveRadioGraph. Edges with
/// neither a prediction nor a measurement are left out.
/// Cost: about V_static x V feature computations.
/// Errors: those of solveRadioGraph (bad params, no base).
Expected<RadioGraph> predictRadioGraph(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                       const PathLossModel& model, std::vector<RadioVertex> vertices,
                                       const std::vector<LinkMeasurement>& measurements, double now_s,
                                       const RadioGraphParams& params);

/// A receiver position's connection to a base.
struct PositionConnectivity {
  double p_connected = 0.0;          ///< p_link(position, first radio) x p_connected(first radio)
  std::vector<std::size_t> path;     ///< vertex indices: the first radio ... the base (empty: none)
  double bottleneck_rss_dbm = -std::numeric_limits<double>::infinity();  ///< weakest hop, the first included
  int hops = -1;                     ///< hops including the first (-1: none)
  bool connected() const { return hops >= 0; }
};

/// The connection of a receiver at `position` (map frame) through its best
/// first radio (connectCell over the graph's bases and relays, each link
/// radio -> position predicted with `model` at the radio's power). Errors: a
/// non-finite position.
Expected<PositionConnectivity> connectPosition(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                               const PathLossModel& model, const RadioGraph& graph,
                                               const Eigen::Vector3d& position);

/// P(the link a -> b is up) with `model` at `tx_power_dbm` and
/// `threshold_dbm` (adviseRelay's LinkProbabilityFn, as ~suggest_relay and
/// the relay simulation use it): 1 for ends closer than the extractor's
/// min_link_distance_m, 0 where the features fail. `model` is kept alive by
/// the function (pass an aliasing shared_ptr of its ModelSet).
LinkProbabilityFn modelLinkProbability(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                       std::shared_ptr<const PathLossModel> model, double tx_power_dbm,
                                       double threshold_dbm);

/// What ~connectivity, ~get_nearest_connected and ~suggest_relay answer
/// from: the signal map with each cell's connection through a radio graph,
/// and the moves between its cells.
struct ConnectivityMap {
  std::shared_ptr<const SignalMap> signal_map;
  CellGraph cells;                  ///< over signal_map->cells, in their order
  std::vector<double> p_connected;  ///< per cell
};

/// computeSignalMap(map, extractor, model, radios, signal_params, &graph,
/// cache, cancel) then CellGraph::build over its cells (the node's
/// signal-map refresh and the relay simulation both call this); `cancel` is
/// polled again before the cell graph is built. Errors: theirs,
/// kCancelledError.
Expected<ConnectivityMap> computeConnectivityMap(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                                 const PathLossModel& model, const std::vector<StaticRadio>& radios,
                                                 const SignalMapParams& signal_params, const RadioGraph& graph,
                                                 const CellGraphParams& cell_params, double p_min,
                                                 SignalMapCache* cache = nullptr,
                                                 const CancelToken* cancel = nullptr);

}  // namespace propeml
