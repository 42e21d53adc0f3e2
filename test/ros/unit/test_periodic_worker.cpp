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
#include <iostream>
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

/// Sets this thread's nice level; false if not allowed (less nice needs
/// CAP_SYS_NICE or RLIMIT_NICE).
bool setThreadNice(int level) {
  return setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), level) == 0;
}

// The worker must be kBackgroundNice nicer than its starter. The test starts
// it from a level where that differs from the cap (19): from the test's own
// level if it is <= 9, else from 9 if the test may lower its level (root).
// Under `nice 19` without that right, the job's level cannot differ from the
// starter's, and the level the worker asked for is what shows it set one.
TEST(PeriodicWorker, RunsItsJobNicerThanItsStarterAndOnlyOnTrigger) {
  const int original = threadNice();
  const int kHighestUncapped = 19 - PeriodicWorker::kBackgroundNice;
  if (original > kHighestUncapped) setThreadNice(kHighestUncapped);  // may fail: checked below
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
  EXPECT_EQ(w.requestedNice(), starter + PeriodicWorker::kBackgroundNice);
  const int expected = std::min(19, starter + PeriodicWorker::kBackgroundNice);  // 19: the nicest there is
  EXPECT_EQ(job_nice, expected);
  EXPECT_EQ(spawned_nice, expected);
  if (starter <= kHighestUncapped) {
    EXPECT_GT(job_nice, starter);  // the job's level differs: a worker that set none would fail here
  } else {
    std::cout << "[ NOTE ] the test runs at nice " << starter << " and may not lower it: only the requested level "
              << "shows the worker's setpriority\n";
  }
  EXPECT_EQ(threadNice(), starter);  // the starter is as it was
  setThreadNice(original);           // nicer again (always allowed)
}

}  // namespace
}  // namespace propeml
