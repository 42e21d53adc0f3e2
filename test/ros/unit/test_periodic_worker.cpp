// The node's background worker (include/propeml/ros/periodic_worker.h): runs
// its job on trigger, coalescing triggers, on a thread kBackgroundNice nicer
// than the thread that started it (so the learning and map jobs yield the CPU
// to the ROS callbacks and the scan integration). No roscore.
#include <gtest/gtest.h>

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "propeml/ros/periodic_worker.h"

namespace propeml {
namespace {

int threadNice() {
  errno = 0;
  const int p = getpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)));
  EXPECT_EQ(errno, 0);
  return p;
}

TEST(PeriodicWorker, RunsItsJobNicerThanItsStarterAndOnlyOnTrigger) {
  std::mutex m;
  std::condition_variable cv;
  int runs = 0, job_nice = -100, spawned_nice = -100;
  PeriodicWorker w([&] {
    const int here = threadNice();
    int there = -100;
    std::thread([&] { there = threadNice(); }).join();  // a thread the job starts inherits it
    std::lock_guard<std::mutex> lock(m);
    job_nice = here;
    spawned_nice = there;
    ++runs;
    cv.notify_all();
  });
  const int starter = threadNice();
  w.start();
  w.trigger();
  {
    std::unique_lock<std::mutex> lock(m);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(30), [&] { return runs >= 1; }));
  }
  w.stop();
  EXPECT_EQ(runs, 1);  // one trigger, one run
  const int expected = std::min(19, starter + PeriodicWorker::kBackgroundNice);  // 19: the nicest there is
  EXPECT_EQ(job_nice, expected);
  EXPECT_EQ(spawned_nice, expected);
  EXPECT_EQ(threadNice(), starter);  // the starter is as it was
}

}  // namespace
}  // namespace propeml
