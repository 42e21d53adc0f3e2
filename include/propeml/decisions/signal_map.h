#pragma once
/// @file propeml/decisions/signal_map.h
/// The signal-strength map of the node: the best predicted RSS from a set of
/// static radios (base station, dropped relays) at receiver positions spread
/// over the explored free space, so a person sees where the link ends.
///
/// Thread safety: every function reads the map only through read views
/// (OccupancyMap::read()), never through OccupancyMap::tree(), so it may run
/// on a worker thread while scans are integrated.

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <unordered_map>
#include <vector>

#include "propeml/common/cancel.h"
#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"
#include "propeml/models/models.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/decisions/radio_graph.h"

namespace propeml {

struct SignalMapParams {
  /// Grid cell edge [m]: one receiver position per cell. (0, 20] and at
  /// least the map resolution (checked by signalMapCells / computeSignalMap).
  double resolution_m = 1.0;
  /// Receiver antenna height above the floor [m], (0, 5].
  double antenna_height_m = 0.5;
  /// The floor is searched at most this far below a free voxel [m], (0, 20].
  double floor_search_m = 3.0;
  /// A cell needs this much headroom [m] above its floor with no occupied or
  /// maybe-occupied voxel (a robot fits there): it keeps cells off the tops
  /// of partly mapped walls under a ceiling. [0, 10]; 0: no check.
  double min_clearance_m = 1.5;
  /// Used by the node (and the relay simulation, which keeps the node's
  /// connectivity map): the map is recomputed every this [s], [0.5, 3600],
  /// and at once when an announcement adds or moves a static radio.
  double refresh_period_s = 10.0;
  /// A cell whose best RSS is at least this [dBm] has a link, [-200, 50];
  /// also the threshold of SignalCell::p_link.
  double connectivity_threshold_dbm = -85.0;
  /// Bound on the work of one refresh, >= 1: beyond this many candidate
  /// cells, the max_cells nearest to a robot are kept where robots are
  /// known (computeSignalMap with a graph that has robot vertices;
  /// signalMapCells with `near`), else the first max_cells in the sorted
  /// order; SignalMap::truncated is set. (The first in the sorted order
  /// are the lowest x: a robot exploring beyond them had no cell to be
  /// advised from, on a mine larger than max_cells cells.)
  std::size_t max_cells = 100000;
  /// Worker threads of computeSignalMap, [1, 64].
  int threads = 1;
  /// Time budget of one refresh [s], [0, 3600]; 0: none. With a
  /// SignalMapCache (the node keeps one), a per-link refresh that reaches it
  /// stops after the cells in progress: the map then has the cells it
  /// computed and, for the others, the previous refresh's values (their age
  /// in SignalCell::age_refreshes; a cell never computed yet is left out),
  /// and the next refresh starts at the cell where this one stopped
  /// (round-robin through the sorted cells), so a map too big for the
  /// budget still advances. Link-field refreshes and refreshes without a
  /// cache are always full.
  double max_refresh_s = 0.0;
  /// Features from link fields (link_field.h): one traversal per (cell,
  /// radio) link, with the Fresnel-zone search read from distances computed
  /// once per refresh instead of searched around every sample; the line of
  /// sight and the two-ray term are the extractor's, the diffraction term
  /// close to it (docs/propem.md "Link fields" gives how close, measured).
  /// Every refresh is then a full one: a cache is left empty. A box of the
  /// cells and radios beyond LinkFieldParams::max_voxels falls back to the
  /// per-link features (SignalMap::link_field says which ran).
  bool link_field = false;

