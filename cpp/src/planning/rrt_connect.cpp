// SPDX-License-Identifier: Apache-2.0
#include "mofeas/planning/rrt_connect.hpp"

#include <ompl/base/MotionValidator.h>
#include <ompl/base/PlannerData.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/datastructures/NearestNeighborsGNATNoThreadSafety.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>
#include <ompl/util/Exception.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <mutex>
#include <queue>

#include "mofeas/common/error.hpp"
#include "mofeas/common/random.hpp"
#include "mofeas/common/validate.hpp"

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace mofeas::planning {
namespace {

void quiet_ompl_log() {
  static std::once_flag once;
  std::call_once(once, [] { ompl::msg::setLogLevel(ompl::msg::LOG_WARN); });
}

// A uniform sampler that (1) draws from its own locally seeded generator, so a query's samples never
// depend on OMPL's process-global seed, and (2) counts its draws: RRT-Connect draws exactly one
// uniform sample per iteration, so the count is the iteration count.
class CountingSampler : public ob::RealVectorStateSampler {
 public:
  CountingSampler(const ob::StateSpace* space, std::uint_fast32_t seed, std::atomic<long>* counter)
      : ob::RealVectorStateSampler(space), counter_(counter) {
    rng_.setLocalSeed(seed);
  }
  void sampleUniform(ob::State* state) override {
    counter_->fetch_add(1, std::memory_order_relaxed);
    ob::RealVectorStateSampler::sampleUniform(state);
  }

 private:
  std::atomic<long>* counter_;
};

using Clock = std::chrono::steady_clock;

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Where the current plan() counts its work (the planner is single-threaded; thread_local keeps
// planners on different threads apart, including the nearest-neighbour structures OMPL constructs).
thread_local PlanStats* current_stats = nullptr;
thread_local bool current_profile = false;
thread_local unsigned current_dimension = 0;  // the joint count of the planner being set up or run

struct ScopedTimer {
  explicit ScopedTimer(double* sink) : sink_(current_profile ? sink : nullptr) {
    if (sink_) start_ = Clock::now();
  }
  ~ScopedTimer() {
    if (sink_) *sink_ += std::chrono::duration<double>(Clock::now() - start_).count();
  }
  double* sink_;
  Clock::time_point start_;
};

double* collision_sink() { return current_stats ? &current_stats->collision_time_s : nullptr; }
double* nn_sink() { return current_stats ? &current_stats->nn_time_s : nullptr; }

// The Interrupt of the plan() running on this thread (null: none), latched once it fires. Polled by every
// validity query (the clock every 16th), so that a long edge check ends as soon as the caller asks.
thread_local const Interrupt* current_interrupt = nullptr;
thread_local bool current_interrupt_fired = false;
thread_local unsigned current_interrupt_polls = 0;

bool interrupted() {
  if (current_interrupt_fired) return true;
  if (current_interrupt == nullptr) return false;
  if (current_interrupt->stop_requested() || ((++current_interrupt_polls & 15u) == 0 && current_interrupt->expired()))
    current_interrupt_fired = true;
  return current_interrupt_fired;
}

// The states the current plan() has found valid, by their exact bits: a direct-mapped table (a later state
// whose hash lands in the same slot replaces the earlier one). RRT-Connect asks again about states whose
// validity it already knows: OMPL's growTree checks a goal-tree motion as isValid(new state) and then
// checkMotion(new state, tree state), whose first step is isValid(tree state). In a failure whose goal is
// trapped, that is the goal (or one of a few goal-tree states) once per iteration, each a free configuration
// near obstacles, so an exact test that must look at every leaf near the arm. A hit returns the verdict the
// validity function gave for the same configuration bit for bit, so trees, paths and labels are unchanged.
class ValidStateMemo {
 public:
  static constexpr std::size_t kSlots = 4096;  // a power of two
  void reset(int dof) {
    if (dof != dof_) {
      dof_ = dof;
      states_.assign(kSlots * static_cast<std::size_t>(dof), 0.0);
      stamps_.assign(kSlots, 0);
      generation_ = 0;
    }
    if (++generation_ == 0) {  // wrapped: forget every stamp
      std::fill(stamps_.begin(), stamps_.end(), 0u);
      generation_ = 1;
    }
  }
  bool known_valid(const double* q) const {
    const std::size_t slot = slot_of(q);
    if (stamps_[slot] != generation_) return false;
    const double* kept = &states_[slot * static_cast<std::size_t>(dof_)];
    for (int j = 0; j < dof_; ++j) {  // the same bits (not ==, which equates 0.0 and -0.0)
      std::uint64_t a, b;
      std::memcpy(&a, &kept[j], sizeof a);
      std::memcpy(&b, &q[j], sizeof b);
      if (a != b) return false;
    }
    return true;
  }
  void remember(const double* q) {
    const std::size_t slot = slot_of(q);
    std::memcpy(&states_[slot * static_cast<std::size_t>(dof_)], q, sizeof(double) * dof_);
    stamps_[slot] = generation_;
  }

 private:
  std::size_t slot_of(const double* q) const {
    std::uint64_t h = 0x9E3779B97F4A7C15ull;
    for (int j = 0; j < dof_; ++j) {
      std::uint64_t bits;
      std::memcpy(&bits, &q[j], sizeof bits);
      h = (h ^ bits) * 0xBF58476D1CE4E5B9ull;
      h ^= h >> 29;
    }
    return static_cast<std::size_t>(h & (kSlots - 1));
  }
  int dof_ = 0;
  std::uint32_t generation_ = 0;
  std::vector<double> states_;
  std::vector<std::uint32_t> stamps_;
};
thread_local ValidStateMemo* current_memo = nullptr;  // the running plan()'s, null outside plan()
thread_local ValidStateMemo thread_memo;              // one per thread (a plan() runs on one thread), allocated once

class CallbackValidityChecker : public ob::StateValidityChecker {
 public:
  CallbackValidityChecker(const ob::SpaceInformationPtr& si, const StateValidityFn* fn)
      : ob::StateValidityChecker(si), fn_(fn) {}
  bool isValid(const ob::State* state) const override {
    if (interrupted()) return false;  // the search is being stopped: no edge is accepted from here on
    const double* q = state->as<ob::RealVectorStateSpace::StateType>()->values;
    if (current_memo != nullptr && current_memo->known_valid(q)) {
      if (current_stats) ++current_stats->memo_hits;
      return true;
    }
    if (current_stats) ++current_stats->validity_queries;
    ScopedTimer timer(collision_sink());
    const bool valid = (*fn_)(q);
    if (valid && current_memo != nullptr) current_memo->remember(q);
    return valid;
  }

 private:
  const StateValidityFn* fn_;
};

// Exact nearest neighbours for RRT-Connect's trees: a scan over the states' coordinates, kept in one flat
// array (the trees of a 10,000-iteration query hold a few thousand states, where a scan is cheaper than
// GNAT's inserts and queries); beyond kScanLimit states the structure moves everything into a GNAT. The
// nearest state is the same as GNAT's (both exact; squared distances summed in OMPL's order), so the trees
// are the same.
template <typename T>
class ScanThenGnat : public ompl::NearestNeighbors<T> {
  using Gnat = ompl::NearestNeighborsGNATNoThreadSafety<T>;

 public:
  static constexpr std::size_t kScanLimit = 8192;
  ScanThenGnat() : columns_(current_dimension) {}
  void setDistanceFunction(const typename ompl::NearestNeighbors<T>::DistanceFunction& fn) override {
    ompl::NearestNeighbors<T>::setDistanceFunction(fn);
    if (gnat_) gnat_->setDistanceFunction(fn);
  }
  bool reportsSortedResults() const override { return true; }
  void clear() override {
    items_.clear();
    for (auto& column : columns_) column.clear();
    gnat_.reset();
  }
  void add(const T& data) override {
    ScopedTimer timer(nn_sink());
    items_.push_back(data);
    const double* x = values(data);
    for (std::size_t j = 0; j < columns_.size(); ++j) columns_[j].push_back(x[j]);
    if (gnat_)
      gnat_->add(data);
    else if (items_.size() > kScanLimit)
      to_gnat();
  }
  bool remove(const T& data) override {
    const auto it = std::find(items_.begin(), items_.end(), data);
    if (it == items_.end()) return false;
    const long i = static_cast<long>(it - items_.begin());
    items_.erase(it);
    for (auto& column : columns_) column.erase(column.begin() + i);
    if (gnat_) gnat_->remove(data);
    return true;
  }
  T nearest(const T& data) const override {
    ScopedTimer timer(nn_sink());
    if (gnat_) return gnat_->nearest(data);
    if (items_.empty()) throw ompl::Exception("No elements found in nearest neighbors data structure");
    // Squared distances, one coordinate at a time over all states (the loops vectorise; each state's sum
    // keeps OMPL's order, coordinate 0 first), then the first smallest.
    const double* q = values(data);
    const std::size_t n = items_.size();
    distances_.assign(n, 0.0);
    double* d = distances_.data();
    for (std::size_t j = 0; j < columns_.size(); ++j) {
      const double* x = columns_[j].data();
      const double qj = q[j];
      for (std::size_t i = 0; i < n; ++i) {
        const double diff = x[i] - qj;
        d[i] += diff * diff;
      }
    }
    std::size_t best = 0;
    for (std::size_t i = 1; i < n; ++i)
      if (d[i] < d[best]) best = i;
    return items_[best];
  }
  void nearestK(const T& data, std::size_t k, std::vector<T>& nbh) const override {
    if (gnat_) return gnat_->nearestK(data, k, nbh);
    nbh = sorted_by_distance(data);
    if (nbh.size() > k) nbh.resize(k);
  }
  void nearestR(const T& data, double radius, std::vector<T>& nbh) const override {
    if (gnat_) return gnat_->nearestR(data, radius, nbh);
    nbh.clear();
    for (const T& item : sorted_by_distance(data))
      if (this->distFun_(item, data) <= radius) nbh.push_back(item);
  }
  std::size_t size() const override { return items_.size(); }
  void list(std::vector<T>& data) const override { data = items_; }

 private:
  static const double* values(const T& data) {
    return data->state->template as<ob::RealVectorStateSpace::StateType>()->values;
  }
  std::vector<T> sorted_by_distance(const T& data) const {
    std::vector<std::pair<double, T>> scored;
    for (const T& item : items_) scored.emplace_back(this->distFun_(item, data), item);
    std::stable_sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    std::vector<T> out;
    for (const auto& scored_item : scored) out.push_back(scored_item.second);
    return out;
  }
  void to_gnat() {
    gnat_ = std::make_unique<Gnat>();
    gnat_->setDistanceFunction(this->distFun_);
    gnat_->add(items_);
  }
  std::vector<std::vector<double>> columns_;  // per joint, the coordinate of every state
  std::vector<T> items_;
  mutable std::vector<double> distances_;
  std::unique_ptr<Gnat> gnat_;
};

// The discrete edge check of OMPL's DiscreteMotionValidator (the same states: the end state, then the
// interior states j / n in bisection order, n = validSegmentCount), except that each judged state's
// certificate marks the states it covers as valid without a query. Same verdicts, fewer queries.
class CertifiedMotionValidator : public ob::MotionValidator {
 public:
  CertifiedMotionValidator(ob::SpaceInformation* si, const MotionCertificateFn* certificate, int dof)
      : ob::MotionValidator(si), certificate_(certificate), dof_(dof), direction_(dof) {}

  bool checkMotion(const ob::State* s1, const ob::State* s2) const override {
    const int n = si_->getStateSpace()->validSegmentCount(s1, s2);
    set_direction(s1, s2);
    // The end state first, as OMPL does; it certifies the last k interior states.
    const double tau_end = judge(s2);
    if (tau_end < 0) return invalid();
    const int k_end = covered(tau_end, n);
    std::queue<std::pair<int, int>> open;
    if (1 <= n - 1 - k_end)
      open.emplace(1, n - 1 - k_end);
    else if (current_stats)
      current_stats->certified_states += std::max(0, n - 1);
    ob::State* test = si_->allocState();
    bool ok = true;
    long judged = 1;
    while (!open.empty()) {
      const auto [lo, hi] = open.front();
      open.pop();
      const int mid = (lo + hi) / 2;
      si_->getStateSpace()->interpolate(s1, s2, static_cast<double>(mid) / n, test);
      const double tau = judge(test);
      ++judged;
      if (tau < 0) {
        ok = false;
        break;
      }
      const int k = covered(tau, n);
      if (lo <= mid - k - 1) open.emplace(lo, mid - k - 1);
      if (mid + k + 1 <= hi) open.emplace(mid + k + 1, hi);
    }
    si_->freeState(test);
    if (ok && current_stats) current_stats->certified_states += std::max<long>(0, n - judged);
    return ok ? valid() : invalid();
  }

  bool checkMotion(const ob::State* s1, const ob::State* s2, std::pair<ob::State*, double>& last_valid) const override {
    // Sequential, as OMPL's: the first invalid state j (interior states first, then the end state).
    const int n = si_->getStateSpace()->validSegmentCount(s1, s2);
    set_direction(s1, s2);
    ob::State* test = si_->allocState();
    int j = 1;
    int certified_to = 0;  // states <= certified_to are proven valid
    bool ok = true;
    while (j <= n) {
      if (j <= certified_to) {
        j = certified_to + 1;
        continue;
      }
      const ob::State* state = j < n ? test : s2;
      if (j < n) si_->getStateSpace()->interpolate(s1, s2, static_cast<double>(j) / n, test);
      const double tau = judge(state);
      if (tau < 0) {
        last_valid.second = static_cast<double>(j - 1) / n;
        if (last_valid.first) si_->getStateSpace()->interpolate(s1, s2, last_valid.second, last_valid.first);
        ok = false;
        break;
      }
      certified_to = j + covered(tau, n);
      ++j;
    }
    si_->freeState(test);
    return ok ? valid() : invalid();
  }

 private:
  void set_direction(const ob::State* s1, const ob::State* s2) const {
    const double* a = s1->as<ob::RealVectorStateSpace::StateType>()->values;
    const double* b = s2->as<ob::RealVectorStateSpace::StateType>()->values;
    for (int j = 0; j < dof_; ++j) direction_[j] = b[j] - a[j];
  }
  double judge(const ob::State* state) const {
    if (interrupted()) return -1.0;  // being stopped: blocked
    if (current_stats) ++current_stats->certificate_queries;
    ScopedTimer timer(collision_sink());
    return (*certificate_)(state->as<ob::RealVectorStateSpace::StateType>()->values, direction_.data());
  }
  // States on each side of a judged one that its certificate covers: |i - mid| / n <= tau.
  static int covered(double tau, int n) {
    if (!(tau > 0)) return 0;
    const double k = std::floor(tau * n);
    return k >= n ? n : static_cast<int>(k);
  }
  bool valid() const {
    ++valid_;
    return true;
  }
  bool invalid() const {
    ++invalid_;
    return false;
  }
  const MotionCertificateFn* certificate_;
  int dof_;
  mutable std::vector<double> direction_;
};

}  // namespace

std::string to_string(PlanStatus status) {
  switch (status) {
    case PlanStatus::kSolved:
      return "solved";
    case PlanStatus::kInvalidStart:
      return "invalid_start";
    case PlanStatus::kInvalidGoal:
      return "invalid_goal";
    case PlanStatus::kBudgetExhausted:
      return "budget_exhausted";
    case PlanStatus::kTimeout:
      return "timeout";
    case PlanStatus::kInvalidPath:
      return "invalid_path";
    case PlanStatus::kInterrupted:
      return "interrupted";
  }
  return "unknown";
}

// One OMPL set-up (space, space information, planner) at one edge-checking resolution. OMPL keeps the
// resolution on the state space, so each tier has its own space.
struct Tier {
  std::shared_ptr<ob::RealVectorStateSpace> space;
  ob::SpaceInformationPtr si;
  std::shared_ptr<og::RRTConnect> planner;
};

struct RrtConnectPlanner::Impl {
  RrtConnectSettings settings;
  StateValidityFn validity;
  MotionCertificateFn certificate;  // null: plain discrete checks
  PlanStats stats;
  std::vector<double> direction;
  Eigen::VectorXd lower, upper;
  Tier coarse;  // edges checked at motion_check_resolution_rad
  Tier fine;    // fallback, edges checked at path_check_resolution_rad
  std::atomic<long> samples{0};
  std::uint_fast32_t current_seed = 0;
  Eigen::VectorXd scratch;

  bool in_limits(const Eigen::VectorXd& q) const {
    return (q.array() >= lower.array()).all() && (q.array() <= upper.array()).all();
  }
};

RrtConnectPlanner::RrtConnectPlanner(const Eigen::VectorXd& lower_limits, const Eigen::VectorXd& upper_limits,
                                     StateValidityFn validity, RrtConnectSettings settings,
                                     MotionCertificateFn certificate)
    : impl_(std::make_unique<Impl>()) {
  quiet_ompl_log();
  const int dof = static_cast<int>(lower_limits.size());
  if (dof <= 0 || upper_limits.size() != dof)
    throw InvalidInput("RrtConnectPlanner: limits must be non-empty and of equal size (lower " +
                       std::to_string(lower_limits.size()) + ", upper " + std::to_string(upper_limits.size()) + ")");
  for (int j = 0; j < dof; ++j)
    if (!std::isfinite(lower_limits[j]) || !std::isfinite(upper_limits[j]) || !(lower_limits[j] < upper_limits[j]))
      throw InvalidInput("RrtConnectPlanner: joint " + std::to_string(j) + " limits [" +
                         std::to_string(lower_limits[j]) + ", " + std::to_string(upper_limits[j]) +
                         "] are not a finite, non-empty interval");
  if (!validity) throw InvalidInput("RrtConnectPlanner: the validity function is empty");
  settings.validate();

  Impl& p = *impl_;
  p.settings = settings;
  p.validity = std::move(validity);
  if (settings.certified_edges) p.certificate = std::move(certificate);
  p.direction.resize(dof);
  p.lower = lower_limits;
  p.upper = upper_limits;
  p.scratch.resize(dof);
  Impl* raw = impl_.get();
  auto make_tier = [&](double resolution_rad) {
    Tier tier;
    tier.space = std::make_shared<ob::RealVectorStateSpace>(dof);
    ob::RealVectorBounds bounds(dof);
    for (int j = 0; j < dof; ++j) {
      bounds.setLow(j, lower_limits[j]);
      bounds.setHigh(j, upper_limits[j]);
    }
    tier.space->setBounds(bounds);
    tier.space->setStateSamplerAllocator([raw](const ob::StateSpace* space) -> ob::StateSamplerPtr {
      return std::make_shared<CountingSampler>(space, raw->current_seed, &raw->samples);
    });
    tier.si = std::make_shared<ob::SpaceInformation>(tier.space);
    tier.si->setStateValidityChecker(std::make_shared<CallbackValidityChecker>(tier.si, &raw->validity));
    // OMPL's resolution is a fraction of the space's extent; ours is in radians.
    tier.si->setStateValidityCheckingResolution(std::min(0.5, resolution_rad / tier.space->getMaximumExtent()));
    if (raw->certificate)
      tier.si->setMotionValidator(std::make_shared<CertifiedMotionValidator>(tier.si.get(), &raw->certificate, dof));
    tier.si->setup();
    tier.planner = std::make_shared<og::RRTConnect>(tier.si);
    current_dimension = static_cast<unsigned>(dof);  // read by ScanThenGnat's constructor
    tier.planner->setNearestNeighbors<ScanThenGnat>();
    if (settings.range_rad > 0.0) tier.planner->setRange(settings.range_rad);
    return tier;
  };
  p.coarse = make_tier(settings.motion_check_resolution_rad);
  p.fine = make_tier(std::min(settings.motion_check_resolution_rad, settings.path_check_resolution_rad));
}

void RrtConnectSettings::validate(const std::string& prefix) const {
  auto bad = [&](const char* field, double value, const char* want) {
    common::bad_setting(prefix, field, value, want);
  };
  if (max_iterations < 1 || max_iterations > kMaxIterations)
    bad("max_iterations", max_iterations, "an integer in [1, 100000000]");
  if (!(time_limit_s > 0.0)) bad("time_limit_s", time_limit_s, "> 0 s (inf: no cap)");
  if (!(range_rad == 0.0 || (range_rad >= kMinResolutionRad && range_rad <= 100.0)))
    bad("range_rad", range_rad, "0 (OMPL's default) or in [1e-4, 100] rad");
  if (!(motion_check_resolution_rad >= kMinResolutionRad && motion_check_resolution_rad <= 1.0))
    bad("motion_check_resolution_rad", motion_check_resolution_rad, "in [1e-4, 1] rad");
  if (!(path_check_resolution_rad >= kMinResolutionRad && path_check_resolution_rad <= 1.0))
    bad("path_check_resolution_rad", path_check_resolution_rad, "in [1e-4, 1] rad");
}

RrtConnectPlanner::~RrtConnectPlanner() = default;

const RrtConnectSettings& RrtConnectPlanner::settings() const { return impl_->settings; }
int RrtConnectPlanner::dof() const { return static_cast<int>(impl_->lower.size()); }

bool RrtConnectPlanner::segment_valid(const Eigen::VectorXd& a, const Eigen::VectorXd& b, double resolution_rad) {
  Impl& p = *impl_;
  const double length = (b - a).norm();
  // In double first: a tiny resolution must not wrap the count (the settings' range keeps it far below).
  const double count = std::ceil(length / resolution_rad);
  if (!(resolution_rad > 0.0) || !std::isfinite(count) || count > 1e8)
    throw InvalidInput("segment_valid: " + std::to_string(length) + " rad at a resolution of " +
                       std::to_string(resolution_rad) + " rad needs more than 1e8 checks");
  const int segments = std::max(1, static_cast<int>(count));
  if (p.certificate) {
    // The same states, in the same order; each judged state's certificate skips the states it covers.
    const Eigen::VectorXd direction = b - a;
    for (int k = 0; k <= segments;) {
      const double s = static_cast<double>(k) / segments;
      p.scratch = a + s * (b - a);
      double tau;
      if (interrupted()) return false;
      {
        if (current_stats) ++current_stats->certificate_queries;
        ScopedTimer timer(collision_sink());
        tau = p.certificate(p.scratch.data(), direction.data());
      }
      if (tau < 0) return false;
      const double skip = std::floor(tau * segments);
      const int next = skip >= segments ? segments + 1 : k + static_cast<int>(skip) + 1;
      if (current_stats) current_stats->certified_states += std::min(next, segments + 1) - k - 1;
      k = next;
    }
    return true;
  }
  for (int k = 0; k <= segments; ++k) {
    const double s = static_cast<double>(k) / segments;
    p.scratch = a + s * (b - a);
    if (interrupted()) return false;
    if (current_stats) ++current_stats->validity_queries;
    ScopedTimer timer(collision_sink());
    if (!p.validity(p.scratch.data())) return false;
  }
  return true;
}

PlanResult RrtConnectPlanner::plan(const Eigen::VectorXd& start, const Eigen::VectorXd& goal, std::uint64_t seed,
                                   const Interrupt* interrupt) {
  Impl& p = *impl_;
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = thread_cpu_s();
  auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  const int n = dof();
  if (start.size() != n || goal.size() != n)
    throw InvalidInput("RrtConnectPlanner::plan: start/goal must have " + std::to_string(n) + " entries, got " +
                       std::to_string(start.size()) + "/" + std::to_string(goal.size()));
  if (!start.allFinite() || !goal.allFinite())
    throw InvalidInput("RrtConnectPlanner::plan: start/goal has a non-finite entry");

  PlanResult result;
  struct StatsScope {  // routes this plan()'s counters to result.stats, on every way out
    StatsScope(PlanStats* stats, bool profile) {
      current_stats = stats;
      current_profile = profile;
    }
    ~StatsScope() {
      current_stats = nullptr;
      current_profile = false;
    }
  } stats_scope(&result.stats, p.settings.profile);
  struct InterruptScope {  // routes the caller's Interrupt to this thread's edge checks, on every way out
    explicit InterruptScope(const Interrupt* interrupt) {
      current_interrupt = interrupt;
      current_interrupt_fired = false;
      current_interrupt_polls = 0;
    }
    ~InterruptScope() {
      current_interrupt = nullptr;
      current_interrupt_fired = false;
    }
  } interrupt_scope(interrupt);
  struct MemoScope {  // this plan()'s memo of valid states, on this thread, on every way out
    MemoScope(ValidStateMemo* memo, int dof) {
      if (memo == nullptr) return;
      memo->reset(dof);
      current_memo = memo;
    }
    ~MemoScope() { current_memo = nullptr; }
  } memo_scope(p.settings.remember_valid_states ? &thread_memo : nullptr, n);
  // A fired interrupt leaves no verdict: a stop request is kInterrupted, a passed deadline kTimeout.
  auto interrupted_result = [&]() -> PlanResult& {
    result.status = interrupt->stop_requested() ? PlanStatus::kInterrupted : PlanStatus::kTimeout;
    result.path.clear();
    result.time_s = elapsed();
    result.cpu_time_s = thread_cpu_s() - cpu0;
    return result;
  };
  if (interrupt != nullptr && interrupt->requested()) {
    current_interrupt_fired = true;
    return interrupted_result();
  }
  auto record_trees = [&](og::RRTConnect& planner) {
    if (!p.settings.profile && !p.settings.keep_trees) return;
    ob::PlannerData data(planner.getSpaceInformation());
    planner.getPlannerData(data);
    result.stats.start_tree = result.stats.goal_tree = 0;
    for (unsigned i = 0; i < data.numVertices(); ++i)
      (data.getVertex(i).getTag() == 1 ? result.stats.start_tree : result.stats.goal_tree) += 1;
    if (!p.settings.keep_trees) return;
    const unsigned count = data.numVertices();
    result.tree_states.assign(count, Eigen::VectorXd());
    result.tree_parent.assign(count, -1);
    result.tree_tag.assign(count, 0);
    std::vector<unsigned> children;
    for (unsigned i = 0; i < count; ++i) {
      const ob::PlannerDataVertex& v = data.getVertex(i);
      const double* values = v.getState()->as<ob::RealVectorStateSpace::StateType>()->values;
      result.tree_states[i] = Eigen::Map<const Eigen::VectorXd>(values, n);
      result.tree_tag[i] = v.getTag();
    }
    // OMPL's RRTConnect::getPlannerData adds start-tree edges parent -> child and goal-tree edges
    // child -> parent (and, when solved, one edge joining the trees, which is no parent link).
    for (unsigned i = 0; i < count; ++i) {
      children.clear();
      data.getEdges(i, children);
      for (unsigned c : children) {
        if (result.tree_tag[c] != result.tree_tag[i]) continue;
        if (result.tree_tag[i] == 1)
          result.tree_parent[c] = static_cast<int>(i);
        else
          result.tree_parent[i] = static_cast<int>(c);
      }
    }
  };
  // Start and goal first: OMPL's goal sampling loops on an invalid goal for as long as the budget
  // lasts (with sleeps), and a budget cut-off is not a clear failure.
  if (!p.in_limits(start) || !p.validity(start.data())) {
    result.status = PlanStatus::kInvalidStart;
    result.time_s = elapsed();
    result.cpu_time_s = thread_cpu_s() - cpu0;
    return result;
  }
  if (!p.in_limits(goal) || !p.validity(goal.data())) {
    result.status = PlanStatus::kInvalidGoal;
    result.time_s = elapsed();
    result.cpu_time_s = thread_cpu_s() - cpu0;
    return result;
  }

  const long budget = p.settings.max_iterations;
  std::atomic<long>* samples = &p.samples;
  p.samples.store(0);
  const ob::PlannerTerminationCondition by_iterations([samples, budget] { return samples->load() >= budget; });
  // (a deadline of 1e10 s or more overflows OMPL's clock arithmetic: a huge or infinite cap means none)
  const ob::PlannerTerminationCondition by_budget =
      p.settings.time_limit_s >= RrtConnectSettings::kNoTimeLimit
          ? by_iterations
          : ob::plannerOrTerminationCondition(by_iterations,
                                              ob::timedPlannerTerminationCondition(p.settings.time_limit_s));
  // The caller's interrupt, polled once per iteration (evaluated on this thread: no period).
  const ob::PlannerTerminationCondition ptc =
      interrupt == nullptr ? by_budget
                           : ob::plannerOrTerminationCondition(by_budget, ob::PlannerTerminationCondition([interrupt] {
                                                                 if (!current_interrupt_fired && interrupt->requested())
                                                                   current_interrupt_fired = true;
                                                                 return current_interrupt_fired;
                                                               }));

  // Plan with coarse edge checks; a path that then fails the fine re-validation is not a failure yet:
  // the rest of the budget goes to a planner whose edges are checked at the fine resolution.
  bool last_path_rejected = false;  // the last solve found a path that failed the fine re-validation
  for (int attempt = 0; attempt < 2; ++attempt) {
    Tier& tier = attempt == 0 ? p.coarse : p.fine;
    if (samples->load() >= budget) break;
    tier.planner->clear();  // drops trees and sampler; solve() allocates a fresh sampler, seeded below
    p.current_seed = common::fold_seed32(seed + static_cast<std::uint64_t>(attempt) * 0x632BE59BD9B4E019ull);
    auto pdef = std::make_shared<ob::ProblemDefinition>(tier.si);
    ob::ScopedState<ob::RealVectorStateSpace> s(tier.space), g(tier.space);
    for (int j = 0; j < n; ++j) {
      s[j] = start[j];
      g[j] = goal[j];
    }
    pdef->setStartAndGoalStates(s, g);
    tier.planner->setProblemDefinition(pdef);
    if (!tier.planner->isSetup()) tier.planner->setup();
    const ob::PlannerStatus status = tier.planner->solve(ptc);
    result.iterations = static_cast<int>(samples->load());
    record_trees(*tier.planner);
    if (status != ob::PlannerStatus::EXACT_SOLUTION || !pdef->hasExactSolution()) {
      tier.planner->clear();
      last_path_rejected = false;
      break;
    }
    auto path = std::static_pointer_cast<og::PathGeometric>(pdef->getSolutionPath());
    std::vector<Eigen::VectorXd> waypoints;
    waypoints.reserve(path->getStateCount());
    for (std::size_t i = 0; i < path->getStateCount(); ++i) {
      const double* values = path->getState(i)->as<ob::RealVectorStateSpace::StateType>()->values;
      waypoints.emplace_back(Eigen::Map<const Eigen::VectorXd>(values, n));
    }
    tier.planner->clear();
    bool valid = (waypoints.front() - start).norm() < 1e-9 && (waypoints.back() - goal).norm() < 1e-9;
    for (std::size_t i = 0; valid && i + 1 < waypoints.size(); ++i)
      valid = segment_valid(waypoints[i], waypoints[i + 1], p.settings.path_check_resolution_rad);
    if (!valid) {
      last_path_rejected = true;
      ++result.rejected_paths;
      continue;
    }
    result.path = std::move(waypoints);
    result.status = PlanStatus::kSolved;
    if (p.settings.simplify) {
      // Greedy, deterministic shortcutting (OMPL's PathSimplifier draws from the global RNG): from each
      // kept waypoint jump to the farthest later one reachable by a straight, finely valid segment.
      std::vector<Eigen::VectorXd> shortcut{result.path.front()};
      std::size_t i = 0;
      while (i + 1 < result.path.size()) {
        std::size_t j = result.path.size() - 1;
        while (j > i + 1 && !segment_valid(result.path[i], result.path[j], p.settings.path_check_resolution_rad)) --j;
        shortcut.push_back(result.path[j]);
        i = j;
      }
      result.path = std::move(shortcut);
    }
    if (current_interrupt_fired) return interrupted_result();
    result.time_s = elapsed();
    result.cpu_time_s = thread_cpu_s() - cpu0;
    return result;
  }
  if (current_interrupt_fired) return interrupted_result();
  if (last_path_rejected)
    result.status = PlanStatus::kInvalidPath;
  else
    result.status = result.iterations >= budget ? PlanStatus::kBudgetExhausted : PlanStatus::kTimeout;
  result.time_s = elapsed();
  result.cpu_time_s = thread_cpu_s() - cpu0;
  return result;
}

}  // namespace mofeas::planning
