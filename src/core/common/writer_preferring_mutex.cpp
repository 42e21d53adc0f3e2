#include "propeml/common/writer_preferring_mutex.h"

#include <stdexcept>

namespace propeml {

WriterPreferringMutex::WriterPreferringMutex() {
  pthread_rwlockattr_t attr;
  pthread_rwlockattr_init(&attr);
  pthread_rwlockattr_setkind_np(&attr, PTHREAD_RWLOCK_PREFER_WRITER_NONRECURSIVE_NP);
  if (pthread_rwlock_init(&rw_, &attr) != 0) throw std::runtime_error("pthread_rwlock_init failed");
  pthread_rwlockattr_destroy(&attr);
}
WriterPreferringMutex::~WriterPreferringMutex() { pthread_rwlock_destroy(&rw_); }
void WriterPreferringMutex::lock() { pthread_rwlock_wrlock(&rw_); }
void WriterPreferringMutex::unlock() { pthread_rwlock_unlock(&rw_); }
void WriterPreferringMutex::lock_shared() { pthread_rwlock_rdlock(&rw_); }
void WriterPreferringMutex::unlock_shared() { pthread_rwlock_unlock(&rw_); }
bool WriterPreferringMutex::try_lock() { return pthread_rwlock_trywrlock(&rw_) == 0; }
bool WriterPreferringMutex::try_lock_shared() { return pthread_rwlock_tryrdlock(&rw_) == 0; }

}  // namespace propeml
