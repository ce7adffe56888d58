// SPDX-License-Identifier: Apache-2.0
#include "run_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <system_error>

#include "mofeas/common/error.hpp"

namespace mofeas::apps {

namespace {

double percentile(std::vector<double> values, double p) {
  if (values.empty()) return NAN;
  std::sort(values.begin(), values.end());
  const double rank = p / 100.0 * (values.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(rank)), hi = static_cast<std::size_t>(std::ceil(rank));
  return values[lo] + (rank - lo) * (values[hi] - values[lo]);
}

}  // namespace

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--";
  char buffer[32];
  const long s = std::lround(seconds);
  if (s >= 3600)
    std::snprintf(buffer, sizeof buffer, "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else
    std::snprintf(buffer, sizeof buffer, "%ldm%02lds", s / 60, s % 60);
  return buffer;
}

void Summary::add(const std::vector<std::vector<labelling::GraspLabel>>& batch) {
  for (const auto& scene : batch)
    for (const auto& label : scene) {
      ++labels;
      feasible += label.feasible;
      capped += label.capped;
      ++stages[static_cast<int>(label.failure_stage)];
      (label.feasible ? feasible_s : infeasible_s).push_back(label.total_seconds());
    }
}

void Summary::print(int threads) const {
  std::fprintf(stderr, "\nmofeas-label summary\n");
  std::fprintf(stderr, "  shards: %zu labelled, %zu already done (verified), %zu corrupt (skipped)\n", shards_done,
               shards_skipped, shards_corrupt);
  std::fprintf(stderr, "  labels: %zu, feasible %zu (positive rate %.1f%%)\n", labels, feasible,
               labels ? 100.0 * feasible / labels : 0.0);
  if (capped > 0)
    std::fprintf(stderr,
                 "  %zu grasps hit the per-grasp wall-clock cap (--time-limit-s) and were labelled infeasible at the "
                 "stage they had reached: those labels depend on this machine's speed; raise --time-limit-s\n",
                 capped);
  for (const auto& [stage, count] : stages)
    std::fprintf(stderr, "    %-20s %8zu (%.1f%%)\n",
                 labelling::to_string(static_cast<labelling::FailureStage>(stage)).c_str(), count,
                 100.0 * count / std::max<std::size_t>(1, labels));
  auto times = [](const char* name, const std::vector<double>& v) {
    if (v.empty()) return;
    double mean = 0;
    for (double x : v) mean += x;
    mean /= v.size();
    std::fprintf(stderr, "  %-10s time per grasp: median %.1f ms, p95 %.1f ms, mean %.1f ms, max %.1f ms\n", name,
                 1e3 * percentile(v, 50), 1e3 * percentile(v, 95), 1e3 * mean, 1e3 * percentile(v, 100));
  };
  times("feasible", feasible_s);
  times("infeasible", infeasible_s);
  if (labelling_wall_s > 0 && labels > 0)
    std::fprintf(stderr, "  throughput: %.1f labels/s on %d threads (%.1f labels/s/thread)\n",
                 labels / labelling_wall_s, threads, labels / labelling_wall_s / threads);
}

Progress::Progress(std::size_t index, std::size_t count, const std::string& shard, std::size_t total,
                   const std::atomic<std::size_t>& done, bool tty, bool quiet) {
  if (quiet) return;
  try {
    thread_ = std::thread([this, index, count, shard, total, &done, tty] {
      std::unique_lock<std::mutex> lock(mutex_);
      while (!finished_) {
        wake_.wait_for(lock, std::chrono::milliseconds(tty ? 500 : 10000));
        const double elapsed = elapsed_s();
        const std::size_t n = done.load();
        const double rate = elapsed > 0 ? n / elapsed : 0.0;
        std::fprintf(stderr, "%s[%zu/%zu] %s: %zu/%zu labels, %.1f labels/s, ETA %s%s", tty ? "\r" : "", index + 1,
                     count, shard.c_str(), n, total, rate, format_duration(rate > 0 ? (total - n) / rate : NAN).c_str(),
                     tty ? "   " : "\n");
      }
      if (tty) std::fprintf(stderr, "\n");
    });
  } catch (const std::system_error& e) {
    throw ResourceError(std::string("cannot start the progress thread: ") + e.what() + " (a memory or process limit?)");
  }
}

Progress::~Progress() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    finished_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

double Progress::elapsed_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
}

}  // namespace mofeas::apps
