#pragma once
/// @file propeml/features/link_features.h
/// PropEM link features: everything the models know about one tx -> rx link,
/// computed from the occupancy map. See docs/propem.md for the definitions.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/map/occupancy_map.h"

namespace propeml {

/// Parameters of the feature extraction.
struct FeatureParams {
  /// Carrier frequency [Hz], (1 MHz, 1 THz). 2.4 GHz: the 2.4 GHz mesh radios of SubT.
  double carrier_frequency_hz = 2.4e9;
  /// Links shorter than this [m] are refused (tx == rx is degenerate:
  /// log-distance and Fresnel terms are undefined). (0, 10].
  double min_link_distance_m = 0.05;
  /// Links longer than this [m] are refused (bounds the work of one query). (>= 1).
  double max_link_distance_m = 2000.0;
  /// Two-ray: lowest reflection term [dB] (destructive nulls are clamped here). < 0.
  double reflection_floor_db = -40.0;
  /// Two-ray: the floor is searched straight down from each antenna, at most
  /// this far [m]. > 0.
  double floor_search_m = 10.0;
  /// Two-ray: antenna height [m] used when no occupied voxel lies below an
  /// antenna within floor_search_m (unknown floor). > 0.
  double default_antenna_height_m = 0.5;
  /// Two-ray: heights are at least this [m] (antenna inside an occupied voxel). > 0.
  double min_antenna_height_m = 0.05;
  /// Diffraction sweep: step along the line of sight, in voxels. (0, 10].
  double sweep_step_voxels = 1.0;
  /// Diffraction sweep: search radius for obstacles beside a clear line of
  /// sight, as a multiple of the local first-Fresnel-zone radius. (0, 10].
  /// 1 sweeps exactly the first Fresnel zone: max_v >= -sqrt(2) then.
  double fresnel_search_factor = 1.0;
  /// Diffraction sweep: where the line of sight runs through occupied
  /// voxels, the nearest free edge is searched at most this far [m]; a
  /// deeper obstruction counts as this height. > 0.
  double max_edge_search_m = 10.0;
  /// Line of sight: unknown voxels within this distance [m] of either antenna
  /// count as free (an antenna is in air; a robot's antenna voxel is often in
  /// its own LiDAR's blind cone). [0, 5]; 0: off.
  double end_clearance_m = 0.5;

  /// Throws ParamError naming the key (`features.<field>`) and the value.
  void validate() const;
  double wavelength_m() const;
};

/// Every feature of one link. Lengths in metres, losses in dB.
struct LinkFeatureSet {
  double distance_m = 0.0;      ///< |rx - tx|
  double log10_distance = 0.0;  ///< log10(distance_m / 1 m)

  // Line of sight (3D DDA through the voxels, both end voxels included).
  int n_free = 0;
  int n_occupied = 0;
  int n_maybe = 0;
  int n_unknown = 0;
  double free_length_m = 0.0;  ///< length of the segment inside free voxels
  double occupied_length_m = 0.0;
  double maybe_length_m = 0.0;
  double unknown_length_m = 0.0;
  double not_free_length_m = 0.0;     ///< occupied + maybe + unknown length
  bool strictly_visible = false;      ///< every voxel on the line of sight is free
  bool strictly_not_visible = false;  ///< at least one voxel on it is occupied

  // Two-ray ground reflection.
  double tx_height_m = 0.0;  ///< antenna height above the floor found below it
  double rx_height_m = 0.0;
  bool tx_floor_found = false;  ///< false: default_antenna_height_m was used
  bool rx_floor_found = false;
  double reflection_loss_db = 0.0;  ///< two-ray term, [reflection_floor_db, +6.02]; + = gain

  // Knife-edge diffraction over the first Fresnel zone.
  double max_v = 0.0;                ///< worst Fresnel-Kirchhoff v of the sweep
  double max_v_distance_m = 0.0;     ///< where (distance from tx) max_v was found
  double diffraction_loss_db = 0.0;  ///< J(max_v) of ITU-R P.526, >= 0
  double fresnel_radius_m = 0.0;     ///< first Fresnel radius at mid-link

  /// Not a feature (not in linkFeatureNames()): how far from the segment
  /// the sweep's searches from samples inside an obstacle read the map [m]
  /// (the farthest voxel whose class they used; 0: none inside). With the
  /// segment, the antennas' floor columns and the Fresnel zone, every voxel
  /// compute() read lies within this (+ a voxel's diagonal): the
  /// incremental signal-map refresh takes the features over while no voxel
  /// there changed. computeReference() sets max_edge_search_m (it reads
  /// that far).
  double read_reach_m = 0.0;

  int n_not_free() const { return n_occupied + n_maybe + n_unknown; }
  int n_voxels() const { return n_free + n_occupied + n_maybe + n_unknown; }
};

/// Column names and values of LinkFeatureSet, in one fixed order (CSV, tables).
std::vector<std::string> linkFeatureNames();
std::vector<double> linkFeatureValues(const LinkFeatureSet& f);

/// One link of a batch: tx -> rx, map frame [m].
struct LinkQuery {
  Eigen::Vector3d tx = Eigen::Vector3d::Zero();
  Eigen::Vector3d rx = Eigen::Vector3d::Zero();
};

/// Parameters of LinkFeatureExtractor::computeBatch.
struct LinkBatchParams {
  /// Threads computing the batch (the calling thread is one of them), [1, 64].
  /// No more threads than links / 16 are started.
  int threads = 1;

