// SPDX-License-Identifier: Apache-2.0
// mofeas-label: labels HDF5 shards with the four-stage RRT-Connect oracle.
//
//   mofeas-label shards/*.h5 --out labels/ --threads N --seed S --max-iterations 10000
//   mofeas-label shards/*.h5 --out cascade/ --cascade graspfc_nnet.ts --mode both --k 1
//
// With --cascade (builds with libtorch only) each scene's grasps are scored by the exported classifier
// and verified by the labeller in the mode's order until --k are feasible; results go to
// <stem>.cascade.h5 (docs/shard-format.md) with the same progress, resume and atomic-write rules.
//
// Exit codes: 0 all shards labelled (or already done); 1 error (robot assets, output directory);
// 3 at least one shard was corrupt, truncated or schema-mismatched (reported by name, skipped), or the
// --cascade model does not load (named; nothing labelled);
// 128 + signal number after SIGINT/SIGTERM, within milliseconds (grasps in flight abandoned, their shard
// left unfinished for the resume; finished shards kept).
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <system_error>
#include <thread>

#include "mofeas/collision/checker.hpp"
#include "mofeas/common/error.hpp"
#include "mofeas/io/shard_io.hpp"
#include "mofeas/labelling/batch.hpp"
#include "mofeas/labelling/labeller.hpp"
#include "mofeas/labelling/shard_input.hpp"
#include "mofeas/robot/assets.hpp"
#include "run_report.hpp"
#include "shard_probe.hpp"
#ifdef MOFEAS_HAVE_TORCH
#include "mofeas/cascade/cascade.hpp"
#endif

