// SPDX-License-Identifier: Apache-2.0
#include "shard_probe.hpp"

#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <filesystem>

namespace mofeas::apps {

namespace fs = std::filesystem;

Probe probe_shard(const std::string& path, const std::function<bool(const io::Shard&)>& done, double timeout_s,
                  const std::atomic<bool>& stop) {
  int pipe_fds[2];
  if (::pipe(pipe_fds) != 0) return {};  // cannot isolate: the parent reads in-process
  const pid_t child = ::fork();
  if (child < 0) {
    ::close(pipe_fds[0]);
    ::close(pipe_fds[1]);
    return {};
  }
  if (child == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // never outlive the run (e.g. a parent killed by a timeout)
    ::close(pipe_fds[0]);
    auto say = [&](const std::string& text) {
      const ssize_t written = ::write(pipe_fds[1], text.data(), text.size());
      (void)written;
    };
    int code = 0;
    try {
      const io::Shard shard = io::read_shard(path);
      say("\n");  // the shard itself is fine; what follows concerns the label file
      code = done(shard) ? 0 : 10;
    } catch (const std::exception& e) {
      say(e.what());
      code = 1;
    }
    ::close(pipe_fds[1]);
    _exit(code);
  }
  ::close(pipe_fds[1]);
  // libhdf5 can also loop forever on a corrupt file: the probe gets `timeout_s`, then it is killed.
  std::string message;
  char buffer[4096];
  bool timed_out = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  bool stopped = false;
  for (;;) {
    const auto left_ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
    if (stop.load()) {  // a signal: do not wait out a slow probe
      stopped = true;
      break;
    }
    if (left_ms <= 0) {
      timed_out = true;
      break;
    }
    pollfd watch{pipe_fds[0], POLLIN, 0};
    const int ready = ::poll(&watch, 1, static_cast<int>(std::min<long long>(left_ms, 1000)));
    if (ready < 0 && errno != EINTR) break;
    if (ready <= 0) continue;
    const ssize_t n = ::read(pipe_fds[0], buffer, sizeof buffer);
    if (n > 0) {
      message.append(buffer, static_cast<std::size_t>(n));
    } else if (n == 0 || errno != EINTR) {
      break;  // end of file: the child is done
    }
  }
  ::close(pipe_fds[0]);
  if (timed_out || stopped) ::kill(child, SIGKILL);
  int status = 0;
  while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  if (stopped) return {Probe::kTodo, ""};  // the caller sees the stop before labelling anything
  const bool shard_ok = !message.empty() && message[0] == '\n';
  if (timed_out) {
    if (shard_ok) return {Probe::kTodo, ""};  // hung on the old label file: relabel
    return {Probe::kCorrupt, path + ": the HDF5 library did not finish reading it within " +
                                 std::to_string(static_cast<int>(timeout_s)) + " s: corrupt file"};
  }
  if (WIFSIGNALED(status)) {
    if (shard_ok) return {Probe::kTodo, ""};  // died on the old label file: relabel
    return {Probe::kCorrupt, path + ": the HDF5 library crashed reading it (signal " +
                                 std::to_string(WTERMSIG(status)) + "): corrupt file"};
  }
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 1;
  if (code == 0) return {Probe::kDone, ""};
  if (code == 10) return {Probe::kTodo, ""};
  return {Probe::kCorrupt, message.empty() ? path + ": unreadable" : message};
}

// Removes temporary files a killed run left for this shard (`<file>.tmp-<pid>` of a dead pid).
void remove_stale_temporaries(const std::string& final_path) {
  const fs::path target(final_path);
  std::error_code ec;
  const std::string prefix = target.filename().string() + ".tmp-";
  for (const auto& entry : fs::directory_iterator(target.parent_path().empty() ? "." : target.parent_path(), ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(prefix, 0) != 0) continue;
    const std::string pid_text = name.substr(prefix.size());
    if (pid_text.empty() || pid_text.find_first_not_of("0123456789") != std::string::npos) continue;
    const long pid = std::stol(pid_text);
    if (pid > 0 && ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) fs::remove(entry.path(), ec);
  }
}

}  // namespace mofeas::apps
