#pragma once
/// @file propeml/learning/keyframe_tracks.h
/// Where a robot localised by a pose-graph SLAM is: its keyframes.
///
/// A robot whose positions come from its keyframes (the node's
/// `pose_source: keyframes`) has no pose stream of its own: its radio's
/// position at t is its antenna (antenna_offset in the keyframe frame) at
/// the keyframes around t, at their current poses, which the SLAM back end
/// corrects. So a report's position comes from the trajectory as it is known
/// when the position is asked for (the report's arrival, and again after a
/// correction: LinkSampler, SampleRefresh), not from a lookup at its
/// arrival. Keyframes may come in any order (a burst of minutes-old ones).
///
/// at(t): linear between the antenna positions of the keyframes just before
/// and just after t when they are at most max_keyframe_gap_s apart (a
/// keyframe at t: its own); else the nearest keyframe held if within
/// max_hold_s of t; else unknown.

#include <Eigen/Core>
#include <cstdint>
#include <iterator>
#include <limits>
#include <map>
#include <string>
#include <unordered_set>
#include <utility>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/features/link_features.h"
#include "propeml/io/mission.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/map/scan_store.h"

namespace propeml {

class KeyframeTracks {
 public:
  /// Throws ParamError unless max_keyframe_gap_s > 0 and max_hold_s >= 0 (finite).
  KeyframeTracks(double max_keyframe_gap_s, double max_hold_s);

  /// The positions of radio `radio_id` come from robot `robot`'s keyframes,
  /// its antenna at `antenna_offset_m` in the keyframe frame (once per radio;
  /// again: the offset is replaced).
  void addRadio(const std::string& radio_id, const std::string& robot, const Eigen::Vector3d& antenna_offset_m);
  /// True if radio_id's positions come from keyframes.
  bool has(const std::string& radio_id) const { return radios_.count(radio_id) > 0; }

  /// A keyframe of `robot` (integrated into the map) at its stamp and pose.
  /// Fails, and changes nothing, on a robot no radio follows, a non-finite
  /// stamp or pose, or a key of that robot already added.
  Expected<void> addKeyframe(const std::string& robot, std::uint64_t key, double stamp_s, const KeyframePose& pose);
  /// A keyframe's corrected pose; false (nothing changes) for a key never added.
  bool setPose(const std::string& robot, std::uint64_t key, const KeyframePose& pose);

  /// The newest keyframe stamp of radio_id's robot (-inf: none).
  double newestStamp(const std::string& radio_id) const;
  /// See the file comment; unknown for a radio that is not followed.
  RadioPosition at(const std::string& radio_id, double t_s) const;
  std::size_t numKeyframes(const std::string& robot) const;

 private:
  struct Radio {
    std::string robot;
    Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  };
  struct Robot {
    std::map<std::pair<double, std::uint64_t>, KeyframePose> by_time;  ///< (stamp, key) -> pose
    std::map<std::uint64_t, double> stamp_of;                          ///< key -> stamp
  };
  double max_gap_s_, max_hold_s_;
  std::map<std::string, Radio> radios_;
  std::map<std::string, Robot> robots_;
};

/// What the pose-graph corrections changed under the stored samples since
/// they were last refreshed: the rebuilt map blocks. A sample is
/// re-featurised if a radio of it moved (KeyframeTracks) or if its link's
/// features may read a voxel of a rebuilt block: the features look at most
/// reach_m (floor search, edge search, the Fresnel zone) from the segment,
/// so a link is flagged when a point of its segment is within that reach of
/// a rebuilt block (conservative: every coarse cell of kCell_m that meets a
/// rebuilt block grown by the reach + kCell_m / 4 is marked, and the segment
/// is sampled every kCell_m / 2). The Fresnel term is taken at
/// features.max_link_distance_m (the widest zone a link can have).
class MapChanges {
 public:
  MapChanges(const FeatureParams& features, double resolution_m);
  /// Adds the blocks a correction rebuilt (BlockGrid::blockId).
  void addRebuilt(const OccupancyMap::BlockIds& blocks);
  bool empty() const { return blocks_ == 0; }
  std::size_t numBlocks() const { return blocks_; }
  /// True if the features of the link a - b may read a rebuilt voxel.
  bool linkTouches(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const;
  /// Forgets every block.
  void clear();

  static constexpr double kCell_m = 8.0;

 private:
  static std::uint64_t cell(long long x, long long y, long long z);
  double resolution_m_, reach_m_;
  std::size_t blocks_ = 0;
  std::unordered_set<std::uint64_t> cells_;
};

}  // namespace propeml
