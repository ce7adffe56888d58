// SPDX-License-Identifier: Apache-2.0
// mofeas-label's progress line and end-of-run summary (stderr).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "mofeas/labelling/labeller.hpp"

namespace mofeas::apps {

/// "1h05m" / "4m07s"; "--" for a negative or non-finite time.
std::string format_duration(double seconds);

/// What a run did, printed at its end: shards, verdicts per stage, time per grasp, throughput.
struct Summary {
  std::size_t labels = 0, feasible = 0, capped = 0, shards_done = 0, shards_skipped = 0, shards_corrupt = 0;
  std::map<int, std::size_t> stages;
  std::vector<double> feasible_s, infeasible_s;
  double labelling_wall_s = 0.0;

  void add(const std::vector<std::vector<labelling::GraspLabel>>& batch);
  void print(int threads) const;
};

/// The progress line of one shard ("[i/n] name: done/total labels, rate, ETA") from a thread of its own,
/// every 0.5 s on a terminal (rewritten in place), every 10 s otherwise; nothing when `quiet`. Stops and
/// joins when destroyed. Throws ResourceError if the thread cannot start.
class Progress {
 public:
  Progress(std::size_t index, std::size_t count, const std::string& shard, std::size_t total,
           const std::atomic<std::size_t>& done, bool tty, bool quiet);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  /// Seconds since the progress started.
  double elapsed_s() const;

 private:
  const std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  bool finished_ = false;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::thread thread_;
};

}  // namespace mofeas::apps
