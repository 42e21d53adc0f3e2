#pragma once
/// @file propeml/common/cancel.h
/// A cancellation signal for long computations (the signal and connectivity
/// maps): one thread sets it, the computation polls it between small units
/// of work (a cell, a chunk of cells, a row of voxels) and returns the
/// Expected error kCancelledError. Polling is one relaxed atomic load.

#include <atomic>

namespace propeml {

/// The error message of a computation stopped by its CancelToken.
inline constexpr const char* kCancelledError = "cancelled";

class CancelToken {
 public:
  /// Asks the computations that poll this token to stop; thread-safe.
  void cancel() { flag_.store(true, std::memory_order_relaxed); }
  /// Clears the request (before the next computation); thread-safe.
  void reset() { flag_.store(false, std::memory_order_relaxed); }
  bool cancelled() const { return flag_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> flag_{false};
};

/// A computation's optional token: null is never cancelled.
inline bool isCancelled(const CancelToken* token) { return token != nullptr && token->cancelled(); }

}  // namespace propeml
