#include "propeml/map/scan_store.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "propeml/common/parallel_for.h"
#include "propeml/common/param_table.h"

namespace propeml {

template <>
const ParamTable<ScanStoreParams>& paramTable<ScanStoreParams>() {
  using P = ScanStoreParams;
  using R = ParamRange;
  static const ParamTable<P> t = {
      {"max_memory_mb", &P::max_memory_mb, R::closed(1.0, 1e6), "MB",
       "Bound of the stored scans (points, block lists); past it the oldest scans are evicted and their keyframes "
       "fixed",
       ""},
      {"point_quantum_m", &P::point_quantum_m, R::closed(0.001, 0.05), "m",
       "Quantum of a keyed scan's stored coordinates (int16 offsets in the keyframe frame; 32767 quanta must "
       "exceed map.max_range_m)",
       ""},
  };
  return t;
}

namespace {
/// Quanta a coordinate may reach; a point farther than this from its
/// keyframe's origin is pulled along its ray to within it.
constexpr double kMaxQuanta = 32767.0;
/// Fraction of kMaxQuanta the reach of a quantised ray keeps (rounding margin).
constexpr double kReach = 0.999;
}  // namespace

void ScanStoreParams::validate() const { checkRanges(*this, "scan_store."); }

void ScanStoreParams::validateFor(const MapParams& map) const {
  validate();
  if (!(kReach * kMaxQuanta * point_quantum_m > map.max_range_m)) {
    std::ostringstream os;
    os << "32767 quanta must exceed map.max_range_m = " << map.max_range_m << " m (a farther point is pulled in)";
    throw paramError("scan_store.point_quantum_m", point_quantum_m, os.str());
  }
}

namespace {

const ScanStoreParams& validated(const ScanStoreParams& p, const MapParams& map) {
  p.validateFor(map);
  return p;
}

std::string keyName(const std::string& robot, std::uint64_t key) {
  return "robot '" + robot + "' key " + std::to_string(key);
}

/// The pose as an isometry, or why it is refused.
Expected<Eigen::Isometry3d> isometryOf(const KeyframePose& p, const std::string& what) {
  const Eigen::Vector4d q = p.orientation.coeffs();
  if (!p.position.allFinite() || !q.allFinite()) {
    return Expected<Eigen::Isometry3d>::failure(what + ": the pose is not finite");
  }
  if (std::abs(q.norm() - 1.0) > 1e-3) {
    std::ostringstream os;
    os << what << ": the orientation is not a unit quaternion (norm " << q.norm() << ")";
    return Expected<Eigen::Isometry3d>::failure(os.str());
  }
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = p.orientation.normalized().toRotationMatrix();
  t.translation() = p.position;
  return t;
}

bool samePose(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) { return a.matrix() == b.matrix(); }

}  // namespace

std::size_t ScanStore::Stored::bytes() const {
  return sizeof(Stored) + quantised.size() * sizeof(std::int16_t) + raw.size() * sizeof(Eigen::Vector3f) +
         blocks.size() * sizeof(std::uint64_t) + robot.size();
}

ScanStore::ScanStore(OccupancyMap& map, const ScanStoreParams& params)
    : map_(&map), params_(validated(params, map.params())) {}

std::vector<Eigen::Vector3f> ScanStore::mapPoints(const Stored& s, const Eigen::Isometry3d& pose) const {
  if (!s.keyed) return s.raw;
  std::vector<Eigen::Vector3f> out;
  out.reserve(s.quantised.size() / 3);
  const double q = params_.point_quantum_m;
  for (std::size_t i = 0; i + 2 < s.quantised.size(); i += 3) {
    const Eigen::Vector3d local(q * s.quantised[i], q * s.quantised[i + 1], q * s.quantised[i + 2]);
    out.push_back((pose * local).cast<float>());
  }
  return out;
}

Expected<ScanStats> ScanStore::integrate(Stored s) {
  const std::vector<Eigen::Vector3f> points = mapPoints(s, s.pose);
  Expected<ScanStats> st = map_->insertScan(s.pose.translation(), points, &s.blocks);
  if (!st.ok()) return st;
  if (s.keyed) seq_of_[{s.robot, s.key}] = first_seq_ + scans_.size();
  bytes_ += s.bytes();
  scans_.push_back(std::move(s));
  enforceBound();
  return st;
}

Expected<ScanStats> ScanStore::addKeyed(const KeyframeScan& scan) {
  const std::string what = keyName(scan.robot, scan.key);
  if (scan.robot.empty()) return Expected<ScanStats>::failure("keyed scan: the robot id is empty");
  const Expected<Eigen::Isometry3d> pose = isometryOf(scan.pose, what);
  if (!pose.ok()) return Expected<ScanStats>::failure(pose.error());
  std::lock_guard<std::mutex> lock(mutex_);
  if (seq_of_.count({scan.robot, scan.key})) {
    return Expected<ScanStats>::failure(what + ": this keyframe's scan is already integrated");
  }
  Stored s;
  s.robot = scan.robot;
  s.key = scan.key;
  s.keyed = true;
  s.pose = pose.value();
  s.quantised.reserve(3 * scan.points.size());
  const double q = params_.point_quantum_m;
  const double reach = kReach * kMaxQuanta * q;
  std::size_t nonfinite = 0;
  for (const Eigen::Vector3f& p : scan.points) {
    Eigen::Vector3d d = p.cast<double>();
    if (!d.allFinite()) {
      ++nonfinite;
      continue;
    }
    const double n = d.norm();
    if (n > reach) d *= reach / n;  // still beyond max range (checked at construction)
    for (int i = 0; i < 3; ++i) s.quantised.push_back(static_cast<std::int16_t>(std::lround(d[i] / q)));
  }
  Expected<ScanStats> st = integrate(std::move(s));
  if (st.ok()) {
    ScanStats out = st.value();
    out.points_in += nonfinite;
    out.dropped_nonfinite += nonfinite;
    return out;
  }
  return st;
}

Expected<ScanStats> ScanStore::addFixed(const Eigen::Vector3d& sensor_origin,
                                        const std::vector<Eigen::Vector3f>& points) {
  std::lock_guard<std::mutex> lock(mutex_);
  Stored s;
  s.pose.translation() = sensor_origin;  // insertScan refuses (and names) an origin it cannot address
  s.raw = points;
  return integrate(std::move(s));
}

void ScanStore::enforceBound() {
  const double bound = params_.max_memory_mb * 1e6;
  while (!scans_.empty() && double(bytes_) > bound) {
    const Stored& s = scans_.front();
    sealed_.insert(s.blocks.begin(), s.blocks.end());
    bytes_ -= s.bytes();
    scans_.pop_front();
    ++first_seq_;
    ++evicted_;
  }
}

std::optional<long long> ScanStore::indexOf(const std::string& robot, std::uint64_t key) const {
  const auto it = seq_of_.find({robot, key});
  if (it == seq_of_.end()) return std::nullopt;
  if (it->second < first_seq_) return -1;
  return static_cast<long long>(it->second - first_seq_);
}

bool ScanStore::touchesSealed(const OccupancyMap::BlockIds& blocks) const {
  if (sealed_.empty()) return false;
  return std::any_of(blocks.begin(), blocks.end(), [&](std::uint64_t b) { return sealed_.count(b) > 0; });
}

Expected<std::vector<ScanStore::Move>> ScanStore::planMoves(const std::string& robot,
                                                            const std::vector<KeyPoseUpdate>& poses,
                                                            CorrectionStats* st) {
  using Out = Expected<std::vector<Move>>;
  // All checked before anything is computed: a bad update changes nothing.
  std::map<long long, Eigen::Isometry3d> wanted;  // stored index -> pose (the last given wins)
  for (const KeyPoseUpdate& u : poses) {
    const std::string what = keyName(robot, u.key);
    const Expected<Eigen::Isometry3d> pose = isometryOf(u.pose, what);
    if (!pose.ok()) return Out::failure("pose-graph update: " + pose.error());
    const std::optional<long long> index = indexOf(robot, u.key);
    if (!index) return Out::failure("pose-graph update: " + what + ": no scan of this keyframe was integrated");
    wanted[*index] = pose.value();
  }
  std::vector<Move> moves;
  for (const auto& [index, pose] : wanted) {
    if (index < 0) {
      ++st->frozen;  // evicted past the memory bound
      continue;
    }
    const Stored& s = scans_[std::size_t(index)];
    if (samePose(s.pose, pose)) {
      ++st->unchanged;
      continue;
    }
    moves.push_back({std::size_t(index), pose, {}});
  }
  // The new footprints (blocksReached: a superset of the blocks the scan
  // touches at its new pose, walked a block at a time), the scans side by
  // side on the map's integration threads.
  std::vector<std::string> errors(moves.size());
  parallelFor(moves.size(), map_->params().integration_threads, [&](std::size_t i) {
    Move& m = moves[i];
    Expected<OccupancyMap::BlockIds> blocks = map_->blocksReached(m.pose.translation(), mapPoints(scans_[m.index], m.pose));
    if (blocks.ok()) {
      m.blocks = std::move(blocks.value());
    } else {
      errors[i] = blocks.error();
    }
  });
  std::vector<Move> kept;
  for (std::size_t i = 0; i < moves.size(); ++i) {
    const Stored& s = scans_[moves[i].index];
    if (!errors[i].empty()) return Out::failure("pose-graph update: " + keyName(robot, s.key) + ": " + errors[i]);
    if (touchesSealed(s.blocks) || touchesSealed(moves[i].blocks)) {
      ++st->frozen;
      continue;
    }
    kept.push_back(std::move(moves[i]));
  }
  return kept;
}

Expected<CorrectionStats> ScanStore::correct(const std::string& robot, const std::vector<KeyPoseUpdate>& poses) {
  return correctAll({{robot, poses}}).front();
}

std::vector<Expected<CorrectionStats>> ScanStore::correctAll(const std::vector<RobotPoses>& updates) {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<CorrectionStats> stats(updates.size());
  std::vector<std::string> errors(updates.size());
  // The blocks the moved scans touched at their old pose or touch at the new
  // one; each update planned against the poses the ones before it gave.
  std::unordered_set<std::uint64_t> affected;
  for (std::size_t u = 0; u < updates.size(); ++u) {
    Expected<std::vector<Move>> planned = planMoves(updates[u].robot, updates[u].poses, &stats[u]);
    if (!planned.ok()) {
      errors[u] = planned.error();
      stats[u] = CorrectionStats();
      continue;
    }
    for (Move& m : planned.value()) {
      Stored& s = scans_[m.index];
      affected.insert(s.blocks.begin(), s.blocks.end());
      affected.insert(m.blocks.begin(), m.blocks.end());
      bytes_ += m.blocks.size() * sizeof(std::uint64_t);
      bytes_ -= s.blocks.size() * sizeof(std::uint64_t);
      s.pose = m.pose;
      s.blocks = std::move(m.blocks);
    }
    stats[u].moved = planned.value().size();
    if (stats[u].moved > 0) ++corrections_;
  }
  CorrectionStats all;
  if (!affected.empty()) {
    all.blocks_rebuilt = affected.size();
    all.rebuilt.assign(affected.begin(), affected.end());
    std::sort(all.rebuilt.begin(), all.rebuilt.end());
    OccupancyMap::Rebuild rebuild = map_->rebuild(all.rebuilt);
    std::vector<const Stored*> touching;
    std::vector<OccupancyMap::ReplayScan> replayed;
    for (const Stored& s : scans_) {
      const bool touches =
          std::any_of(s.blocks.begin(), s.blocks.end(), [&](std::uint64_t b) { return affected.count(b) > 0; });
      if (!touches) continue;
      touching.push_back(&s);
      replayed.push_back({s.pose.translation(), &s.blocks, s.numPoints()});
    }
    // Their origins were integrated (or checked by blocksReached) before: addressable.
    const OccupancyMap::ReplayStats rs =
        rebuild.replay(replayed, [&](std::size_t i) { return mapPoints(*touching[i], touching[i]->pose); });
    all.scans_replayed = rs.integrated;
    all.replay_sides = rs.sides;
    all.scans_straddling = rs.straddling;
    rebuild.commit();
    enforceBound();
  }
  std::vector<Expected<CorrectionStats>> out;
  out.reserve(updates.size());
  for (std::size_t u = 0; u < updates.size(); ++u) {
    if (!errors[u].empty()) {
      out.push_back(Expected<CorrectionStats>::failure(errors[u]));
      continue;
    }
    CorrectionStats st = stats[u];
    if (st.moved > 0) {  // (an update that moved nothing reports no rebuild, as correct() alone)
      st.blocks_rebuilt = all.blocks_rebuilt;
      st.scans_replayed = all.scans_replayed;
      st.replay_sides = all.replay_sides;
      st.scans_straddling = all.scans_straddling;
      st.rebuilt = all.rebuilt;
    }
    out.push_back(std::move(st));
  }
  return out;
}

std::optional<KeyframePose> ScanStore::poseOf(const std::string& robot, std::uint64_t key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const std::optional<long long> index = indexOf(robot, key);
  if (!index || *index < 0) return std::nullopt;
  const Stored& s = scans_[std::size_t(*index)];
  KeyframePose p;
  p.position = s.pose.translation();
  p.orientation = Eigen::Quaterniond(s.pose.linear());
  return p;
}

ScanStoreStats ScanStore::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  ScanStoreStats st;
  for (const Stored& s : scans_) ++(s.keyed ? st.keyed_scans : st.fixed_scans);
  st.evicted_scans = evicted_;
  st.sealed_blocks = sealed_.size();
  st.bytes = bytes_;
  st.corrections = corrections_;
  return st;
}

}  // namespace propeml
