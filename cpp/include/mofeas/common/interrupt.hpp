// SPDX-License-Identifier: Apache-2.0
#pragma once

#include <atomic>
#include <chrono>

namespace mofeas {

/// Asks long work to stop early: a flag set from outside (a signal handler, a caller giving up) or a
/// wall-clock deadline. Checked by the labeller between stages and by the planner at every iteration
/// and inside every edge check, so a request ends a grasp within milliseconds whatever it is doing.
/// Work stopped this way has no verdict: its caller discards it (stop) or reports it as capped (deadline).
class Interrupt {
 public:
  using Clock = std::chrono::steady_clock;

  Interrupt() = default;
  Interrupt(const std::atomic<bool>* stop, Clock::time_point deadline) : stop_(stop), deadline_(deadline) {}

  /// The stop flag is set.
  bool stop_requested() const { return stop_ != nullptr && stop_->load(std::memory_order_relaxed); }
  /// The deadline has passed.
  bool expired() const { return deadline_ != Clock::time_point::max() && Clock::now() >= deadline_; }
  /// Either: the work should end now.
  bool requested() const { return stop_requested() || expired(); }

  const std::atomic<bool>* stop() const { return stop_; }
  Clock::time_point deadline() const { return deadline_; }

 private:
  const std::atomic<bool>* stop_ = nullptr;
  Clock::time_point deadline_ = Clock::time_point::max();
};

}  // namespace mofeas
