#pragma once
/// @file propeml/common/writer_preferring_mutex.h
/// The occupancy map's reader/writer lock (part of occupancy_map.h).

#include <pthread.h>

namespace propeml {

/// A reader/writer lock that prefers writers (glibc's pthread rwlock with
/// PTHREAD_RWLOCK_PREFER_WRITER_NONRECURSIVE_NP): a waiting writer blocks new
/// readers, so a stream of overlapping queries (services, RSS callbacks, the
/// signal map) cannot starve scan integration, which std::shared_mutex on
/// glibc allows. Readers must not nest: a thread holding a view must not
/// take another lock of the same map (it could wait behind a writer that
/// waits for it). Meets the SharedMutex requirements (std::shared_lock).
class WriterPreferringMutex {
 public:
  WriterPreferringMutex();
  ~WriterPreferringMutex();
  WriterPreferringMutex(const WriterPreferringMutex&) = delete;
  WriterPreferringMutex& operator=(const WriterPreferringMutex&) = delete;
  void lock();
  void unlock();
  void lock_shared();
  void unlock_shared();
  /// Non-blocking: false if the lock is held exclusively, or held shared
  /// (try_lock); false if it is held exclusively or a writer waits for it
  /// (try_lock_shared: the writer preference).
  bool try_lock();
  bool try_lock_shared();

 private:
  pthread_rwlock_t rw_;
};

}  // namespace propeml
