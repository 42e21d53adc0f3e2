#pragma once
/// @file propeml/io/drift.h
/// A SLAM's view of a mission, for the tools and tests that make keyed scans
/// (mission_to_bag --keyed, the ros.pose_graph rostest): keyframe poses that
/// drift, pose-graph corrections at loop closures, and data a robot out of
/// range delivers late.
///
/// The drift model (OdometryDrift), per robot, between corrections: the
/// drifted keyframe poses integrate the true steps between keyframes with a
/// scale error and a heading error,
///   psi_0 = 0,  psi_{i+1} = psi_i + N(0, (yaw_walk * sqrt(|d_i|))^2),
///   q_{i+1} = q_i + (1 + s) R_z(psi_{i+1}) d_i,   R'_{i+1} = R_z(psi_{i+1}) R_{i+1},
/// where d_i = p_{i+1} - p_i is the true step [m], s = +-scale_error (its
/// sign drawn per robot), and yaw_walk [rad / sqrt(m)] the random walk of
/// the heading: a position error of |s| of the distance travelled plus the
/// lateral error the heading walk makes (seeded: the same seed, the same
/// drift). The first keyframe, and the keyframe a correction closes a loop
/// at, are at their true pose; the keyframes after it drift from there (a
/// back end's corrected pose is where the front end goes on from).
///
/// Loop closures (loopClosures): a keyframe within loop_radius_m of one at
/// least loop_min_age_s older closes a loop (at most one per
/// loop_min_age_s); the back end then publishes the true poses of every
/// keyframe of that robot up to it (planDrift). With final_correction, the
/// last keyframe of each robot closes one too (the mission ends with every
/// pose corrected).
///
/// Delivery (planDrift): a robot out of range in [start_s, end_s) sends
/// nothing then; what it stamped in that window (keyframes, reports, the
/// corrections of its loops) arrives at end_s, a burst in stamp order. At one
/// delivery time: keyframes, then reports, then corrections.

#include <Eigen/Geometry>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

namespace propeml {

struct DriftParams {
  /// Odometry scale error: |s| of the distance travelled [1]. [0, 0.2].
  double scale_error = 0.015;
  /// Heading random walk [deg / sqrt(m)]. [0, 10].
  double yaw_walk_deg_per_sqrt_m = 0.3;
  /// A keyframe this close [m] to an older one closes a loop. (0, 100].
  double loop_radius_m = 3.0;
  /// ... if that one is at least this much older [s] (also the least time between two closures). (0, 1e5].
  double loop_min_age_s = 60.0;
  /// The last keyframe of each robot closes a loop.
  bool final_correction = true;
  std::uint64_t seed = 1;
  /// Throws ParamError naming the key (`drift.<field>`) and the value.
  void validate() const;
};

/// One robot's drifted keyframe poses (see the file comment).
class OdometryDrift {
 public:
  /// `robot_seed` is mixed with params.seed (robots drift apart).
  OdometryDrift(const DriftParams& params, std::uint64_t robot_seed);
  /// The drifted pose of the next keyframe from its true pose (time order).
  Eigen::Isometry3d next(const Eigen::Isometry3d& truth);
  /// The last keyframe was corrected: the next ones drift from its true pose.
  void reset();

 private:
  DriftParams params_;
  std::mt19937_64 rng_;
  double scale_;
  double psi_ = 0.0;
  bool first_ = true;
  Eigen::Isometry3d last_true_ = Eigen::Isometry3d::Identity(), last_drift_ = Eigen::Isometry3d::Identity();
};

/// The indices of the keyframes (one robot, time order) that close a loop
/// (see the file comment; the last one too with final_correction).
std::vector<std::size_t> loopClosures(const std::vector<double>& t_s, const std::vector<Eigen::Vector3d>& positions,
                                      const DriftParams& params);

/// A window in which a robot is out of range.
struct OutOfRange {
  std::string robot;
  double start_s = 0.0, end_s = 0.0;
};

/// When the base receives what `robot` stamped at t_s (t_s, or the end of
/// its out-of-range window holding t_s).
double deliveryTime(const std::vector<OutOfRange>& windows, const std::string& robot, double t_s);

/// A robot's keyframe (true pose) for planDrift.
struct TrueKeyframe {
  std::string robot;
  double t_s = 0.0;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
};

/// A report for planDrift: its stamp and the robots it involves (one or two;
/// it is late if either is out of range).
struct PlannedReport {
  double t_s = 0.0;
  std::vector<std::string> robots;
};

/// What the base receives, in delivery order.
struct DriftEvent {
  enum class Kind { kKeyframe, kReport, kCorrection };
  Kind kind = Kind::kKeyframe;
  double deliver_s = 0.0;  ///< when it arrives
  double stamp_s = 0.0;    ///< its stamp (a correction: the closing keyframe's)
  std::size_t index = 0;   ///< the keyframe's or report's index in planDrift's input
  /// A correction: its robot and the keyframes (indices into the input)
  /// whose true poses it carries: every keyframe of the robot up to the closing one.
  std::string robot;
  std::vector<std::size_t> keyframes;
};

struct DriftPlan {
  std::vector<Eigen::Isometry3d> drifted;  ///< per input keyframe: the pose its keyed scan carries
  std::vector<DriftEvent> events;          ///< delivery order
  std::size_t corrections = 0;
  std::size_t late_keyframes = 0, late_reports = 0;  ///< delivered after their stamp
};

/// The drifted poses, corrections and delivery of `keyframes` (each robot's
/// in time order) and `reports` (see the file comment). Throws ParamError on
/// invalid params.
DriftPlan planDrift(const std::vector<TrueKeyframe>& keyframes, const std::vector<PlannedReport>& reports,
                    const DriftParams& params, const std::vector<OutOfRange>& out_of_range);

}  // namespace propeml
