#pragma once
/// @file propeml/decisions/radio_graph.h
/// The radio graph of a team and its connectivity to the base station(s).
/// ROS-free.
///
/// Vertices: the base stations, the static relays and the robots. Edges:
/// every pair of vertices, with the predicted RSS of the link, its standard
/// deviation and p_link, the probability that the link is up (its RSS at or
/// above the connectivity threshold in both directions). A link measured
/// recently counts (combineWithMeasurements).
///
/// Connectivity of a vertex: the most probable path to any base, i.e. the
/// path maximising the product of its edge probabilities (a shortest path on
/// -log p_link, Dijkstra from every base at once). Its probability is that
/// product. The product is the probability that every hop is up *if the
/// hops fail independently*. They do not quite: links that share a passage
/// share its shadowing, so the product is optimistic for hops through the
/// same obstruction and pessimistic for nothing; and only the best path
/// counts (a second, disjoint path would raise the true probability). So
/// p_connected is a lower bound of "some path is up" under independence and
/// a ranking, not a guarantee.

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "propeml/common/expected.h"

namespace propeml {

enum class RadioVertexKind { kBase, kRelay, kRobot };
const char* toString(RadioVertexKind k);

struct RadioVertex {
  std::string id;
  RadioVertexKind kind = RadioVertexKind::kRelay;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  ///< antenna, map frame
  double tx_power_dbm = 20.0;
  /// A static radio on the air since [s] (its drop or announcement; -inf:
  /// since before any report window). A pair is not silent before both
  /// ends could have been heard (withSilence).
  double on_air_since_s = -std::numeric_limits<double>::infinity();
};

/// One undirected link of the graph.
struct RadioEdge {
  std::size_t a = 0, b = 0;  ///< vertex indices, a < b
  /// RSS of the link's weaker direction [dBm]: min(P_a, P_b) - path loss.
  double rss_dbm = -std::numeric_limits<double>::infinity();
  double std_db = 1.0;   ///< standard deviation of rss_dbm [dB], > 0
  double p_link = 0.0;   ///< P(rss >= threshold), in [0, 1]
  bool measured = false;  ///< a recent measurement went into rss_dbm / std_db
  std::size_t n_measurements = 0;
};

struct RadioGraphParams {
  /// A link is up when its RSS is at least this [dBm] (both directions).
  double connectivity_threshold_dbm = -85.0;
  /// Measurements of a pair newer than this [s] count (both directions).
  double measurement_window_s = 10.0;
  /// Noise of one RSS report [dB] (radio quantisation, fading): a mean of n
  /// reports has std measurement_std_db / sqrt(n). (0, 50].
  double measurement_std_db = 3.0;
  /// Edges with p_link below this are left out of paths (they would only
  /// make a path of probability < this). [0, 1).
  double min_p_link = 1e-6;
  void validate() const;  ///< throws ParamError (`radio_graph.<field>`)
};

/// P(RSS >= threshold) of a Gaussian RSS N(rss_dbm, std_db^2), in [0, 1].
double linkUpProbability(double rss_dbm, double std_db, double threshold_dbm);

/// One RSS report of a pair (either direction).
struct LinkMeasurement {
  std::size_t a = 0, b = 0;  ///< vertex indices (any order)
  double t_s = 0.0;          ///< when
  double rss_dbm = 0.0;      ///< measured RSS [dBm]
  double tx_power_dbm = 20.0;  ///< power of the transmitter of this report
};

/// How measurements and predictions combine: the predicted RSS of an edge is
/// a Gaussian prior N(rss, std^2); the recent reports of the pair (newer than
/// now - measurement_window_s), each converted to the edge's weaker
/// direction (rss - tx_power + min(P_a, P_b)), are observations with noise
/// measurement_std_db; the edge gets the posterior (precision-weighted mean,
/// std = 1 / sqrt(1/std^2 + n/sigma_m^2)) and p_link from it. Many
/// consistent reports therefore dominate the prediction; one report moves it
/// part of the way. A measured hop overrides a prediction it contradicts:
/// when the reports' mean is more than kConflictSigmas x sqrt(std^2 +
/// sigma_m^2 / n) from the predicted RSS, the edge gets the reports alone
/// (mean, sigma_m / sqrt(n)): a model wrong by 30 dB on a link is not
/// averaged with one report that says so. Silence (a report at the noise
/// floor for a pair that heard nothing over the window) counts as a report.
/// A pair with a robot end uses only its reports of the last
/// kMovingPairWindow_s before its newest one: the robot moves, and a report
/// from 10 m back describes another link. Reports with out-of-range indices
/// or non-finite values are ignored.
/// See combineWithMeasurements.
constexpr double kConflictSigmas = 3.0;
constexpr double kMovingPairWindow_s = 1.0;

void combineWithMeasurements(std::vector<RadioEdge>& edges, const std::vector<RadioVertex>& vertices,
                             const std::vector<LinkMeasurement>& measurements, double now_s,
                             const RadioGraphParams& params);

/// Silence as evidence: `measurements` plus, for every pair with a static end
/// (base or relay) whose two ends are on the air but that was not heard, one
/// report at `noise_floor_dbm` (transmitter: the first vertex of the pair,
/// at its power). Static radios are always on the air (every radio reports
/// what it hears, as in propeml-mission/1: a base that reports nothing hears
/// nothing); a robot is when it sent or received a report newer than now_s -
/// window_s. A static pair is silent with no report between them in the
/// window (the report: at now_s); a pair with a robot end, with none within
/// kMovingPairWindow_s of the robot's newest report (the robot moved: the
/// report is at that newest time, so it is the pair's newest). A relay that hears the robot but not the base thus counts as
/// evidence against the predicted relay-base link (combineWithMeasurements).
/// Robot-robot pairs get none (robots do not relay). A radio put down lately
/// (RadioVertex::on_air_since_s) is not silent before it could be heard:
/// its static ends must have been on the air kMovingPairWindow_s before the
/// silence's time (now_s for a static pair, the robot's newest report for
/// a robot's; the same report rate that window assumes). Until then its
/// links are predicted only (a relay dropped this instant is not a dead one).
std::vector<LinkMeasurement> withSilence(const std::vector<RadioVertex>& vertices,
                                         std::vector<LinkMeasurement> measurements, double now_s, double window_s,
                                         double noise_floor_dbm);

/// A vertex's best path to a base.
struct Connectivity {
  double p_connected = 0.0;     ///< product of p_link over the path (1 for a base)
  std::vector<std::size_t> path;  ///< vertex indices from this vertex to the base (empty: none)
  double bottleneck_rss_dbm = -std::numeric_limits<double>::infinity();  ///< weakest hop (+inf for a base)
  int hops = -1;                ///< edges on the path (0: a base, -1: no path)
  bool connected() const { return hops >= 0; }
};

/// The graph: vertices, edges and each vertex's connectivity.
struct RadioGraph {
  std::vector<RadioVertex> vertices;
  std::vector<RadioEdge> edges;
  std::vector<Connectivity> connectivity;  ///< per vertex
  double connectivity_threshold_dbm = -85.0;
  /// Index of the vertex with this id, or -1.
  int find(const std::string& id) const;
};

/// Most probable paths to the bases (Dijkstra on -log p_link from every base
/// at once; ties broken by fewer hops). Edges may be any subset of the
/// pairs; an edge with p_link < min_p_link or bad indices is skipped. Errors:
/// invalid params, or no base among the vertices.
Expected<RadioGraph> solveRadioGraph(std::vector<RadioVertex> vertices, std::vector<RadioEdge> edges,
                                     const RadioGraphParams& params);

/// A receiver position's connection to a base through its best first radio:
/// max over static radios r of p_link(position, r) * p_connected(r).
struct CellConnectivity {
  double p_connected = 0.0;
  int first_radio = -1;  ///< vertex index of the first hop (-1: none)
  int hops = -1;         ///< hops to the base including the first (-1: none)
};

/// `p_link_to_vertex[i]`: the probability of the link from the position to
/// vertex i (NaN or out of [0, 1]: no link). Robots are not relays: only
/// base and relay vertices are first hops.
CellConnectivity connectCell(const RadioGraph& graph, const std::vector<double>& p_link_to_vertex);

}  // namespace propeml
