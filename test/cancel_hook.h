#pragma once
// What the cancellation tests share: a path-loss model, log-distance (40 +
// 25 log10 d), counting its predictions; the prediction numbered `pause_at`
// calls the hook's onPause() and waits there until release() (on the
// thread that predicts it, a worker thread of the refresh), so a test can
// act at a known point of a refresh without sleeps or timing. And the
// corridor and the two radios they refresh.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>

#include "propeml/decisions/signal_map.h"
#include "propeml/map/occupancy_map.h"
#include "propeml/models/models.h"

namespace propeml {
namespace test {

struct PredictionHook {
  std::atomic<std::size_t> predictions{0};
  std::size_t pause_at = 0;  // 0: never
  std::mutex m;
  std::condition_variable cv;
  bool reached = false, released = false;

  void onPredict() {
    if (++predictions != pause_at) return;
    std::unique_lock<std::mutex> lock(m);
    reached = true;
    cv.notify_all();
    cv.wait(lock, [&] { return released; });
  }
  /// Waits until the prediction pause_at is reached.
  void waitReached() {
    std::unique_lock<std::mutex> lock(m);
    cv.wait(lock, [&] { return reached; });
  }
  void release() {
    std::lock_guard<std::mutex> lock(m);
    released = true;
    cv.notify_all();
  }
};

class HookedModel : public PathLossModel {
 public:
  explicit HookedModel(std::shared_ptr<PredictionHook> hook) : hook_(std::move(hook)) {}
  std::string name() const override { return "hooked_log_distance"; }
  Expected<bool> updateMean(const std::vector<Example>&, const std::vector<Example>&, int) override { return false; }
  bool fitted() const override { return true; }
  std::unique_ptr<PathLossModel> clone() const override { return std::make_unique<HookedModel>(hook_); }
  Expected<void> save(const std::string& path) const override {
    return Expected<void>::failure(path + ": the test model is not saved");
  }

 protected:
  Expected<void> fitMean(const std::vector<Example>&) override { return Expected<void>::success(); }
  double predictUnbounded(const LinkFeatureSet& f) const override {
    hook_->onPredict();
    return 40.0 + 25.0 * std::log10(std::max(f.distance_m, 1e-3));
  }

 private:
  std::shared_ptr<PredictionHook> hook_;
};

/// A 20 m x 4 m corridor at 0.5 m (a floor under 3 m of free voxels): 320
/// cells at a 0.5 m signal-map resolution.
inline void corridor(OccupancyMap& map) {
  const double r = map.resolution();
  for (double x = 0.5 * r; x < 20.0; x += r) {
    for (double y = 0.5 * r; y < 4.0; y += r) {
      for (double z = -0.5 + 0.5 * r; z < 3.0; z += r) {
        ASSERT_TRUE(map.setVoxel({x, y, z}, z < 0.0 ? VoxelClass::kOccupied : VoxelClass::kFree));
      }
    }
  }
}

/// A base at one end of the corridor, a relay near the other.
inline std::vector<StaticRadio> twoRadios() {
  return {{"base", Eigen::Vector3d(1.0, 2.0, 1.5), 20.0}, {"relay", Eigen::Vector3d(17.0, 1.0, 1.2), 10.0}};
}

}  // namespace test
}  // namespace propeml