  /// Throws ParamError naming the key (`signal_map.<field>`) and the value.
  void validate() const;
};

/// A radio that stays where it was put (base station, relay).
struct StaticRadio {
  std::string id;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< antenna, map frame [m]
  double tx_power_dbm = 0.0;
};

struct SignalCell {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< receiver antenna position (map frame) [m]
  double rss_dbm = 0.0;    ///< best predicted RSS over the radios [dBm] (always finite)
  int best_radio = 0;      ///< index into SignalMap::radios
  bool connected = false;  ///< rss_dbm >= connectivity_threshold_dbm
  /// Predictive std of the best radio's RSS [dB] (PathLossModel::predictDistribution).
  double rss_std_db = 0.0;
  /// The probability of a link: the largest over the radios of
  /// P(RSS >= connectivity_threshold_dbm) (PathLossModel::linkProbability),
  /// in [0, 1]. A lower bound of P(at least one radio links) whatever the
  /// dependence between the radios' errors.
  double p_link = 0.0;
  /// With a radio graph (SignalMap::has_connectivity): the probability that
  /// a receiver here is connected to a base through its best first radio
  /// and that radio's path (connectCell, radio_graph.h), in [0, 1]; the
  /// first radio (index into SignalMap::radios, -1: none) and the hops to
  /// the base including the first (-1: none).
  double p_connected = 0.0;
  int first_radio = -1;
  int hops = -1;
  /// Refreshes since this cell was computed: 0 by this one, k > 0 carried
  /// over from the refresh k before (SignalMapParams::max_refresh_s).
  int age_refreshes = 0;
};

struct SignalMap {
  std::vector<SignalCell> cells;  ///< in the order of signalMapCells (cells without any link omitted)
  std::vector<StaticRadio> radios;
  double connectivity_threshold_dbm = -85.0;
  double resolution_m = 1.0;        ///< SignalMapParams::resolution_m (cell edge, for drawing)
  std::size_t links = 0;            ///< (cell, radio) predictions made
  std::size_t candidate_cells = 0;  ///< cells found before the max_cells bound
  bool truncated = false;           ///< candidate_cells > max_cells
  double compute_s = 0.0;           ///< wall time of computeSignalMap [s]
  /// With a SignalMapCache: (cell, radio) links whose features were reused
  /// from the previous refresh (counted in `links` too: they are predicted).
  std::size_t links_reused = 0;
  /// With a SignalMapCache: cells at a position of a cell of the previous
  /// refresh (bit for bit; only their links can take features over).
  std::size_t cells_matched = 0;
  /// With a SignalMapCache: map blocks (16^3 voxels) whose classes or surface
  /// planes changed since the previous refresh, and of their 4^3-voxel
  /// sub-blocks those that changed (a link is computed again only if one of
  /// these is within its reach).
  std::size_t blocks_changed = 0;
  std::size_t sub_blocks_changed = 0;
  /// With a SignalMapCache: the map's version (OccupancyMap::version) was
  /// the one the previous refresh swept, so its cells and block
  /// fingerprints were taken over without a sweep of the map.
  bool cells_reused = false;
  /// With a SignalMapCache: links whose prediction was taken over with their
  /// features (the model's revision, PathLossModel::revision, the radio's
  /// power and the threshold as in the previous refresh; counted in
  /// links_reused too).
  std::size_t predictions_reused = 0;
  /// With a SignalMapCache: links predicted anew (not in predictions_reused)
  /// from the previous refresh's mean of their features (the model's
  /// meanRevision unchanged: e.g. only the std's online calibration
  /// changed); from its novelty term (the scale's noveltyRevision
  /// unchanged); and from its novelty search brought up to date with the
  /// references taken since (only those searched: the nearest one then is
  /// still held). The prediction is the same as one made from scratch.
  std::size_t means_reused = 0;
  std::size_t novelties_reused = 0;
  std::size_t novelties_updated = 0;
  /// computeSignalMap had a radio graph: the cells' p_connected, first_radio, hops are set.
  bool has_connectivity = false;
  /// The features came from link fields (SignalMapParams::link_field).
  bool link_field = false;
  /// Cells computed by this refresh (the others, if any, carried over).
  std::size_t cells_computed = 0;
  /// The refresh stopped at SignalMapParams::max_refresh_s before every cell.
  bool partial = false;
  /// Cells below this p_connected count as not connected (drawn faint and
  /// hatched; the node sets relay_advice.p_min), [0, 1].
  double p_min = 0.8;
};

/// What a refresh of the signal map keeps for the next one (incremental
/// refresh, computeSignalMap's `cache`): a fingerprint of every sub-block
/// of 4^3 voxels (their classes and surface planes, taken in the sweep that
/// finds the cells; kept by block of 16^3 voxels, Data::BlockPrint), and
/// the features of every (cell, radio) link. The
/// next refresh sweeps the map again only if its version changed
/// (OccupancyMap::version; else the cells and fingerprints are the same)
/// and computes the features only of the links that are new (a
/// new cell position or a radio at a new position) or whose reach (what
/// the extractor reads, plus two voxels: the segment widened by its Fresnel
/// search or, if a sample of it was inside an obstacle then, by as far as
/// that sample's search for the free edge went (LinkFeatureSet::
/// read_reach_m, at most max_edge_search_m), and the floor search straight
/// down from each antenna)
/// meets a sub-block whose fingerprint changed; a link whose features are taken
/// over keeps its prediction too while the model's revision
/// (PathLossModel::revision), the radio's power and the threshold are the
/// same, else it is predicted again. The result equals that of a refresh without the cache (tested),
/// except that a change made and undone while a refresh runs may go
/// unnoticed until the link's reach changes again. Different feature or
/// cell parameters, or another map resolution, start afresh.
/// Memory: one LinkFeatureSet (~150 bytes) and one prediction (48 bytes) per link kept,
/// 512 bytes per block with a known voxel.
/// One cache per signal map; not thread-safe (one refresh at a time).
class SignalMapCache {
 public:
  void clear() { data = Data(); }
  bool empty() const { return !data.valid; }
  /// Links whose features are kept.
  std::size_t links() const { return data.features.size(); }
  /// The clock of SignalMapParams::max_refresh_s [s] (monotonic; called
  /// from the refresh's threads): std::chrono::steady_clock unless set (a
  /// test sets one that advances with the work done).
  void setClock(std::function<double()> clock) { clock_ = std::move(clock); }

