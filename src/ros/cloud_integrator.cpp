#include "propeml/ros/cloud_integrator.h"

#include <ros/console.h>
#include <tf2_eigen/tf2_eigen.h>

#include <algorithm>
#include <chrono>
#include <limits>

#include "propeml/ros/conversions.h"

namespace propeml {

namespace {
constexpr double kNone = std::numeric_limits<double>::infinity();
}  // namespace

CloudIntegrator::CloudIntegrator(NodeContext& ctx) : ctx_(ctx), in_flight_s_(kNone) {}

double CloudIntegrator::oldestPendingStamp() const {
  std::lock_guard<std::mutex> lock(mutex_);
  double oldest = in_flight_s_;
  for (const Pending& p : queue_) oldest = std::min(oldest, p.cloud->header.stamp.toSec());
  for (const KeyedJob& j : keyed_) {
    if (j.scan) oldest = std::min(oldest, j.stamp_s);
  }
  return oldest;
}

std::size_t CloudIntegrator::keyedScansPending() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::size_t n = keyed_in_flight_ ? 1 : 0;
  for (const KeyedJob& j : keyed_) n += j.scan;
  return n;
}

void CloudIntegrator::setOnProgress(std::function<void()> hook) {
  std::lock_guard<std::mutex> lock(hook_mutex_);
  on_progress_ = std::move(hook);
}

void CloudIntegrator::progress() {
  std::lock_guard<std::mutex> lock(hook_mutex_);
  if (on_progress_) on_progress_();
}

void CloudIntegrator::start() {
  std::lock_guard<std::mutex> lock(mutex_);
  stop_ = false;
  if (!thread_.joinable()) thread_ = std::thread(&CloudIntegrator::loop, this);
}

void CloudIntegrator::stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void CloudIntegrator::enqueue(const sensor_msgs::PointCloud2::ConstPtr& cloud, std::size_t robot) {
  ++ctx_.counters.scans_received;
  // A zero stamp would be looked up as "the latest transform" (tf2's
  // convention) and place the scan wherever the robot is now; a stamp ahead
  // of ROS time has no transform and would only wait out the timeout.
  const ros::Time now = ros::Time::now();
  if (cloud->header.stamp.isZero() || stampAhead(cloud->header.stamp, now)) {
    ++ctx_.counters.scans_bad_stamp;
    ROS_WARN_THROTTLE(5.0, "propeml: cloud of robot %s stamped %.3f s (ROS time %.3f s) dropped: %s",
                      ctx_.params.robots[robot].id.c_str(), cloud->header.stamp.toSec(), now.toSec(),
                      cloud->header.stamp.isZero() ? "zero stamp" : "stamp in the future");
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (int(queue_.size()) >= ctx_.params.scan_queue_size) {
    queue_.pop_front();
    ++ctx_.counters.scans_queue_full;
    ROS_WARN_THROTTLE(5.0, "propeml: integration is behind, oldest queued cloud dropped (%lu so far)",
                      static_cast<unsigned long>(ctx_.counters.scans_queue_full.load()));
  }
  queue_.push_back({cloud, robot, now});
  cv_.notify_one();
}

void CloudIntegrator::enqueueKeyed(KeyedJob job) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (int(keyed_.size()) >= ctx_.params.keyed_queue_size) {
    auto oldest = std::find_if(keyed_.begin(), keyed_.end(), [](const KeyedJob& j) { return j.scan; });
    keyed_.erase(oldest != keyed_.end() ? oldest : keyed_.begin());
    ++ctx_.counters.keyed_queue_full;
    ROS_WARN_THROTTLE(5.0, "propeml: keyed inputs are behind, oldest queued keyed scan dropped (%lu so far)",
                      static_cast<unsigned long>(ctx_.counters.keyed_queue_full.load()));
  }
  keyed_.push_back(std::move(job));
  cv_.notify_one();
}

std::size_t CloudIntegrator::clear() {
  std::size_t n = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    n = queue_.size() + keyed_.size();
    queue_.clear();
    keyed_.clear();
  }
  if (n > 0) progress();
  return n;
}

Expected<Eigen::Isometry3d> CloudIntegrator::cloudTransform(const NodeContext& ctx, const sensor_msgs::PointCloud2& cloud,
                                                            std::size_t robot) {
  const RobotParams& r = ctx.params.robots[robot];
  const std::string& frame = cloud.header.frame_id.empty() ? r.frame : cloud.header.frame_id;
  try {
    return tf2::transformToEigen(ctx.tf_buffer.lookupTransform(ctx.params.map_frame, frame, cloud.header.stamp));
  } catch (const tf2::TransformException& e) {
    return Expected<Eigen::Isometry3d>::failure(e.what());
  }
}

