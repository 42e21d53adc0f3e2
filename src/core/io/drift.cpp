#include "propeml/io/drift.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>

#include "propeml/common/expected.h"

namespace propeml {

void DriftParams::validate() const {
  const auto in = [](const char* key, double v, double lo, double hi, bool open_lo) {
    const bool ok = std::isfinite(v) && (open_lo ? v > lo : v >= lo) && v <= hi;
    if (!ok) {
      throw paramError(std::string("drift.") + key, v,
                       std::string("must be in ") + (open_lo ? "(" : "[") + std::to_string(lo) + ", " +
                           std::to_string(hi) + "]");
    }
  };
  in("scale_error", scale_error, 0.0, 0.2, false);
  in("yaw_walk_deg_per_sqrt_m", yaw_walk_deg_per_sqrt_m, 0.0, 10.0, false);
  in("loop_radius_m", loop_radius_m, 0.0, 100.0, true);
  in("loop_min_age_s", loop_min_age_s, 0.0, 1e5, true);
}

OdometryDrift::OdometryDrift(const DriftParams& params, std::uint64_t robot_seed)
    : params_(params), rng_(params.seed * 0x9E3779B97F4A7C15ULL ^ (robot_seed + 0x632BE59BD9B4E019ULL)) {
  params_.validate();
  scale_ = (rng_() & 1) ? params_.scale_error : -params_.scale_error;
}

Eigen::Isometry3d OdometryDrift::next(const Eigen::Isometry3d& truth) {
  if (first_) {
    first_ = false;
    last_true_ = last_drift_ = truth;
    return truth;
  }
  const Eigen::Vector3d d = truth.translation() - last_true_.translation();
  const double sigma = params_.yaw_walk_deg_per_sqrt_m * M_PI / 180.0 * std::sqrt(d.norm());
  if (sigma > 0.0) psi_ += std::normal_distribution<double>(0.0, sigma)(rng_);
  const Eigen::Matrix3d rz = Eigen::AngleAxisd(psi_, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  Eigen::Isometry3d drift = Eigen::Isometry3d::Identity();
  drift.translation() = last_drift_.translation() + (1.0 + scale_) * (rz * d);
  drift.linear() = rz * truth.linear();
  last_true_ = truth;
  last_drift_ = drift;
  return drift;
}

void OdometryDrift::reset() {
  psi_ = 0.0;
  last_drift_ = last_true_;
}

std::vector<std::size_t> loopClosures(const std::vector<double>& t_s, const std::vector<Eigen::Vector3d>& positions,
                                      const DriftParams& params) {
  params.validate();
  std::vector<std::size_t> out;
  double last_closure = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < t_s.size() && i < positions.size(); ++i) {
    if (t_s[i] - last_closure < params.loop_min_age_s) continue;
    bool closes = false;
    for (std::size_t j = 0; j < i && !closes; ++j) {
      closes = t_s[i] - t_s[j] >= params.loop_min_age_s && (positions[i] - positions[j]).norm() <= params.loop_radius_m;
    }
    if (!closes) continue;
    out.push_back(i);
    last_closure = t_s[i];
  }
  if (params.final_correction && !t_s.empty() && (out.empty() || out.back() != t_s.size() - 1)) {
    out.push_back(t_s.size() - 1);
  }
  return out;
}

double deliveryTime(const std::vector<OutOfRange>& windows, const std::string& robot, double t_s) {
  double at = t_s;
  for (const OutOfRange& w : windows) {
    if (w.robot == robot && t_s >= w.start_s && t_s < w.end_s) at = std::max(at, w.end_s);
  }
  return at;
}

DriftPlan planDrift(const std::vector<TrueKeyframe>& keyframes, const std::vector<PlannedReport>& reports,
                    const DriftParams& params, const std::vector<OutOfRange>& out_of_range) {
  params.validate();
  DriftPlan plan;
  plan.drifted.resize(keyframes.size());
  // each robot's keyframes, in input (time) order
  std::map<std::string, std::vector<std::size_t>> by_robot;
  for (std::size_t i = 0; i < keyframes.size(); ++i) by_robot[keyframes[i].robot].push_back(i);
  std::uint64_t robot_seed = 0;
  for (const auto& [robot, idx] : by_robot) {
    std::vector<double> t;
    std::vector<Eigen::Vector3d> p;
    for (const std::size_t i : idx) {
      t.push_back(keyframes[i].t_s);
      p.push_back(keyframes[i].pose.translation());
    }
    const std::vector<std::size_t> closures = loopClosures(t, p, params);
    OdometryDrift drift(params, robot_seed++);
    std::size_t c = 0;
    for (std::size_t k = 0; k < idx.size(); ++k) {
      plan.drifted[idx[k]] = drift.next(keyframes[idx[k]].pose);
      if (c < closures.size() && closures[c] == k) {
        DriftEvent e;
        e.kind = DriftEvent::Kind::kCorrection;
        e.stamp_s = t[k];
        e.deliver_s = deliveryTime(out_of_range, robot, t[k]);
        e.robot = robot;
        e.keyframes.assign(idx.begin(), idx.begin() + long(k) + 1);
        plan.events.push_back(std::move(e));
        ++plan.corrections;
        drift.reset();
        ++c;
      }
    }
  }
  for (std::size_t i = 0; i < keyframes.size(); ++i) {
    DriftEvent e;
    e.kind = DriftEvent::Kind::kKeyframe;
    e.stamp_s = keyframes[i].t_s;
    e.deliver_s = deliveryTime(out_of_range, keyframes[i].robot, e.stamp_s);
    e.index = i;
    e.robot = keyframes[i].robot;
    plan.late_keyframes += e.deliver_s > e.stamp_s;
    plan.events.push_back(std::move(e));
  }
  for (std::size_t i = 0; i < reports.size(); ++i) {
    DriftEvent e;
    e.kind = DriftEvent::Kind::kReport;
    e.stamp_s = e.deliver_s = reports[i].t_s;
    for (const std::string& r : reports[i].robots) {
      e.deliver_s = std::max(e.deliver_s, deliveryTime(out_of_range, r, reports[i].t_s));
    }
    e.index = i;
    plan.late_reports += e.deliver_s > e.stamp_s;
    plan.events.push_back(std::move(e));
  }
  // delivery order; at one time keyframes, reports, corrections; then stamp order, then input order
  std::stable_sort(plan.events.begin(), plan.events.end(), [](const DriftEvent& a, const DriftEvent& b) {
    if (a.deliver_s != b.deliver_s) return a.deliver_s < b.deliver_s;
    if (a.kind != b.kind) return int(a.kind) < int(b.kind);
    return a.stamp_s < b.stamp_s;
  });
  return plan;
}

}  // namespace propeml