  /// Throws ParamError naming the key (`link_batch.threads`) and the value.
  void validate() const;
};

/// Computes link features against an occupancy map.
///
/// Speed (the sweep): compute() searches the Fresnel zone of a sample only
/// as far as could still change the result: a sample whose obstacle, if
/// any, lies beyond the clearance that would beat the worst v found so far
/// is not searched further, samples inside an obstacle (v >= 0) are taken
/// first, and clear samples are skipped once one inside has v > 0. Every
/// search is a prefix of the same traversal as computeReference()'s, so the
/// features are the same numbers (tested). A BatchCache adds the antennas'
/// floor heights, kept per position for the life of one read view (links
/// from one radio search its floor once).
class LinkFeatureExtractor {
 public:
  /// Per-thread scratch of a batch of links read under ONE read view: the
  /// floor height below each antenna position seen (keyed by its exact
  /// coordinates). Valid only for the view it was used with: clear() it (or
  /// drop it) when that view is released, since the map may change after.
  class BatchCache {
   public:
    void clear() { floors_.clear(); }
    std::size_t size() const { return floors_.size(); }

   private:
    friend class LinkFeatureExtractor;
    struct PointKey {
      std::uint64_t x, y, z;
      bool operator==(const PointKey& o) const { return x == o.x && y == o.y && z == o.z; }
    };
    struct PointHash {
      std::size_t operator()(const PointKey& k) const {
        return std::size_t((k.x * 0x9E3779B97F4A7C15ull) ^ (k.y * 0xC2B2AE3D27D4EB4Full) ^
                           (k.z * 0x165667B19E3779F9ull));
      }
    };
    std::unordered_map<PointKey, std::optional<double>, PointHash> floors_;
    std::vector<unsigned char> inside_;  ///< sweep scratch: sample i inside an obstacle
  };

  /// Throws ParamError if `params` is invalid.
  explicit LinkFeatureExtractor(const FeatureParams& params = FeatureParams());

  const FeatureParams& params() const { return params_; }

  /// Features of the link tx -> rx (map frame, metres), read under one
  /// consistent view of the map. Errors (never NaN): a non-finite or
  /// non-addressable end, a link shorter than min_link_distance_m (tx == rx)
  /// or longer than max_link_distance_m. Ends in unmapped space are fine:
  /// their voxels are unknown.
  Expected<LinkFeatureSet> compute(const OccupancyMap& map, const Eigen::Vector3d& tx,
                                 const Eigen::Vector3d& rx) const;

  /// The same, on a view the caller already holds (batches of links).
  Expected<LinkFeatureSet> compute(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx) const;
  /// The same with a batch cache (that was only ever used with `view`).
  Expected<LinkFeatureSet> compute(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                                   BatchCache& cache) const;

  /// The line-of-sight features of tx -> rx (the class counts and lengths,
  /// strictly_visible, strictly_not_visible) into f, as compute() sets them;
  /// the ends must be addressable (else every count is 0).
  void lineOfSight(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                   LinkFeatureSet& f) const;
  /// The same features from the tally of a traversal (MapReadView::tally's).
  static void setLineOfSight(const ClassTally& t, LinkFeatureSet& f);

  /// Height of an antenna at p above the floor, as the two-ray term finds it
  /// (the first obstacle straight below p within floor_search_m, at least
  /// min_antenna_height_m); none if no floor is found.
  std::optional<double> floorHeight(MapReadView& view, const Eigen::Vector3d& p) const {
    return heightAboveFloor(view, p);
  }

  /// Features of every link of `links` (result i for links[i]: compute() of
  /// it, errors included), all read under ONE read view taken here, on
  /// `params.threads` threads (each with a share() of the view and its own
  /// BatchCache). The view's shared lock is held for the whole batch, so a
  /// scan integration waits for it: keep batches short (tens of ms) when
  /// scans are coming in. Throws ParamError if `params` is invalid;
  /// rethrows what a thread threw (std::bad_alloc).
  std::vector<Expected<LinkFeatureSet>> computeBatch(const OccupancyMap& map, const std::vector<LinkQuery>& links,
                                                     const LinkBatchParams& params = LinkBatchParams()) const;
  /// The same on the calling thread, on a view the caller holds.
  std::vector<Expected<LinkFeatureSet>> computeBatch(MapReadView& view, const std::vector<LinkQuery>& links) const;

  /// The straightforward extraction: every sample of the sweep searched over
  /// its whole Fresnel radius (or max_edge_search_m), in order, no cache.
  /// The definition the fast paths are tested against and the benchmarks'
  /// baseline; the same errors as compute().
  Expected<LinkFeatureSet> computeReference(MapReadView& view, const Eigen::Vector3d& tx,
                                            const Eigen::Vector3d& rx) const;

 private:
  Expected<LinkFeatureSet> computeImpl(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                                       BatchCache* cache, bool reference) const;
  void reflection(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                  LinkFeatureSet& f, BatchCache* cache) const;
  void diffraction(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                   LinkFeatureSet& f) const;
  /// The pruned sweep (same result as diffraction()).
  void diffractionPruned(MapReadView& view, const Eigen::Vector3d& tx, const Eigen::Vector3d& rx,
                         LinkFeatureSet& f, std::vector<unsigned char>& inside) const;
  /// heightAboveFloor through the cache.
  std::optional<double> cachedHeight(MapReadView& view, const Eigen::Vector3d& p, BatchCache* cache) const;
  /// Height above the first occupied voxel below p (at least
  /// min_antenna_height_m); none if no floor within floor_search_m.
  std::optional<double> heightAboveFloor(MapReadView& view, const Eigen::Vector3d& p) const;

  FeatureParams params_;
  double wavelength_m_;
};

}  // namespace propeml
