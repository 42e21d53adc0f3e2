#pragma once
// A path-loss model for the cancellation tests: log-distance (40 + 25
// log10 d), counting its predictions; the prediction numbered `pause_at`
// calls the hook's onPause() and waits there until release() (on the
// thread that predicts it, a worker thread of the refresh), so a test can
// act at a known point of a refresh without sleeps or timing.
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>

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
  Expected<bool> update(const std::vector<Example>&, const std::vector<Example>&, int) override { return false; }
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

}  // namespace test
}  // namespace propeml
