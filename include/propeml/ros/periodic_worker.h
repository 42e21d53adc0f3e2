#pragma once
/// @file periodic_worker.h
/// A thread that runs a job each time it is triggered (a ROS timer calls
/// trigger()); triggers while the job runs coalesce into one more run. The
/// thread (and the threads its job starts, which inherit it) runs
/// kBackgroundNice nicer than the node's other threads: the background jobs
/// (learning, the signal and connectivity maps, relay advice) yield the CPU
/// to the ROS callbacks and the scan integration, so a busy map does not
/// delay /tf and the clouds (measured: the paper-scale mission at 1x with
/// the other core busy, clouds dropped for a /tf that came > 0.5 s late).
/// stop() sets the worker's CancelToken before it joins: a job that passes
/// cancelToken() to its computation (the signal-map refresh) returns within
/// a few ms instead of running to its end.

#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include "propeml/common/cancel.h"

namespace propeml {

class PeriodicWorker {
 public:
  /// How much nicer the worker thread is than the thread that started it.
  static constexpr int kBackgroundNice = 10;

  explicit PeriodicWorker(std::function<void()> job) : job_(std::move(job)) {}
  ~PeriodicWorker() { stop(); }
  PeriodicWorker(const PeriodicWorker&) = delete;
  PeriodicWorker& operator=(const PeriodicWorker&) = delete;

  void start() {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = false;
    if (!thread_.joinable()) {
      cancel_.reset();  // after a stop: the jobs run again
      thread_ = std::thread(&PeriodicWorker::loop, this);
    }
  }
  void trigger() {
    std::lock_guard<std::mutex> lock(mutex_);
    due_ = true;
    cv_.notify_all();
  }
  /// The nice level the worker thread asked setpriority() for (its starter's
  /// + kBackgroundNice; the kernel caps it at 19), or kNoRequest before the
  /// thread ran or if it could not read its level.
  int requestedNice() const { return requested_nice_.load(); }
  static constexpr int kNoRequest = -1000;

  /// What the job's computations poll: set by stop(), cleared by start().
  const CancelToken& cancelToken() const { return cancel_; }

  /// Cancels the running job (cancelToken()), waits for it to return, then
  /// joins; idempotent.
  void stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    cancel_.cancel();
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }

 private:
  void loop() {
    // Linux: PRIO_PROCESS with a thread id sets that thread alone; a nicer
    // value needs no privilege (a failure leaves the thread as it was)
    const auto tid = static_cast<id_t>(syscall(SYS_gettid));
    errno = 0;
    const int prio = getpriority(PRIO_PROCESS, tid);
    if (errno == 0) {
      requested_nice_ = prio + kBackgroundNice;
      (void)setpriority(PRIO_PROCESS, tid, prio + kBackgroundNice);
    }
    while (true) {
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [this] { return stop_ || due_; });
        if (stop_) return;
        due_ = false;
      }
      job_();
    }
  }

  std::function<void()> job_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false, due_ = false;
  std::atomic<int> requested_nice_{kNoRequest};
  CancelToken cancel_;
  std::thread thread_;
};

}  // namespace propeml
