// The latest value of something one thread publishes and others read (a snapshot of the
// fields, of the control cycle, a map message): store() replaces it, load() copies the
// pointer. A priority-inheriting mutex held for the pointer copy only; the value the
// store replaces is let go outside it, so its destructor never runs under the lock.
// Why not std::atomic<std::shared_ptr>: libstdc++ 12 implements it with a lock bit in the
// control word that ThreadSanitizer cannot follow (it reports every load against every
// store), and a spinning reader can hold up the control thread just the same.
#pragma once

#include <memory>
#include <utility>

#include <pthread.h>

namespace craneassist::perception {

template <class T>
class SharedSlot {
 public:
  SharedSlot() {
    pthread_mutexattr_t a;
    pthread_mutexattr_init(&a);
    pthread_mutexattr_setprotocol(&a, PTHREAD_PRIO_INHERIT);
    pthread_mutex_init(&m_, &a);
    pthread_mutexattr_destroy(&a);
  }
  ~SharedSlot() { pthread_mutex_destroy(&m_); }
  SharedSlot(const SharedSlot&) = delete;
  SharedSlot& operator=(const SharedSlot&) = delete;

  std::shared_ptr<const T> load() const {
    pthread_mutex_lock(&m_);
    std::shared_ptr<const T> p = p_;
    pthread_mutex_unlock(&m_);
    return p;
  }
  void store(std::shared_ptr<const T> p) {
    pthread_mutex_lock(&m_);
    std::swap(p_, p);
    pthread_mutex_unlock(&m_);
  }  // p, now the old value, is released here

 private:
  mutable pthread_mutex_t m_;
  std::shared_ptr<const T> p_;
};

}  // namespace craneassist::perception