bool CloudIntegrator::takeReadyCloud(Pending* pc, Eigen::Isometry3d* T, bool* dropped) {
  const ros::Time now = ros::Time::now();
  for (auto it = queue_.begin(); it != queue_.end();) {
    const Expected<Eigen::Isometry3d> transform = cloudTransform(ctx_, *it->cloud, it->robot);
    if (transform) {
      *T = transform.value();
      *pc = *it;
      in_flight_s_ = pc->cloud->header.stamp.toSec();
      queue_.erase(it);
      return true;
    }
    if ((now - it->arrived).toSec() > ctx_.params.transform_timeout_s) {
      ++ctx_.counters.scans_no_tf;
      ROS_WARN_THROTTLE(5.0, "propeml: cloud of robot %s (frame %s) dropped: no transform to %s within %.2f s: %s",
                        ctx_.params.robots[it->robot].id.c_str(), it->cloud->header.frame_id.c_str(),
                        ctx_.params.map_frame.c_str(), ctx_.params.transform_timeout_s, transform.error().c_str());
      it = queue_.erase(it);
      *dropped = true;
    } else {
      ++it;
    }
  }
  return false;
}

void CloudIntegrator::loop() {
  bool idle = true;  // the last pass found nothing to do
  while (true) {
    Pending pc;
    Eigen::Isometry3d T;
    KeyedJob job;
    std::vector<KeyedJob> batch;  // job and the corrections queued right after it (run_batch)
    bool ready = false, dropped = false, keyed = false;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      // Wait only when there is nothing to do: for a new cloud or keyed job,
      // or (clouds waiting for their transform) at most 5 ms before looking again.
      if (idle && keyed_.empty() && !stop_) cv_.wait_for(lock, std::chrono::milliseconds(5));
      if (stop_) return;
      // One keyed job, then one cloud: a long correction delays the clouds
      // (they wait in their queue) but takes no turn twice.
      if (!keyed_.empty()) {
        job = std::move(keyed_.front());
        keyed_.pop_front();
        keyed = true;
        if (job.scan) in_flight_s_ = job.stamp_s;
        keyed_in_flight_ = job.scan;
        if (!job.scan && job.run_batch) {
          // the corrections queued right after it, and those that come
          // within correction_batch_window_s (a team's, sent at once) unless
          // a keyed scan comes first: they cannot run past it
          batch.push_back(std::move(job));
          const auto until = std::chrono::steady_clock::now() +
                             std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                 std::chrono::duration<double>(ctx_.params.correction_batch_window_s));
          auto take = [&] {
            while (!keyed_.empty() && !keyed_.front().scan && keyed_.front().run_batch) {
              batch.push_back(std::move(keyed_.front()));
              keyed_.pop_front();
            }
          };
          while (true) {
            take();
            if (!keyed_.empty() || stop_) break;  // a keyed scan is next (or the node stops)
            if (cv_.wait_until(lock, until) == std::cv_status::timeout) {
              take();
              break;
            }
          }
        }
      }
    }
    if (keyed) {
      if (batch.empty()) {
        job.run();
      } else {
        batch.front().run_batch(batch);
      }
      {
        std::lock_guard<std::mutex> lock(mutex_);
        in_flight_s_ = kNone;
        keyed_in_flight_ = false;
      }
      progress();
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ready = takeReadyCloud(&pc, &T, &dropped);
    }
    idle = !ready && !keyed;
    if (ready) {
      integrate(pc, T);
      std::lock_guard<std::mutex> lock(mutex_);
      in_flight_s_ = kNone;
    }
    if (ready || dropped) progress();
  }
}

void CloudIntegrator::integrate(const Pending& pc, const Eigen::Isometry3d& T) {
  const std::string& robot = ctx_.params.robots[pc.robot].id;
  auto pts = cloudToPoints(*pc.cloud, T);
  if (!pts) {
    ++ctx_.counters.scans_bad;
    ROS_WARN_THROTTLE(5.0, "propeml: malformed cloud of robot %s dropped: %s", robot.c_str(), pts.error().c_str());
    return;
  }
  // With a scan store the cloud is kept (a fixed scan: a correction's rebuild replays it).
  auto res = ctx_.scans ? ctx_.scans->addFixed(T.translation(), pts.value())
                        : ctx_.map.insertScan(T.translation(), pts.value());
  if (!res) {
    ++ctx_.counters.scans_bad;
    ROS_WARN_THROTTLE(5.0, "propeml: cloud of robot %s dropped: %s", robot.c_str(), res.error().c_str());
    return;
  }
  ++ctx_.counters.scans_integrated;
  ctx_.counters.points_integrated += res->points_used;
  const double lag = (ros::Time::now() - pc.cloud->header.stamp).toSec();
  ctx_.counters.lag_s = lag;
  atomicMax(ctx_.counters.lag_max_s, lag);
}

}  // namespace propeml
