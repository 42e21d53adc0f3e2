// The SLAM view of a mission (io/drift.h): the drift model, loop closures,
// late delivery and the order of what the base receives.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "propeml/common/expected.h"
#include "propeml/io/drift.h"

namespace propeml {
namespace {

Eigen::Isometry3d at(double x, double y) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, 1.0);
  return T;
}

TEST(OdometryDrift, ScaleErrorAloneIsThatFractionOfTheDistance) {
  DriftParams p;
  p.scale_error = 0.02;
  p.yaw_walk_deg_per_sqrt_m = 0.0;
  OdometryDrift d(p, 0);
  EXPECT_TRUE(d.next(at(0, 0)).isApprox(at(0, 0)));  // the first keyframe: its true pose
  Eigen::Isometry3d last;
  for (int i = 1; i <= 50; ++i) last = d.next(at(2.0 * i, 0));
  // 100 m straight: off by 2 m along the route (either sign), none across
  EXPECT_NEAR(std::abs(last.translation().x() - 100.0), 2.0, 1e-9);
  EXPECT_NEAR(last.translation().y(), 0.0, 1e-9);
  // a correction: the next keyframe drifts from the true pose again
  d.reset();
  const Eigen::Isometry3d after = d.next(at(102.0, 0));
  EXPECT_NEAR(std::abs(after.translation().x() - 102.0), 0.04, 1e-9);
}

TEST(OdometryDrift, YawWalkIsSeededAndGrowsWithTheDistance) {
  DriftParams p;
  p.scale_error = 0.0;
  p.yaw_walk_deg_per_sqrt_m = 0.5;
  auto run = [&](std::uint64_t seed, std::uint64_t robot) {
    p.seed = seed;
    OdometryDrift d(p, robot);
    std::vector<double> err;
    for (int i = 0; i <= 100; ++i) err.push_back((d.next(at(1.0 * i, 0)).translation() - at(i, 0).translation()).norm());
    return err;
  };
  const auto a = run(1, 0), b = run(1, 0), c = run(2, 0), r = run(1, 1);
  EXPECT_EQ(a, b);  // the same seed: the same drift
  EXPECT_NE(a, c);
  EXPECT_NE(a, r);  // robots drift apart
  EXPECT_EQ(a[0], 0.0);
  // the heading error after 100 m is ~N(0, 5 deg): the lateral error is metres, not centimetres or kilometres
  double mean_end = 0.0;
  for (std::uint64_t s = 1; s <= 20; ++s) mean_end += run(s, 0).back() / 20.0;
  EXPECT_GT(mean_end, 0.5);
  EXPECT_LT(mean_end, 15.0);
}

TEST(PlanDrift, LoopClosuresLateBurstsAndDeliveryOrder) {
  // out along x and back: 2 s and 2 m a keyframe
  std::vector<TrueKeyframe> k;
  for (int i = 0; i <= 40; ++i) k.push_back({"r1", 2.0 * i, at(2.0 * i, 0)});
  for (int i = 39; i >= 0; --i) k.push_back({"r1", 2.0 * (80 - i), at(2.0 * i, 0)});
  std::vector<PlannedReport> reports;
  for (double t = 1.0; t < 160.0; t += 1.0) reports.push_back({t, {"r1"}});
  DriftParams p;
  const std::vector<OutOfRange> out = {{"r1", 30.0, 50.0}};
  const DriftPlan plan = planDrift(k, reports, p, out);
  ASSERT_EQ(plan.drifted.size(), k.size());
  EXPECT_TRUE(plan.drifted[0].isApprox(k[0].pose));
  EXPECT_EQ(plan.late_keyframes, 10u);  // stamps 30 ... 48
  EXPECT_EQ(plan.late_reports, 20u);    // stamps 30 ... 49
  // loop closures on the way back (within 3 m of a keyframe >= 60 s older, one per 60 s) and the end
  const std::vector<double> t = [&] {
    std::vector<double> v;
    for (const auto& f : k) v.push_back(f.t_s);
    return v;
  }();
  std::vector<Eigen::Vector3d> pos;
  for (const auto& f : k) pos.push_back(f.pose.translation());
  const std::vector<std::size_t> closures = loopClosures(t, pos, p);
  ASSERT_GE(closures.size(), 2u);
  EXPECT_EQ(closures.back(), k.size() - 1);
  EXPECT_EQ(plan.corrections, closures.size());
  // the events: delivery order; at one delivery time keyframes, reports, corrections
  std::size_t keyframes = 0, corrections = 0;
  for (std::size_t i = 0; i < plan.events.size(); ++i) {
    const DriftEvent& e = plan.events[i];
    EXPECT_GE(e.deliver_s, e.stamp_s);
    if (i > 0) {
      const DriftEvent& prev = plan.events[i - 1];
      EXPECT_LE(prev.deliver_s, e.deliver_s);
      if (prev.deliver_s == e.deliver_s) {
        EXPECT_LE(int(prev.kind), int(e.kind));
      }
    }
    if (e.kind == DriftEvent::Kind::kKeyframe) {
      ++keyframes;
      EXPECT_EQ(e.deliver_s, e.stamp_s >= 30.0 && e.stamp_s < 50.0 ? 50.0 : e.stamp_s);
    }
    if (e.kind == DriftEvent::Kind::kCorrection) {
      ++corrections;
      // every keyframe up to the closing one, each delivered before it
      ASSERT_FALSE(e.keyframes.empty());
      EXPECT_EQ(k[e.keyframes.back()].t_s, e.stamp_s);
      EXPECT_EQ(keyframes, e.keyframes.size());
    }
  }
  EXPECT_EQ(keyframes, k.size());
  EXPECT_EQ(corrections, plan.corrections);
  // the keyframe after a closure drifts from the closing keyframe's true pose (a small step, a small error)
  const std::size_t c = closures.front();
  const double err = (plan.drifted[c + 1].translation() - k[c + 1].pose.translation()).norm();
  EXPECT_LT(err, 0.2);
  DriftParams bad;
  bad.scale_error = -0.1;
  EXPECT_THROW(planDrift(k, reports, bad, out), ParamError);
}

}  // namespace
}  // namespace propeml
