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

#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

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
    if (!thread_.joinable()) thread_ = std::thread(&PeriodicWorker::loop, this);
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

  /// Waits for a running job to finish, then joins; idempotent.
  void stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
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
  std::thread thread_;
};

}  // namespace propeml
