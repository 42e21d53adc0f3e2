#include "propeml/decisions/connectivity_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

namespace propeml {

namespace {

/// predictEdge from the link's features.
Expected<RadioEdge> edgeFrom(const Expected<LinkFeatureSet>& f, const PathLossModel& model, const RadioVertex& a,
                             const RadioVertex& b, double threshold_dbm) {
  using R = Expected<RadioEdge>;
  if (!f) return R::failure(f.error());
  const Prediction d = model.predictDistribution(f.value());
  if (!std::isfinite(d.mean_db)) return R::failure("the model's prediction is not finite");
  const double weaker = std::min(a.tx_power_dbm, b.tx_power_dbm);
  RadioEdge e;
  e.rss_dbm = weaker - d.mean_db;
  e.std_db = d.std_db > 0.0 && std::isfinite(d.std_db) ? d.std_db : 1e-3;
  e.p_link = d.linkProbability(weaker, threshold_dbm);
  return e;
}

}  // namespace

Expected<RadioEdge> predictEdge(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                const PathLossModel& model, const RadioVertex& a, const RadioVertex& b,
                                double threshold_dbm) {
  return edgeFrom(extractor.compute(map, a.position_m, b.position_m), model, a, b, threshold_dbm);
}

Expected<RadioGraph> predictRadioGraph(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                       const PathLossModel& model, std::vector<RadioVertex> vertices,
                                       const std::vector<LinkMeasurement>& measurements, double now_s,
                                       const RadioGraphParams& params) {
  using R = Expected<RadioGraph>;
  if (const auto valid = validateParams(params); !valid) return R::failure(valid.error());
  const std::size_t n = vertices.size();
  // every pair with a static end: predicted if it can be, else a placeholder a measurement may fill
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  std::vector<LinkQuery> links;
  for (std::size_t a = 0; a < n; ++a) {
    for (std::size_t b = a + 1; b < n; ++b) {
      if (vertices[a].kind == RadioVertexKind::kRobot && vertices[b].kind == RadioVertexKind::kRobot) continue;
      pairs.emplace_back(a, b);
      links.push_back({vertices[a].position_m, vertices[b].position_m});
    }
  }
  const std::vector<Expected<LinkFeatureSet>> features = extractor.computeBatch(map, links);  // one read view
  std::vector<RadioEdge> edges;
  std::vector<bool> predicted;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    const auto [a, b] = pairs[i];
    auto e = edgeFrom(features[i], model, vertices[a], vertices[b], params.connectivity_threshold_dbm);
    RadioEdge edge = e ? e.value() : RadioEdge();
    edge.a = a;
    edge.b = b;
    edges.push_back(edge);
    predicted.push_back(e.ok());
  }
  combineWithMeasurements(edges, vertices, measurements, now_s, params);
  std::vector<RadioEdge> kept;
  for (std::size_t i = 0; i < edges.size(); ++i) {
    if (predicted[i] || edges[i].measured) kept.push_back(edges[i]);
  }
  return solveRadioGraph(std::move(vertices), std::move(kept), params);
}

Expected<PositionConnectivity> connectPosition(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                               const PathLossModel& model, const RadioGraph& graph,
                                               const Eigen::Vector3d& position) {
  using R = Expected<PositionConnectivity>;
  if (!position.allFinite()) return R::failure("the position is not finite");
  const std::size_t n = graph.vertices.size();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> p(n, nan), rss(n, -std::numeric_limits<double>::infinity());
  MapReadView view = map.read();  // one view and cache for the links to every vertex
  LinkFeatureExtractor::BatchCache cache;
  for (std::size_t i = 0; i < n; ++i) {
    const RadioVertex& v = graph.vertices[i];
    if (v.kind == RadioVertexKind::kRobot || i >= graph.connectivity.size() || !graph.connectivity[i].connected()) {
      continue;
    }
    auto f = extractor.compute(view, v.position_m, position, cache);
    if (!f) continue;
    const Prediction d = model.predictDistribution(f.value());
    if (!std::isfinite(d.mean_db)) continue;
    p[i] = d.linkProbability(v.tx_power_dbm, graph.connectivity_threshold_dbm);
    rss[i] = v.tx_power_dbm - d.mean_db;
  }
  const CellConnectivity c = connectCell(graph, p);
  PositionConnectivity out;
  if (c.first_radio < 0) return out;
  const std::size_t first = std::size_t(c.first_radio);
  const Connectivity& via = graph.connectivity[first];
  out.p_connected = c.p_connected;
  out.hops = c.hops;
  out.path = via.path;
  out.bottleneck_rss_dbm = std::min(rss[first], via.bottleneck_rss_dbm);
  return out;
}

LinkProbabilityFn modelLinkProbability(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                       std::shared_ptr<const PathLossModel> model, double tx_power_dbm,
                                       double threshold_dbm) {
  const double min_d = extractor.params().min_link_distance_m;
  const OccupancyMap* m = &map;
  const LinkFeatureExtractor* x = &extractor;
  return [m, x, model, min_d, tx_power_dbm, threshold_dbm](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    if ((a - b).norm() < min_d) return 1.0;
    auto f = x->compute(*m, a, b);
    if (!f) return 0.0;
    return model->linkProbability(f.value(), tx_power_dbm, threshold_dbm);
  };
}

Expected<ConnectivityMap> computeConnectivityMap(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                                 const PathLossModel& model, const std::vector<StaticRadio>& radios,
                                                 const SignalMapParams& signal_params, const RadioGraph& graph,
                                                 const CellGraphParams& cell_params, double p_min,
                                                 SignalMapCache* cache, const CancelToken* cancel) {
  using R = Expected<ConnectivityMap>;
  auto m = computeSignalMap(map, extractor, model, radios, signal_params, &graph, cache, cancel);
  if (!m) return R::failure(m.error());
  if (isCancelled(cancel)) return R::failure(kCancelledError);
  m.value().p_min = p_min;
  ConnectivityMap out;
  std::vector<Eigen::Vector3d> positions;
  positions.reserve(m->cells.size());
  out.p_connected.reserve(m->cells.size());
  for (const SignalCell& c : m->cells) {
    positions.push_back(c.position);
    out.p_connected.push_back(c.p_connected);
  }
  auto cells = CellGraph::build(positions, cell_params);
  if (!cells) return R::failure("paths through the explored space not built: " + cells.error());
  out.cells = std::move(cells.value());
  out.signal_map = std::make_shared<const SignalMap>(std::move(m.value()));
  return out;
}

}  // namespace propeml
