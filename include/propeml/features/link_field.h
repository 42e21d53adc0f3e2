#pragma once
/// @file link_field.h
/// Link features of every (radio, cell) pair of a set of receiver cells
/// (the signal map's, SignalMapParams::link_field), with the costly part of
/// the per-link extractor, the Fresnel-zone search around every sample of
/// the line of sight (4 short traversals per sample), replaced by a field
/// computed once for all radios and links: for every voxel of the box of the
/// cells and radios, the distance from its centre to the first obstacle (or,
/// from inside an obstacle, to the first air) along 10 ways (x, y and the
/// two horizontal diagonals both ways, +-z), by a recurrence along each row
/// of voxels. Each link then costs one traversal from the radio to the cell.
///
/// What is exact and what approximates LinkFeatureExtractor::compute of
/// the same link (docs/propem.md "Link fields" gives the measured error):
/// - exact (the same numbers): the distance, every line-of-sight count and
///   length and both visibility flags (the traversal is the extractor's
///   tally), the two-ray term (the antennas' floor heights from the
///   extractor's search), and the samples' positions (the extractor's);
///   links whose cell lies within LinkFieldParams::exact_radius_voxels of
///   the radio's voxel get all of the extractor's features;
/// - samples inside a surface voxel's obstacle (a LiDAR shell: its free
///   edge often lies between the stored ways), and samples of a surface
///   voxel whose plane lies between the voxel's centre and the sample, use
///   the extractor's own search (pruned as its sweep is, by the worst sample
///   so far);
/// - a sample's clearance (or, in a solid voxel, depth): the field's distances from the voxel's
///   centre, less the sample's offset from the centre along each way; along
///   the link's horizontal perpendicular, from the two stored ways 45
///   degrees around it (1 / distance interpolated as a cos + b sin of the
///   angle: exact for one planar wall); along +-z for the extractor's
///   vertical perpendicular (exact for a level link). Obstacles seen only
///   from directions between the stored ways, or a tilted link's tilted
///   perpendicular, are where it differs.
/// Why not one sweep per radio: a 3D Xdraw over the grid (tried: line-of-
/// sight lengths and the worst Fresnel sample propagated layer by layer,
/// the state at the back-projection blended from four voxels) smears the
/// counts by a voxel or more near every shadow edge and floor, and the
/// default model (nn_all) moves ~1 dB per voxel of n_occupied or n_free:
/// 47 % of the mine's links within 1 dB. The counts have to be the exact
/// DDA's.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

#include "propeml/common/cancel.h"
#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"
#include "propeml/map/occupancy_map.h"

namespace propeml {

struct LinkFieldParams {
  /// Bound on the box the field reads [voxels] (the box of the cells and the
  /// radios; ~25 bytes each: 20M is 500 MB): a bigger one is refused
  /// (LinkField::build fails), >= 1.
  std::size_t max_voxels = 20000000;
  /// Cells within this many voxels (Chebyshev distance of the keys) of a
  /// radio's voxel get that radio's exact per-link features, [0, 64].
  int exact_radius_voxels = 4;
};

/// The map over the box of a set of cells and radios, read once (voxel
/// classes, surface planes, the Fresnel search distances of every voxel,
/// the antennas' floor heights), and the links of one radio at a time.
/// Memory: ~25 bytes per voxel of the box. Thread safety: compute() is
/// const and keeps its scratch on the stack, so several threads may each
/// compute a radio at once.
class LinkField {
 public:
  /// Reads the map (under read views: the map may be updated meanwhile; a
  /// scan integrated during the build may be partly seen). Errors: a
  /// non-finite or non-addressable cell or radio, a box of more than
  /// params.max_voxels voxels, bad params, kCancelledError once `cancel`
  /// is set (polled per row of voxels: a few ms on a 20M-voxel box).
  static Expected<LinkField> build(const OccupancyMap& map, const LinkFeatureExtractor& extractor,
                                   const std::vector<Eigen::Vector3d>& cells,
                                   const std::vector<Eigen::Vector3d>& radios,
                                   const LinkFieldParams& params = LinkFieldParams(),
                                   const CancelToken* cancel = nullptr);

  std::size_t numCells() const { return cells_.size(); }
  const std::vector<Eigen::Vector3d>& cells() const { return cells_; }
  std::size_t numRadios() const { return radios_.size(); }
  /// Voxels of the box.
  std::size_t voxels() const { return cls_.size(); }

  /// The features of radios[radio] -> every cell (out[i] for cells[i]):
  /// ok[i] = 0 where the extractor would refuse the link (shorter than
  /// min_link_distance_m, longer than max_link_distance_m). Traverses the
  /// map under a fresh read view per 512 cells (a scan integration waits
  /// for one chunk at most). Throws std::out_of_range for a bad radio index.
  /// Returns false, with `out` incomplete, once `cancel` is set (polled per
  /// chunk); true when every cell is done.
  bool compute(const OccupancyMap& map, std::size_t radio, std::vector<LinkFeatureSet>& out,
               std::vector<unsigned char>& ok, const CancelToken* cancel = nullptr) const;

 private:
  /// One of the five Fresnel search axes of a voxel: x, y, x+y, x-y, z.
  static constexpr int kAxes = 5;
  struct Search {
    /// along axis a: d[2a] the + way, d[2a + 1] the - way, units of unit_m_
    std::uint16_t d[2 * kAxes];
  };
  static constexpr std::uint8_t kClassMask = 3, kInside = 4, kPlane = 8;
  struct Builder;   ///< build()'s reading of the map (link_field.cpp)
  struct LinkWalk;  ///< compute()'s traversal of one link (link_field.cpp)

  LinkField(const LinkFeatureExtractor& extractor) : extractor_(extractor) {}
  std::size_t index(int x, int y, int z) const {
    return std::size_t(x) + std::size_t(nx_) * (std::size_t(y) + std::size_t(ny_) * std::size_t(z));
  }

  LinkFeatureExtractor extractor_;
  LinkFieldParams params_;
  double resolution_ = 0.0;
  int lo_[3] = {0, 0, 0};  ///< key of the box's first voxel
  int nx_ = 0, ny_ = 0, nz_ = 0;
  double unit_m_ = 1.0;                  ///< Search::d unit [m]
  std::vector<std::uint8_t> cls_;        ///< class | kInside | kPlane, per voxel
  std::vector<std::int32_t> plane_of_;   ///< index into planes_, -1: none
  std::vector<SurfacePlane> planes_;
  std::vector<Search> search_;
  std::vector<Eigen::Vector3d> cells_, radios_;
  std::vector<std::optional<double>> cell_floor_, radio_floor_;  ///< heights above the floor found
};

}  // namespace propeml