namespace {

namespace fs = std::filesystem;
using namespace mofeas;

constexpr int kExitError = 1;
constexpr int kExitUsage = 2;     // a flag's value outside its range (named), before any work
constexpr int kExitBadInput = 3;  // a malformed or missing input file: a corrupt shard (skipped) or a model

std::atomic<int> g_signal{0};
std::atomic<bool> g_stop{false};

extern "C" void on_signal(int signo) {
  if (g_signal.exchange(signo) != 0) _exit(128 + signo);  // second signal: leave now
  g_stop.store(true);
}

void install_signal_handlers() {
  struct sigaction action{};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

}  // namespace

int main(int argc, char** argv) {
  // First of all: a signal during start-up (asset or model loading) is a stop too, never a lost one.
  install_signal_handlers();
  io::prepare_hdf5();  // before any HDF5 use (see there)
  CLI::App app{"mofeas-label: label grasp shards with RRT-Connect (IK, pre-grasp IK, path, approach)"};
  std::string robot_from;
  try {
    robot_from = robot::asset_dir();
  } catch (const std::exception& e) {
    robot_from = std::string("not found: ") + e.what();
  }
  app.set_version_flag("--version",
                       std::string("mofeas-label ") + MOFEAS_VERSION + " (Panda assets: " + robot_from + ")");
  app.option_defaults()->always_capture_default();  // --help shows every option's default
  std::vector<std::string> shard_paths;
  std::string out_dir, asset_dir;
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::uint64_t seed = 0;
  bool trajectories = false, quiet = false, no_table = false;
  double probe_timeout_s = 60.0;
  labelling::LabelSettings settings;
  app.add_option("shards", shard_paths, "input shard files (.h5)")->required();
  app.add_option("--out", out_dir, "output directory for <stem>.labels.h5 and <stem>.timings.h5")->required();
  app.add_option("--threads", threads, "worker threads (one planner + collision checker each), in [1, 4 x cores]")
      ->capture_default_str();
  bool no_out_lock = false;
  app.add_flag("--no-out-lock", no_out_lock,
               "do not take --out's lock (.mofeas-label.lock): for a caller that holds it and gives each worker its "
               "own shards, as `mofeas label --ray` does (default: off)");
  bool wait_for_lock = false;
  app.add_flag("--wait", wait_for_lock,
               "if another run holds --out's lock, wait for it to finish instead of exiting 1 (SIGINT/SIGTERM still "
               "stop) (default: off)");
  std::string seed_text = "0";
  app.add_option("--seed", seed_text,
                 "run seed in [0, 2^64); per-grasp seeds derive from (seed, shard, scene, grasp index)")
      ->capture_default_str();
  app.add_option("--max-iterations", settings.planner.max_iterations, "RRT-Connect iteration budget, in [1, 1e8]")
      ->capture_default_str();
  app.add_option(
      "--time-limit-s", settings.planner.time_limit_s,
      "wall-clock safety cap per grasp, all four stages (s; a capped grasp is infeasible, counted in the summary)");
  app.add_option("--range-rad", settings.planner.range_rad, "RRT-Connect range (rad, 0: OMPL default)");
  app.add_option("--motion-check-resolution-rad", settings.planner.motion_check_resolution_rad,
                 "edge collision-check spacing while planning (rad)");
  app.add_option("--path-check-resolution-rad", settings.planner.path_check_resolution_rad,
                 "spacing of the final path re-validation (rad)");
  std::string target_exclusion = "jaw";
  app.add_option("--target-exclusion", target_exclusion,
                 "how a grasp's own target is kept out of its obstacles: jaw (default: the jaw region is removed, "
                 "the rest of the target judged as points with --target-clearance-m) or ball (the paper's "
                 "--epsilon-m ball, every point)")
      ->check(CLI::IsMember({"jaw", "ball"}));
  app.add_option("--epsilon-m", settings.epsilon_m,
                 "ball rule: radius around the grasp point removed from the obstacles (m)");
  app.add_option("--target-clearance-m", settings.target_clearance_m,
                 "jaw rule: a link within this distance of a target point touches it (m, 0..0.05)")
      ->check(CLI::Range(0.0, 0.05));
  std::string exact_test = "leaves";
  app.add_option("--exact-test", exact_test,
                 "exact link-vs-octree test: 'leaves' (FCL's leaf test on the leaves near the link's cover) or "
                 "'traversal' (FCL's traversal from the root); the labels are the same")
      ->check(CLI::IsMember({"leaves", "traversal"}))
      ->capture_default_str();
  app.add_flag("--certified-edges", settings.planner.certified_edges,
               "skip the edge states a checked state's clearance certificate covers (same labels; docs/labeller.md) "
               "(default: off)");
  app.add_option("--scene-resolution-m", settings.scene_resolution_m, "OctoMap voxel size (m)");
  app.add_option("--scene-distance-field-margin-m", settings.scene_distance_field_margin_m,
                 "padding of the checker's distance field (m; speed only, not verdicts)");
  app.add_option("--pregrasp-standoff-m", settings.pregrasp_standoff_m, "pre-grasp standoff (m)");
  app.add_option("--approach-steps", settings.approach_steps, "approach poses, pre-grasp to grasp inclusive");
  app.add_option("--ik-candidates", settings.ik_candidates, "grasp IK solutions tried");
  app.add_flag("--trajectories", trajectories, "store home -> pre-grasp -> grasp joint trajectories (default: off)");
  app.add_flag("--no-table", no_table, "ignore the shards' table planes (default: off)");
  app.add_option("--asset-dir", asset_dir,
                 "the folder holding panda_description/, as MOFEAS_ASSET_DIR (default: MOFEAS_ASSET_DIR, else the "
                 "installed package's)");
  app.add_flag("--quiet", quiet, "no progress line (default: off)");
  app.add_option("--probe-timeout", probe_timeout_s,
                 "seconds allowed to read and validate one shard before it is reported corrupt (libhdf5 can hang on "
                 "corrupt files)")
      ->check(CLI::Range(0.1, 86400.0))
      ->capture_default_str();
  std::string cascade_model, cascade_mode = "both";
  std::optional<double> cascade_tau;
  int cascade_k = 1, cascade_batch = 64;
  app.add_option("--cascade", cascade_model,
                 "exported classifier (mofeas export): score, then verify in --mode order until --k feasible (default: "
                 "not given: label every grasp)");
  app.add_option("--mode", cascade_mode, "cascade mode: prefilter, rank or both")
      ->check(CLI::IsMember({"prefilter", "rank", "both"}));
  app.add_option("--threshold", cascade_tau, "cascade pre-filter logit threshold (default: the model's)");
  app.add_option("--k", cascade_k, "cascade: feasible grasps wanted per scene (0: verify every retained one)")
      ->check(CLI::Range(0, 1000000));
  app.add_option("--batch-size", cascade_batch, "cascade: grasps per classifier call (CascadeSettings::kMaxBatchSize)")
      ->check(CLI::Range(1, 65536));
  // The old spellings of the renamed options (flags follow the settings' field names): hidden aliases.
  const std::pair<const char*, const char*> kOldNames[] = {
      {"--time-limit", "--time-limit-s"},
      {"--range", "--range-rad"},
      {"--motion-resolution", "--motion-check-resolution-rad"},
      {"--path-resolution", "--path-check-resolution-rad"},
      {"--epsilon", "--epsilon-m"},
      {"--target-clearance", "--target-clearance-m"},
      {"--resolution", "--scene-resolution-m"},
      {"--distance-field-margin", "--scene-distance-field-margin-m"},
      {"--standoff", "--pregrasp-standoff-m"},
      {"--tau", "--threshold"},
  };
  for (const auto& [old_name, new_name] : kOldNames) {
    CLI::Option* target = app.get_option(new_name);
    app.add_option_function<std::string>(
           old_name, [target](const std::string& value) { target->add_result(value); },
           std::string("the old name of ") + new_name)
        ->trigger_on_parse()  // hand the value over before the renamed option's own callback runs
        ->group("");          // hidden
  }
  // The option table as JSON (name, whether it takes a value, default, help), for `mofeas label`, which
  // offers exactly these options with these defaults by reading them from here: one home.
  app.add_flag_callback(
         "--options-json",
         [&app] {
           nlohmann::json table = nlohmann::json::array();
           for (const CLI::Option* o : app.get_options()) {
             // the long name (get_name() is empty for a hidden option)
             const std::string name = o->get_lnames().empty() ? o->get_name(false, true) : "--" + o->get_lnames()[0];
             if (name.rfind("--", 0) != 0 || name == "--help" || name == "--version" || name == "--options-json")
               continue;
             table.push_back({{"name", name},
                              {"takes_value", o->get_items_expected_max() != 0},
                              {"required", o->get_required()},
                              {"default", o->get_default_str()},
                              {"help", o->get_description()},
                              {"hidden", o->get_group().empty()}});
           }
           std::printf("%s\n", table.dump().c_str());
           throw CLI::Success();
         },
         "print the option table as JSON and exit (for `mofeas label`)")
      ->trigger_on_parse()
      ->group("");  // not listed in --help
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // CLI11 prints the message (or --help); a bad command line is a usage error, exit 2, whatever CLI11's
    // own code for its kind of error.
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitUsage;
  }
  const bool cascade_mode_on = !cascade_model.empty();
  settings.keep_trajectory = trajectories;
  settings.target_exclusion = labelling::target_exclusion_from_string(target_exclusion);
  settings.leaf_test = exact_test == "leaves";
  settings.use_table_plane = !no_table;