  /// What computeSignalMap keeps between refreshes.
  struct Data {
    bool valid = false;
    FeatureParams features_params;
    SignalMapParams cell_params;
    double map_resolution_m = 0.0;
    /// A map block's fingerprints: of each of its 4^3-voxel sub-blocks
    /// (the sum of its known voxels' prints: key, class, surface plane; 0:
    /// none known). A link reads the same voxels as before if no sub-block
    /// within its reach changed.
    struct BlockPrint {
      static constexpr int kSubBits = 2;  ///< a sub-block: 2^kSubBits voxels a side
      static constexpr int kSubsPerAxis = 1 << (4 - kSubBits);  ///< in a 16^3 block
      std::array<std::uint64_t, kSubsPerAxis * kSubsPerAxis * kSubsPerAxis> sub{};
    };
    std::unordered_map<std::uint64_t, BlockPrint> blocks;  ///< block id -> fingerprints (blocks with a known voxel)
    /// The map's version from the start to the end of the sweep that found
    /// the cells and blocks (0: it changed meanwhile; the next refresh sweeps).
    std::uint64_t map_version = 0;
    std::vector<Eigen::Vector3d> cells;
    /// The cells before the max_cells bound, if it left some out (else they are `cells`).
    std::vector<Eigen::Vector3d> candidates;
    bool candidates_cut = false;
    std::vector<Eigen::Vector3d> radios;       ///< radio positions (the features do not depend on the power)
    std::vector<LinkFeatureSet> features;      ///< cells.size() x radios.size(), a row per cell
    /// 1: the extractor gave features, 0: it refused the link (skipped),
    /// kNotComputed: the refresh stopped at its budget before the link
    std::vector<unsigned char> features_ok;
    /// One link's prediction: rss_dbm (NaN: not finite), std, p_link, and
    /// the costly parts it was made from (PathLossModel::PredictionParts).
    struct LinkPrediction {
      double rss_dbm = 0.0, std_db = 0.0, p_link = 0.0;
      double unbounded_db = 0.0;
      ResidualScale::NoveltyMemo novelty;  ///< the novelty term's search (ResidualScale::noveltyPart)
    };
    /// The links' predictions (a row per cell, as `features`; those with
    /// features_ok 1) by the model of revision model_revision (0: none
    /// kept, e.g. the refresh stopped at its budget) for these radio powers
    /// and this connectivity threshold: a link whose features are taken
    /// over is not predicted again while all of them hold. Else its parts
    /// are: unbounded_db while the model's meanRevision is mean_revision,
    /// the novelty term while its scale's noveltyRevision is
    /// novelty_revision (0 with model_revision), or brought up to date
    /// from novelty_state (ResidualScale::noveltyPartUpdated).
    std::vector<LinkPrediction> predictions;
    std::uint64_t model_revision = 0, mean_revision = 0, novelty_revision = 0;
    ResidualScale::NoveltyState novelty_state;
    std::vector<double> tx_power_dbm;  ///< per radio
    double threshold_dbm = 0.0;
    std::vector<SignalCell> results;           ///< per cell: the map's value (computed or carried over)
    std::vector<unsigned char> result_valid;   ///< per cell: results[i] is in the map
    std::size_t next_start = 0;                ///< the cell the next refresh starts at (round-robin)
  };
  static constexpr unsigned char kNotComputed = 2;

