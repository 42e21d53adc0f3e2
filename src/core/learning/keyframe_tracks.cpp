#include "propeml/learning/keyframe_tracks.h"

#include <algorithm>
#include <cmath>

#include "propeml/common/param_table.h"
#include "propeml/map/block_grid.h"
#include "propeml/map/voxel_class.h"

namespace propeml {

namespace {
Eigen::Vector3d antenna(const KeyframePose& p, const Eigen::Vector3d& offset) {
  return p.position + p.orientation.normalized() * offset;
}
bool finitePose(const KeyframePose& p) {
  return p.position.allFinite() && p.orientation.coeffs().allFinite() && p.orientation.norm() > 0.5;
}
}  // namespace

KeyframeTracks::KeyframeTracks(double max_keyframe_gap_s, double max_hold_s)
    : max_gap_s_(max_keyframe_gap_s), max_hold_s_(max_hold_s) {
  if (!(max_keyframe_gap_s > 0.0) || !std::isfinite(max_keyframe_gap_s)) {
    throw paramError("sampling.max_keyframe_gap_s", max_keyframe_gap_s, "must be > 0 and finite");
  }
  if (!(max_hold_s >= 0.0) || !std::isfinite(max_hold_s)) {
    throw paramError("sampling.max_pose_gap_s", max_hold_s, "must be >= 0 and finite");
  }
}

void KeyframeTracks::addRadio(const std::string& radio_id, const std::string& robot,
                              const Eigen::Vector3d& antenna_offset_m) {
  radios_[radio_id] = Radio{robot, antenna_offset_m};
  robots_[robot];  // its keyframes are kept from now on
}

Expected<void> KeyframeTracks::addKeyframe(const std::string& robot, std::uint64_t key, double stamp_s,
                                           const KeyframePose& pose) {
  auto it = robots_.find(robot);
  if (it == robots_.end()) return Expected<void>::failure("robot '" + robot + "': no radio follows its keyframes");
  if (!std::isfinite(stamp_s)) return Expected<void>::failure("keyframe stamp not finite");
  if (!finitePose(pose)) return Expected<void>::failure("keyframe pose not finite");
  Robot& r = it->second;
  if (!r.stamp_of.emplace(key, stamp_s).second) {
    return Expected<void>::failure("keyframe " + std::to_string(key) + " of robot '" + robot + "' already added");
  }
  r.by_time.emplace(std::make_pair(stamp_s, key), pose);
  return Expected<void>::success();
}

bool KeyframeTracks::setPose(const std::string& robot, std::uint64_t key, const KeyframePose& pose) {
  auto it = robots_.find(robot);
  if (it == robots_.end() || !finitePose(pose)) return false;
  const auto s = it->second.stamp_of.find(key);
  if (s == it->second.stamp_of.end()) return false;
  it->second.by_time[{s->second, key}] = pose;
  return true;
}

double KeyframeTracks::newestStamp(const std::string& radio_id) const {
  const auto r = radios_.find(radio_id);
  if (r == radios_.end()) return -std::numeric_limits<double>::infinity();
  const Robot& robot = robots_.at(r->second.robot);
  return robot.by_time.empty() ? -std::numeric_limits<double>::infinity() : robot.by_time.rbegin()->first.first;
}

std::size_t KeyframeTracks::numKeyframes(const std::string& robot) const {
  const auto it = robots_.find(robot);
  return it == robots_.end() ? 0 : it->second.stamp_of.size();
}

RadioPosition KeyframeTracks::at(const std::string& radio_id, double t_s) const {
  RadioPosition out;
  const auto r = radios_.find(radio_id);
  if (r == radios_.end() || !std::isfinite(t_s)) return out;
  const auto& kf = robots_.at(r->second.robot).by_time;
  if (kf.empty()) return out;
  const Eigen::Vector3d& off = r->second.offset;
  // the first keyframe stamped after t
  const auto next = kf.upper_bound({t_s, std::numeric_limits<std::uint64_t>::max()});
  const bool has_prev = next != kf.begin(), has_next = next != kf.end();
  if (has_prev) {
    const auto prev = std::prev(next);
    if (prev->first.first == t_s) {  // a keyframe at t (the last of several at one stamp)
      out.position = antenna(prev->second, off);
      out.status = RadioPosition::Status::kKnown;
      return out;
    }
    if (has_next && next->first.first - prev->first.first <= max_gap_s_) {
      const double span = next->first.first - prev->first.first;
      const double w = (t_s - prev->first.first) / span;
      out.position = (1.0 - w) * antenna(prev->second, off) + w * antenna(next->second, off);
      out.status = RadioPosition::Status::kKnown;
      return out;
    }
  }
  const double gap_prev = has_prev ? t_s - std::prev(next)->first.first : std::numeric_limits<double>::infinity();
  const double gap_next = has_next ? next->first.first - t_s : std::numeric_limits<double>::infinity();
  if (std::min(gap_prev, gap_next) > max_hold_s_) return out;
  out.position = antenna(gap_prev <= gap_next ? std::prev(next)->second : next->second, off);
  out.status = RadioPosition::Status::kKnown;
  return out;
}

MapChanges::MapChanges(const FeatureParams& f, double resolution_m) : resolution_m_(resolution_m) {
  // what the features read beside the segment: the floor below each antenna,
  // the free edge of an obstruction, the Fresnel zone of the longest link
  const double fresnel = f.fresnel_search_factor * 0.5 * std::sqrt(f.wavelength_m() * f.max_link_distance_m);
  reach_m_ = std::max({f.floor_search_m, f.max_edge_search_m, f.end_clearance_m}) + fresnel + 2.0 * resolution_m;
}

std::uint64_t MapChanges::cell(long long x, long long y, long long z) {
  const auto u = [](long long v) { return std::uint64_t(v + (1LL << 20)) & 0x1FFFFF; };
  return u(x) | (u(y) << 21) | (u(z) << 42);
}

void MapChanges::addRebuilt(const OccupancyMap::BlockIds& blocks) {
  constexpr int kB = BlockGrid<float>::kBlockBits;
  const double side = double(1 << kB) * resolution_m_;
  const double grow = reach_m_ + kCell_m / 4.0;
  for (const std::uint64_t id : blocks) {
    long long lo[3], hi[3];
    for (int i = 0; i < 3; ++i) {
      const long long key = (long long)((id >> (16 * i)) & 0xFFFF) << kB;
      const double min = double(key - kKeyCentre) * resolution_m_;
      lo[i] = (long long)std::floor((min - grow) / kCell_m);
      hi[i] = (long long)std::floor((min + side + grow) / kCell_m);
    }
    for (long long x = lo[0]; x <= hi[0]; ++x) {
      for (long long y = lo[1]; y <= hi[1]; ++y) {
        for (long long z = lo[2]; z <= hi[2]; ++z) cells_.insert(cell(x, y, z));
      }
    }
  }
  blocks_ += blocks.size();
}

bool MapChanges::linkTouches(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const {
  if (cells_.empty()) return false;
  const double len = (b - a).norm();
  const int steps = std::max(1, int(std::ceil(len / (kCell_m / 2.0))));
  for (int i = 0; i <= steps; ++i) {
    const Eigen::Vector3d p = a + (b - a) * (double(i) / double(steps));
    const auto c = [](double v) { return (long long)std::floor(v / kCell_m); };
    if (cells_.count(cell(c(p.x()), c(p.y()), c(p.z())))) return true;
  }
  return false;
}

void MapChanges::clear() {
  cells_.clear();
  blocks_ = 0;
}

}  // namespace propeml
