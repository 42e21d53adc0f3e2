#include "propeml/learning/link_sampler.h"

#include <algorithm>

#include <cmath>
#include <stdexcept>

namespace propeml {

namespace {
const ReplayParams& validated(const ReplayParams& p) {
  p.validate();
  return p;
}
}  // namespace

LinkSampler::LinkSampler(const ReplayParams& params, double noise_floor_dbm)
    : params_(validated(params)),
      noise_floor_dbm_(noise_floor_dbm),
      tracks_(params.tracks),
      keyframes_(kDefaultKeyframeGap_s, params.tracks.max_pose_gap_s) {
  if (!std::isfinite(noise_floor_dbm)) throw paramError("noise_floor_dbm", noise_floor_dbm, "must be finite");
}

LinkSampler::LinkSampler(const ReplayParams& params, const Mission& mission)
    : LinkSampler(params, mission.noise_floor_dbm) {
  for (const Radio& r : mission.radios) setRadio(r);
  tracks_ = RadioTracks(mission, params.tracks);
}

void LinkSampler::setRadio(const Radio& radio) {
  auto it = index_.find(radio.id);
  if (it != index_.end()) {
    radios_[it->second].tx_power_dbm = radio.tx_power_dbm;
    return;
  }
  index_[radio.id] = radios_.size();
  radios_.push_back(radio);
  pairs_.emplace_back(radios_.size());
  tracks_.addRadio(radio.id, radio.isStatic());
}

const Radio* LinkSampler::radio(const std::string& id) const {
  auto it = index_.find(id);
  return it == index_.end() ? nullptr : &radios_[it->second];
}

RadioPosition LinkSampler::positionOf(const std::string& id, double t_s) const {
  return keyframes_.has(id) ? keyframes_.at(id, t_s) : tracks_.at(id, t_s);
}

bool LinkSampler::replace(Sample& s) const {
  bool moved = false;
  for (auto [id, pos] : {std::pair<const std::string*, Eigen::Vector3d*>{&s.tx_id, &s.tx}, {&s.rx_id, &s.rx}}) {
    if (!keyframes_.has(*id)) continue;
    const RadioPosition p = keyframes_.at(*id, s.t_s);
    if (!p.known() || (p.position - *pos).norm() <= kMoved_m) continue;
    *pos = p.position;
    moved = true;
  }
  return moved;
}

LinkSampler::PairState& LinkSampler::pair(std::size_t a, std::size_t b) {
  return a > b ? pairs_[a][b] : pairs_[b][a];
}

LinkSampler::Outcome LinkSampler::onReport(const RssRecord& row, Sample& out) {
  auto ia = index_.find(row.tx_id), ib = index_.find(row.rx_id);
  if (ia == index_.end() || ib == index_.end()) return Outcome::kUnknownRadio;
  if (ia->second == ib->second) return Outcome::kSameRadio;
  PairState& ps = pair(ia->second, ib->second);
  // heard: the link is not lost, used or not. A report older than one
  // already heard (late, from a buffer) does not move the silence back.
  ps.last_report = ps.heard ? std::max(ps.last_report, row.t_s) : row.t_s;
  ps.heard = true;
  const RadioPosition tx = positionOf(row.tx_id, row.t_s);
  const RadioPosition rx = positionOf(row.rx_id, row.t_s);
  if (tx.status == RadioPosition::Status::kOutlier || rx.status == RadioPosition::Status::kOutlier) {
    return Outcome::kOutlier;
  }
  if (!tx.known() || !rx.known()) return Outcome::kUnknownPosition;
  out = Sample();
  out.t_s = row.t_s;
  out.tx_id = row.tx_id;
  out.rx_id = row.rx_id;
  out.tx = tx.position;
  out.rx = rx.position;
  out.rss_dbm = row.rss_dbm;
  out.true_los = row.true_los;
  out.path_loss_db = radios_[ia->second].tx_power_dbm - row.rss_dbm;
  return Outcome::kSample;
}

std::vector<Sample> LinkSampler::tick(double t_s) {
  std::vector<Sample> out;
  if (!params_.augment) return out;
  const std::size_t n = radios_.size();
  std::vector<RadioPosition> pos(n);
  for (std::size_t i = 0; i < n; ++i) pos[i] = positionOf(radios_[i].id, t_s);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i + 1; j < n; ++j) {
      PairState& ps = pair(i, j);
      if (!pos[i].known() || !pos[j].known()) {
        ps.known = false;
        continue;
      }
      if (!ps.known) {
        ps.known = true;
        ps.known_since = t_s;
      }
      const double silent_since = ps.heard ? std::max(ps.last_report, ps.known_since) : ps.known_since;
      // 1e-9: tick times are sums of periods, the silence is a whole number of them
      if (t_s - silent_since + 1e-9 < params_.augment_silence_s) continue;
      Sample s;
      s.t_s = t_s;
      s.tx_id = radios_[i].id;
      s.rx_id = radios_[j].id;
      s.tx = pos[i].position;
      s.rx = pos[j].position;
      s.rss_dbm = noise_floor_dbm_;
      s.path_loss_db = radios_[i].tx_power_dbm - noise_floor_dbm_;
      s.augmented = true;
      out.push_back(s);
    }
  }
  return out;
}

}  // namespace propeml
