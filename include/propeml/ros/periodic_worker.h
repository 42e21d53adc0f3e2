#pragma once
/// @file periodic_worker.h
/// A thread that runs a job each time it is triggered (a ROS timer calls
/// trigger()); triggers while the job runs coalesce into one more run.

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace propeml {

class PeriodicWorker {
 public:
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
  std::thread thread_;
};

}  // namespace propeml
