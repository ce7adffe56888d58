// SPDX-License-Identifier: Apache-2.0
// The one worker pool: N threads pulling task indices from a shared counter, the first exception kept and
// rethrown, a thread the OS refuses turned into a named ResourceError. Results never depend on the thread
// count as long as each task writes only its own slot.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "mofeas/common/error.hpp"

namespace mofeas::common {

/// Hands out the task indices [0, size) in order, once each, to any number of threads.
class TaskQueue {
 public:
  explicit TaskQueue(std::size_t size) : size_(size) {}
  /// The next index into `*index`; false once every task has been handed out (or after close()).
  bool take(std::size_t* index) {
    const std::size_t i = next_.fetch_add(1);
    if (i >= size_) return false;
    *index = i;
    return true;
  }
  /// Hands out nothing more: the workers end after their task in flight.
  void close() { next_.store(size_); }
  std::size_t size() const { return size_; }

 private:
  const std::size_t size_;
  std::atomic<std::size_t> next_{0};
};

/// The thread count a pool uses for `tasks` tasks: `threads` (<= 0: the hardware concurrency), at least 1 and
/// at most one per task.
inline int pool_threads(int threads, std::size_t tasks) {
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(threads), std::max<std::size_t>(1, tasks)));
}

/// Runs `worker(queue)` on pool_threads(threads, tasks) threads, the calling thread being one of them. Each
/// worker takes indices from `queue` until it is empty and may keep per-thread state between them (a
/// labeller, a collision checker). The first exception a worker throws closes the queue (the others end their
/// task in flight) and is rethrown once every thread has joined.
///
/// Throws ResourceError ("cannot start worker thread i of n: ...") when the OS refuses a thread; the workers
/// already started end their task in flight and are joined first.
template <typename Worker>
void run_pool(std::size_t tasks, int threads, Worker&& worker) {
  TaskQueue queue(tasks);
  const int n = pool_threads(threads, tasks);
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto guarded = [&] {
    try {
      worker(queue);
    } catch (...) {
      std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
      queue.close();
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(n - 1));
  try {
    for (int t = 1; t < n; ++t) pool.emplace_back(guarded);
  } catch (const std::system_error& e) {
    queue.close();
    for (std::thread& t : pool) t.join();
    throw ResourceError("cannot start worker thread " + std::to_string(pool.size() + 2) + " of " + std::to_string(n) +
                        ": " + e.what() + " (a memory or process limit? try fewer --threads)");
  }
  guarded();
  for (std::thread& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace mofeas::common
