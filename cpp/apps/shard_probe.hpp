// SPDX-License-Identifier: Apache-2.0
// mofeas-label's corrupt-shard probe and its clean-up of temporaries a killed run left.
#pragma once

#include <atomic>
#include <functional>
#include <string>

#include "mofeas/io/shard_io.hpp"

namespace mofeas::apps {

/// What a shard needs: labelling (kTodo), nothing (kDone: its output exists and matches), or to be skipped
/// as corrupt (kCorrupt, with the message naming the file and why).
struct Probe {
  enum Kind { kTodo, kDone, kCorrupt } kind = kTodo;
  std::string message;
};

/// libhdf5 can crash (not just fail) on some corrupt files, e.g. a damaged global-heap reference under a
/// variable-length string, and can loop forever on others. So the shard `path` is read and validated
/// (io::read_shard) in a forked child, which then asks `done(shard)` whether its output already matches
/// (reading the old output there too). A child killed by a signal, or still reading after `timeout_s`, marks
/// the shard corrupt, or, when it died on the old output, the shard as to do; the run itself never goes
/// down. `stop` (a signal) ends the wait at once (kTodo: the caller sees the stop). Call it with no other
/// threads running (fork). If the child cannot be started, returns kTodo: the caller reads in-process.
Probe probe_shard(const std::string& path, const std::function<bool(const io::Shard&)>& done, double timeout_s,
                  const std::atomic<bool>& stop);

/// Removes the temporary files (`<final_path>.tmp-<pid>`) that a killed run, a pid no longer alive, left.
void remove_stale_temporaries(const std::string& final_path);

}  // namespace mofeas::apps
