// PeriodicWorker::stop cancels the job in progress: a signal-map refresh
// run by the worker with the worker's CancelToken (as SignalMapWorker runs
// it) returns the cancelled error when the worker stops mid-refresh, the
// map served before stays served, and the cache keeps the previous
// refresh; after start() the next refresh runs to its end. ROS-free (in the
// ThreadSanitizer binary too). No sleeps: the refresh pauses at a known
// prediction (cancel_hook.h).
#include <gtest/gtest.h>

#include <condition_variable>
#include <memory>
#include <mutex>
#include <thread>

#include "cancel_hook.h"
#include "propeml/decisions/signal_map.h"
#include "propeml/ros/periodic_worker.h"

namespace propeml {
namespace {

TEST(PeriodicWorkerCancel, StopCancelsTheRefreshInProgressAndThePreviousMapStays) {
  OccupancyMap map;
  test::corridor(map);
  const LinkFeatureExtractor extractor;
  auto hook = std::make_shared<test::PredictionHook>();
  test::HookedModel model(hook);
  const std::vector<StaticRadio> radios = test::twoRadios();
  SignalMapParams p;
  p.resolution_m = 0.5;  // 320 cells x 2 radios
  p.threads = 1;  // the refresh stops after the cell of the paused prediction
  SignalMapCache cache;
  std::mutex m;
  std::shared_ptr<const SignalMap> served;  // what the node would serve
  std::vector<std::string> results;         // each run's outcome
  std::unique_ptr<PeriodicWorker> worker;
  std::condition_variable done_cv;
  worker = std::make_unique<PeriodicWorker>([&] {
    auto r = computeSignalMap(map, extractor, model, radios, p, nullptr, &cache, &worker->cancelToken());
    std::lock_guard<std::mutex> lock(m);
    if (r) served = std::make_shared<const SignalMap>(std::move(r.value()));
    results.push_back(r ? "ok" : r.error());
    done_cv.notify_all();
  });
  auto waitRuns = [&](std::size_t n) {
    std::unique_lock<std::mutex> lock(m);
    done_cv.wait(lock, [&] { return results.size() >= n; });
  };
  worker->start();
  worker->trigger();
  waitRuns(1);
  ASSERT_EQ(results[0], "ok");
  const std::shared_ptr<const SignalMap> first = served;
  ASSERT_EQ(first->cells.size(), 320u);
  const std::size_t kept = cache.links();

  // the second refresh pauses at its 300th prediction; stop() then cancels it
  // (a new mean, as after a learner update the guard applied: on a stable
  // map with the same mean the refresh would take every link's mean over
  // and reach no prediction hook)
  ASSERT_TRUE(model.fit({}));
  hook->pause_at = hook->predictions + 300;
  worker->trigger();
  hook->waitReached();
  std::thread stopper([&] { worker->stop(); });
  while (!worker->cancelToken().cancelled()) std::this_thread::yield();  // stop() has set it
  hook->release();
  stopper.join();  // the job returned, the thread joined
  {
    std::lock_guard<std::mutex> lock(m);
    ASSERT_EQ(results.size(), 2u);
    EXPECT_EQ(results[1], kCancelledError);
    EXPECT_EQ(served, first);  // the previous map is still served
  }
  EXPECT_LE(hook->predictions, 640u + 300u + 2u);  // the first refresh, the second up to its paused cell
  EXPECT_EQ(cache.links(), kept);

  // started again: the token is clear, the refresh completes (incrementally)
  worker->start();
  EXPECT_FALSE(worker->cancelToken().cancelled());
  worker->trigger();
  waitRuns(3);
  worker->stop();
  EXPECT_EQ(results[2], "ok");
  EXPECT_NE(served, first);
  EXPECT_EQ(served->links_reused, 640u);
  EXPECT_EQ(served->cells.size(), first->cells.size());
}

}  // namespace
}  // namespace propeml