 private:
  friend struct SignalMapCacheAccess;  // computeSignalMap's (signal_map.cpp)
  Data data;
  std::function<double()> clock_;
};

/// Candidate receiver positions over the explored free space. For each known
/// FREE voxel with centre c whose first non-free voxel below (at most
/// floor_search_m below c) is occupied or maybe-occupied — the floor, top
/// face z_f — the point (c.x, c.y, z_f + antenna_height_m), if that point
/// lies in a free voxel. A floor under unknown space, or none within reach,
/// gives nothing. Each (column, floor) gives one point however tall the free
/// space above it is.
/// The points are binned into a 3D grid of resolution_m (bins aligned to
/// multiples of resolution_m); one point per bin: the mean of its points, or,
/// if that mean is not in a free voxel (a stepped floor), the bin's point
/// nearest to the mean. Multi-level spaces (a drift above another) give
/// several z bins. Sorted by bin index (x, then y, then z), at most max_cells
/// (`*truncated` says whether more were found): with `near` (non-empty),
/// the max_cells nearest to any of its points (ties: the lower bin index),
/// else the first max_cells; those kept stay in the sorted order.
/// Errors: invalid params (the ParamError message), resolution_m below the
/// map resolution.
Expected<std::vector<Eigen::Vector3d>> signalMapCells(const OccupancyMap& map, const SignalMapParams& p,
                                                      bool* truncated = nullptr,
                                                      const std::vector<Eigen::Vector3d>* near = nullptr);

/// For every cell of signalMapCells and every radio: rss = tx_power_dbm -
/// model.predict(features(radio -> cell)); the best radio is kept (with its
/// predictive std), and p_link is the largest link probability. Pairs
/// whose features fail (too close, too long) or whose prediction is not
/// finite are skipped; cells with no radio left are omitted. The threads
/// take the cells one at a time, in rounds of ~5 ms: each thread reads a
/// round under a read view of its own, and at the end of a round every
/// thread releases its view and waits for the others, so a scan integration
/// (which needs the map's lock exclusively; the lock, a
/// WriterPreferringMutex, lets no new view in while it waits) waits about
/// one round, never the whole refresh. Each thread predicts with its own clone() of the model
/// (the bundled models' predict() is const and keeps no state, but
/// PathLossModel does not promise it). The result does not depend on
/// `threads` (on a map that does not change meanwhile).
/// With `graph` (its vertices include the radios, by id; their
/// connectivity solved, e.g. by predictRadioGraph of connectivity_map.h)
/// each cell also gets its connection to a base from the links it has
/// predicted anyway: p_connected, first_radio, hops (connectCell over the
/// radios' vertices), at no further prediction; has_connectivity is set.
/// With `cache` (kept by the caller from one refresh to the next, see
/// SignalMapCache): an incremental refresh, the same result; the cache is
/// updated to this refresh (cleared on an error). With a cache and
/// p.max_refresh_s: the time budget (see there; the refresh's cells then
/// start at the cache's next_start).
/// With `cancel`: polled per map tile while the cells are found, per row of
/// voxels while a link field is built, per cell (per-link path) or per 512
/// cells (link fields) while the links are computed, so a refresh returns
/// within a few ms of it being set (on any thread), with the error
/// kCancelledError and the cache as it was before the call.
/// Errors: invalid params, no radio, a non-finite radio position or power,
/// kCancelledError.
Expected<SignalMap> computeSignalMap(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                     const PathLossModel& model, const std::vector<StaticRadio>& radios,
                                     const SignalMapParams& p, const RadioGraph* graph = nullptr,
                                     SignalMapCache* cache = nullptr, const CancelToken* cancel = nullptr);

/// Writes `x_m,y_m,z_m,rss_dbm,best_radio_id,connected,rss_std_db,p_link`
/// (connected: 0/1; p_link to 4 decimals), with connectivity
/// (has_connectivity) also `p_connected,first_radio_id,hops` (p_connected to
/// 4 decimals; no first radio: an empty id and -1), one row per cell, atomically
/// (temp file + rename). Fails naming the path (it cannot be written, or a
/// radio id holds a comma or a line break).
Expected<void> writeSignalMapCsv(const std::string& path, const SignalMap& m);

}  // namespace propeml