  // Integers CLI11 would wrap or accept: checked here, named, before any work.
  {
    const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
    if (threads < 1 || threads > static_cast<int>(4 * cores)) {
      std::fprintf(stderr, "mofeas-label: --threads %d: must be in [1, %u] (4 x the %u cores)\n", threads, 4 * cores,
                   cores);
      return kExitUsage;
    }
    errno = 0;
    char* end = nullptr;
    const unsigned long long parsed = std::strtoull(seed_text.c_str(), &end, 10);
    if (seed_text.empty() || seed_text.find_first_not_of("0123456789") != std::string::npos || errno == ERANGE ||
        *end != '\0') {
      std::fprintf(stderr, "mofeas-label: --seed %s: must be an integer in [0, 18446744073709551615]\n",
                   seed_text.c_str());
      return kExitUsage;
    }
    seed = static_cast<std::uint64_t>(parsed);
  }
  try {
    settings.validate();
  } catch (const InvalidInput& e) {
    // Name the flag that set the field.
    static const std::pair<const char*, const char*> flags[] = {
        {"planner.max_iterations", "--max-iterations"},
        {"planner.time_limit_s", "--time-limit-s"},
        {"planner.range_rad", "--range-rad"},
        {"planner.motion_check_resolution_rad", "--motion-check-resolution-rad"},
        {"planner.path_check_resolution_rad", "--path-check-resolution-rad"},
        {"epsilon_m", "--epsilon-m"},
        {"target_clearance_m", "--target-clearance-m"},
        {"scene_resolution_m", "--scene-resolution-m"},
        {"scene_distance_field_margin_m", "--scene-distance-field-margin-m"},
        {"pregrasp_standoff_m", "--pregrasp-standoff-m"},
        {"approach_steps", "--approach-steps"},
        {"ik_candidates", "--ik-candidates"}};
    const std::string what = e.what();
    std::string flag;
    for (const auto& [field, name] : flags)
      if (what.find(std::string("LabelSettings.") + field + " ") != std::string::npos) flag = std::string(name) + ": ";
    std::fprintf(stderr, "mofeas-label: %s%s\n", flag.c_str(), e.what());
    return kExitUsage;
  }
  std::shared_ptr<const collision::RobotGeometry> geometry;
  try {
    if (!asset_dir.empty() && !fs::is_directory(fs::path(asset_dir) / "panda_description")) {
      const bool is_one = fs::exists(fs::path(asset_dir) / "urdf" / "panda.urdf");
      std::fprintf(stderr, "mofeas-label: --asset-dir %s: holds no panda_description/ folder%s\n", asset_dir.c_str(),
                   is_one ? " (it is one: pass its parent folder)" : "");
      return kExitUsage;
    }
    const std::string dir =
        asset_dir.empty() ? robot::panda_description_dir() : (fs::path(asset_dir) / "panda_description").string();
    auto model = std::make_shared<const robot::RobotModel>(robot::load_panda(dir));
    geometry = collision::RobotGeometry::build(model);
    fs::create_directories(out_dir);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mofeas-label: %s\n", e.what());
    return kExitError;
  }
  // --out must take a file before any grasp is labelled (a read-only or full folder is refused now, with
  // the reason, not after the first shard's work).
  {
    const std::string probe = (fs::path(out_dir) / (".mofeas-write-probe-" + std::to_string(::getpid()))).string();
    const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    const bool ok = fd >= 0 && ::write(fd, "x", 1) == 1 && ::fsync(fd) == 0;
    const int error = errno;
    if (fd >= 0) ::close(fd);
    ::unlink(probe.c_str());
    if (!ok) {
      std::fprintf(stderr, "mofeas-label: cannot write to --out %s: %s\n", out_dir.c_str(), std::strerror(error));
      return kExitError;
    }
  }
  // One run per output directory: a second one would redo the same shards and race for the files.
  // The lock is held until the process ends (the kernel drops it even on kill -9).
  const std::string lock_path = (fs::path(out_dir) / ".mofeas-label.lock").string();
  const int lock_fd = no_out_lock ? -2 : ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd == -1) {
    std::fprintf(stderr, "mofeas-label: cannot open %s: %s\n", lock_path.c_str(), std::strerror(errno));
    return kExitError;
  }
  if (lock_fd >= 0 && ::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
    // The holder wrote its pid into the lock file when it took it.
    char holder[32] = {0};
    const ssize_t n = ::pread(lock_fd, holder, sizeof holder - 1, 0);
    std::string pid = n > 0 ? std::string(holder, static_cast<std::size_t>(n)) : std::string();
    while (!pid.empty() && (pid.back() == '\n' || pid.back() == ' ')) pid.pop_back();
    const std::string who = pid.empty() ? std::string("another run") : "another run (pid " + pid + ")";
    if (!wait_for_lock) {
      std::fprintf(stderr,
                   "mofeas-label: %s is writing to %s (it holds %s); wait for it (--wait) or use another --out\n",
                   who.c_str(), out_dir.c_str(), lock_path.c_str());
      return kExitError;
    }
    std::fprintf(stderr, "mofeas-label: %s is writing to %s; waiting for it (--wait)\n", who.c_str(), out_dir.c_str());
    while (::flock(lock_fd, LOCK_EX) != 0) {  // a signal interrupts the wait (no SA_RESTART)
      if (errno != EINTR || g_stop.load()) {
        std::fprintf(stderr, "mofeas-label: stopped while waiting for %s\n", lock_path.c_str());
        return g_signal.load() ? 128 + g_signal.load() : kExitError;
      }
    }
  }
  if (lock_fd >= 0) {  // name this run in the lock for anyone refused by it
    const std::string pid = std::to_string(::getpid()) + "\n";
    if (::ftruncate(lock_fd, 0) != 0 || ::pwrite(lock_fd, pid.data(), pid.size(), 0) < 0) {
      // a diagnostic only: the lock itself is held
    }
  }
  std::string settings_json = settings.to_json();
#ifdef MOFEAS_HAVE_TORCH
  std::optional<cascade::Cascade> cascade_engine;
  cascade::CascadeStats cascade_totals;
  std::size_t scenes_unscored = 0;
  if (cascade_mode_on) {
    try {
      cascade::CascadeSettings cs;
      cs.mode = cascade::parse_mode(cascade_mode);
      cs.threshold = cascade_tau;
      cs.batch_size = cascade_batch;
      cs.label = settings;
      cs.seed = seed;
      // Workers score scenes in parallel; one torch thread each keeps the cores from being oversubscribed.
      cascade::Cascade::set_torch_threads(
          threads > 1 ? 1 : static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
      cascade_engine.emplace(cascade::Cascade::load(cascade_model, cs, geometry));
      // The header names the model by content, so a resumed run with another model redoes the shards.
      const nlohmann::json header = {{"cascade",
                                      {{"batch_size", cascade_batch},
                                       {"family", cascade_engine->info().family},
                                       {"k", cascade_k},
                                       {"mode", cascade_mode},
                                       {"model_sha256", io::sha256_file(cascade_model)},
                                       {"tau", cascade_engine->threshold()}}},
                                     {"labeller", nlohmann::json::parse(settings_json)}};
      settings_json = header.dump();
    } catch (const std::exception& e) {
      // A model that does not load is a bad input file (docs/cli.md), as in the Python commands.
      std::fprintf(stderr, "mofeas-label: --cascade %s: %s\n", cascade_model.c_str(), e.what());
      return kExitBadInput;
    }
  }
#else
  if (cascade_mode_on) {
    std::fprintf(stderr,
                 "mofeas-label: --cascade needs a build with libtorch (MOFEAS_WITH_TORCH=ON); this one has none: "
                 "reinstall with torch present (pip install torch==2.13.0 && pip install .)\n");
    return kExitError;
  }
#endif
  nlohmann::json link_names = nlohmann::json::array();
  for (const auto& link : geometry->model().links()) link_names.push_back(link.name);
  const std::string link_names_json = link_names.dump();
  auto header_of = [&](const io::Shard& shard, const std::string& sha256) {
    return io::LabelHeader{shard.name, sha256, seed, settings.planner.max_iterations, settings_json, link_names_json};
  };
  auto output_path = [&](const std::string& shard_name) {
    return cascade_mode_on ? io::cascade_path(out_dir, shard_name) : io::label_path(out_dir, shard_name);
  };
  // In the probe's child: does this shard's output exist and match this run's header?
  auto output_matches = [&](const io::Shard& shard) {
    const io::LabelHeader header = header_of(shard, io::sha256_file(shard.path));
    return cascade_mode_on ? io::cascade_file_matches(output_path(shard.name), shard, header)
                           : io::label_file_matches(output_path(shard.name), shard, header);
  };

  apps::Summary summary;
  const bool tty = isatty(STDERR_FILENO);
  for (std::size_t index = 0; index < shard_paths.size() && !g_stop.load(); ++index) {
    const std::string& path = shard_paths[index];
    const apps::Probe probe = apps::probe_shard(path, output_matches, probe_timeout_s, g_stop);
    if (g_stop.load()) break;
    if (probe.kind == apps::Probe::kCorrupt) {
      std::fprintf(stderr, "mofeas-label: corrupt shard %s, skipped: %s\n", path.c_str(), probe.message.c_str());
      ++summary.shards_corrupt;
      continue;
    }
    if (probe.kind == apps::Probe::kDone) {
      if (!quiet)
        std::fprintf(stderr, "mofeas-label: [%zu/%zu] %s: done already, skipped\n", index + 1, shard_paths.size(),
                     fs::path(path).filename().c_str());
      ++summary.shards_skipped;
      continue;
    }
    io::Shard shard;
    io::LabelHeader header;
    labelling::ShardInput input;
    try {
      shard = io::read_shard(path);
      header = header_of(shard, io::sha256_file(path));
      input = labelling::shard_input(shard, seed);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "mofeas-label: corrupt shard %s, skipped: %s\n", path.c_str(), e.what());
      ++summary.shards_corrupt;
      continue;
    }
    const std::string labels_file = output_path(shard.name);
    apps::remove_stale_temporaries(labels_file);
    apps::remove_stale_temporaries(io::timings_path(out_dir, shard.name));

    // Label, with a progress line on stderr.
    std::atomic<std::size_t> done{0};
    std::vector<std::vector<labelling::GraspLabel>> labels;
    std::vector<io::CascadeColumns> cascade_columns;
    std::vector<std::string> warnings;
    std::size_t unfinished = 0;
    std::string error, resource_error;
    double wall_s = 0.0;
    try {
      apps::Progress progress(index, shard_paths.size(), shard.name, shard.grasp_count(), done, tty, quiet);
      try {
#ifdef MOFEAS_HAVE_TORCH
        if (cascade_mode_on) {
          cascade::ScenesResult r = cascade_engine->verify_scenes(input, cascade_k, threads, {&g_stop, &done});
          labels = std::move(r.labels);
          cascade_columns = std::move(r.columns);
          warnings = std::move(r.warnings);
          unfinished = r.unfinished;
          cascade_totals.candidates += r.stats.candidates;
          cascade_totals.candidates_dropped += r.stats.candidates_dropped;
          cascade_totals.planner_calls += r.stats.planner_calls;
          cascade_totals.feasible_found += r.stats.feasible_found;
          cascade_totals.classifier_seconds += r.stats.classifier_seconds;
          cascade_totals.planner_seconds += r.stats.planner_seconds;
          scenes_unscored += r.scenes_unscored;
        } else
#endif
          labels = labelling::label_batch(geometry, input.scenes, input.seeds, settings, threads, {&g_stop, &done},
                                          &unfinished);
      } catch (const ResourceError& e) {
        resource_error = e.what();
      } catch (const std::exception& e) {
        error = e.what();
      }
      wall_s = progress.elapsed_s();
    } catch (const ResourceError& e) {  // the progress thread did not start
      std::fprintf(stderr, "mofeas-label: %s\n", e.what());
      return kExitError;
    }
    for (const std::string& w : warnings) std::fprintf(stderr, "mofeas-label: %s: %s\n", shard.name.c_str(), w.c_str());
    summary.labelling_wall_s += wall_s;
    if (!resource_error.empty()) {  // the machine, not the shard: stop, keeping every finished shard
      std::fprintf(stderr, "mofeas-label: %s: %s\n", shard.name.c_str(), resource_error.c_str());
      return kExitError;
    }
    if (!error.empty()) {
      std::fprintf(stderr, "mofeas-label: shard %s could not be labelled, skipped: %s\n", path.c_str(), error.c_str());
      ++summary.shards_corrupt;
      continue;
    }
    if (g_stop.load() && unfinished > 0) {
      std::fprintf(stderr, "mofeas-label: stopped; %s is unfinished and will be redone on resume\n",
                   shard.name.c_str());
      break;
    }

    try {
      const std::vector<io::SceneLabels> out = labelling::scene_labels(shard, labels, settings.keep_trajectory);
      if (cascade_mode_on) {
        io::write_cascade_file(labels_file, header, out, cascade_columns);
      } else {
        io::write_timings_file(io::timings_path(out_dir, shard.name), header, out);
        io::write_label_file(labels_file, header, out);  // last: its presence marks the shard done
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "mofeas-label: %s\n", e.what());
      return kExitError;
    }
    ++summary.shards_done;
    if (cascade_mode_on) {  // the summary counts verdicts only, not the grasps the cascade never verified
      std::vector<std::vector<labelling::GraspLabel>> verified(labels.size());
      for (std::size_t s = 0; s < labels.size(); ++s)
        for (std::size_t i = 0; i < labels[s].size(); ++i)
          if (cascade_columns[s].verified[i]) verified[s].push_back(labels[s][i]);
      summary.add(verified);
    } else {
      summary.add(labels);
    }
  }
  summary.print(threads);
#ifdef MOFEAS_HAVE_TORCH
  if (cascade_mode_on)
    std::fprintf(stderr,
                 "  cascade (%s, k = %d): %zu candidates, %zu dropped, %zu planner calls (%.1f s), %zu feasible found, "
                 "classifier %.1f s, %zu scenes unscored\n",
                 cascade_mode.c_str(), cascade_k, cascade_totals.candidates, cascade_totals.candidates_dropped,
                 cascade_totals.planner_calls, cascade_totals.planner_seconds, cascade_totals.feasible_found,
                 cascade_totals.classifier_seconds, scenes_unscored);
#endif
  std::fflush(stderr);
  if (g_signal.load() != 0) {
    std::fprintf(stderr, "mofeas-label: interrupted by signal %d\n", g_signal.load());
    return 128 + g_signal.load();
  }
  return summary.shards_corrupt > 0 ? kExitBadInput : 0;
}
