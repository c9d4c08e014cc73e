// The client side of the mesher: the cache, and the worker program that meshes with gmsh
// (mesher/gmsh_mesher.cpp), run in a child process for every mesh that is not cached.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <string_view>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include "layouts/errors.hpp"
#include "layouts/layouts.hpp"
#include "mesher/mesher.hpp"
#include "mesher/mesher_internal.hpp"

namespace cavsim {

namespace {

struct MeshWorker {
  std::string executable;  // the worker program (set by use_mesh_worker)
  double timeout_s = 300;
  std::string identity;    // a digest of the worker program: what makes the meshes
  int program_fd = -1;     // read-only descriptor of the program's in-memory copy
  std::string setting_error;  // a CAVSIM_MESH_TIMEOUT_S that is not a time: said at the first mesh
};
MeshWorker& mesh_worker() {
  static MeshWorker worker;
  return worker;
}

// The worker, its digest and in-memory copy made on first use: a command that meshes
// nothing runs even where the worker program is missing.
const MeshWorker& ready_worker() {
  static std::mutex mutex;
  std::lock_guard<std::mutex> lock(mutex);
  MeshWorker& worker = mesh_worker();
  if (!worker.setting_error.empty()) throw InputError(worker.setting_error);
  if (worker.program_fd >= 0) return worker;
  if (worker.executable.empty()) throw NumericalError("mesher: no mesh worker program (cavsim-mesh-worker beside this program could not be located)");
  // Another build of the worker may mesh the same request differently (gmsh follows its
  // heap): its digest is part of every cache key, so a stale mesh is never reused.
  std::ifstream program(worker.executable, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(program)), {});
  if (bytes.empty()) throw NumericalError("mesher: cannot read the mesh worker program " + worker.executable);
  // The worker runs from a copy in memory, never from `executable`: gmsh keeps the path of
  // its program (from /proc/self/exe) on the heap, and the same request was meshed
  // differently from /work/main/build and from /tmp/ci-clone/build. A memfd's path is the
  // same wherever cavsim is installed. The writable descriptor is closed once the copy is
  // written (exec refuses a file open for writing), a read-only one kept.
  const int copy = ::memfd_create("cavsim-mesh-worker", MFD_CLOEXEC);
  bool written = copy >= 0;
  for (size_t at = 0; written && at < bytes.size();) {
    const ssize_t n = ::write(copy, bytes.data() + at, bytes.size() - at);
    written = n > 0;
    at += written ? static_cast<size_t>(n) : 0;
  }
  if (written) {
    const int reader = ::open(("/proc/self/fd/" + std::to_string(copy)).c_str(), O_RDONLY | O_CLOEXEC);
    if (reader >= 0) worker.program_fd = ::fcntl(reader, F_DUPFD_CLOEXEC, 10);
    if (reader >= 0) ::close(reader);
  }
  if (copy >= 0) ::close(copy);
  if (worker.program_fd < 0) throw NumericalError("mesher: cannot make the in-memory copy of the mesh worker " + worker.executable);
  worker.identity = "worker " + hex_digest(bytes);
  return worker;
}

// Runs the worker on one request and waits for it, at most timeout_s. On success the
// worker has written base + ".bin" and base + ".msh" and nothing is returned; when gmsh
// crashed, what it said. attempt (1 or 2) goes into the worker's environment: gmsh follows
// its heap, which a variable of another length shifts, so a second attempt at a request
// that crashed gmsh meshes it on another (equally reproducible) path.
std::optional<std::string> mesh_in_worker(const std::string& request_text, const std::string& base, int attempt) {
  const MeshWorker& worker = ready_worker();
  int input[2], errors[2];
  if (::pipe2(input, O_CLOEXEC) != 0 || ::pipe2(errors, O_CLOEXEC) != 0) throw NumericalError("mesher: cannot create pipes for the mesh worker");
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, input[0], 0);
  posix_spawn_file_actions_adddup2(&actions, errors[1], 2);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  // The program runs from its in-memory copy (see ready_worker) through /proc/self/fd/3.
  // The dup2 onto 3 is the last action, and the copy's descriptor is above 9, so it never
  // meets itself (which would leave close-on-exec set).
  posix_spawn_file_actions_adddup2(&actions, worker.program_fd, 3);
  // A fixed argv too. The worker does not read the flag (a relic of the time when cavsim
  // itself could mesh); it stays because it sits on the worker's stack, and dropping it
  // would move every mesh.
  char exe[] = "/proc/self/fd/3", name[] = "cavsim-mesh-worker", flag[] = "--mesh-worker";
  char* argv[] = {name, flag, nullptr};
  // A fixed environment: the caller's variables sit on the worker's stack and in what the C
  // library copies at start-up, and gmsh's result was seen to change with their length.
  char tunables[] = "GLIBC_TUNABLES=glibc.malloc.hugetlb=1";
  std::string attempt_text = "CAVSIM_MESH_ATTEMPT=" + std::to_string(attempt);
  char* environment[] = {tunables, attempt > 1 ? attempt_text.data() : nullptr, nullptr};
  pid_t pid = 0;
  const int spawned = posix_spawn(&pid, exe, &actions, nullptr, argv, environment);
  posix_spawn_file_actions_destroy(&actions);
  ::close(input[0]);
  ::close(errors[1]);
  if (spawned != 0) {
    ::close(input[1]);
    ::close(errors[0]);
    throw NumericalError("mesher: cannot start the mesh worker " + worker.executable);
  }
  const std::string message = request_text + std::string(kWorkerSeparator) + base;
  for (size_t written = 0; written < message.size();) {
    const ssize_t n = ::write(input[1], message.data() + written, message.size() - written);
    if (n <= 0) break;  // the worker died: its status below says why
    written += static_cast<size_t>(n);
  }
  ::close(input[1]);
  ::fcntl(errors[0], F_SETFL, O_NONBLOCK);
  std::string stderr_text;
  const auto drain = [&] {
    char buffer[4096];
    for (ssize_t n; (n = ::read(errors[0], buffer, sizeof buffer)) > 0;) stderr_text.append(buffer, static_cast<size_t>(n));
  };
  const auto start = std::chrono::steady_clock::now();
  int status = 0;
  bool timed_out = false;
  for (;;) {
    drain();
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    if (done < 0 && errno != EINTR) break;
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() > worker.timeout_s) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      timed_out = true;
      break;
    }
    ::usleep(2000);
  }
  drain();
  ::close(errors[0]);
  while (!stderr_text.empty() && stderr_text.back() == '\n') stderr_text.pop_back();
  if (timed_out) {
    char limit[32];
    std::snprintf(limit, sizeof limit, "%g", worker.timeout_s);
    throw NumericalError("mesher: gmsh did not finish within " + std::string(limit) + " s and was stopped (time limit: CAVSIM_MESH_TIMEOUT_S)");
  }
  // Killed from outside (the out-of-memory killer, a user): not gmsh's doing, so no retry
  // (and no fallback mesh cached under this request).
  if (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
    throw NumericalError("mesher: the mesh worker was killed (signal 9; out of memory?)");
  if (WIFSIGNALED(status)) {
    // gmsh's last words (an assertion, an OCC exception) say more than the signal.
    const size_t line = stderr_text.find_last_of('\n');
    const std::string last = stderr_text.substr(line == std::string::npos ? 0 : line + 1, 300);
    return "gmsh crashed (signal " + std::to_string(WTERMSIG(status)) + ")" + (last.empty() ? "" : ": " + last);
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw NumericalError(stderr_text.empty() ? "mesher: the mesh worker failed (exit status " + std::to_string(WEXITSTATUS(status)) + ")" : stderr_text);
  return std::nullopt;
}

}  // namespace

void use_mesh_worker(const std::string& executable, double timeout_s) {
  MeshWorker& worker = mesh_worker();
  if (worker.program_fd >= 0) ::close(worker.program_fd);
  worker = MeshWorker{executable, timeout_s, "", -1, ""};
  if (const char* text = std::getenv("CAVSIM_MESH_TIMEOUT_S"); text && *text) {
    char* end = nullptr;
    const double value = std::strtod(text, &end);
    if (end != text && *end == '\0' && value > 0 && std::isfinite(value))
      worker.timeout_s = value;
    else
      worker.setting_error = "CAVSIM_MESH_TIMEOUT_S: expected a number of seconds > 0, got \"" + std::string(text) + "\"";
  }
}

std::string cache_dir() {
  if (const char* dir = std::getenv("CAVSIM_CACHE_DIR"); dir && *dir) return dir;
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg) return std::string(xdg) + "/cavsim";
  if (const char* home = std::getenv("HOME"); home && *home) return std::string(home) + "/.cache/cavsim";
  return "/tmp/cavsim-cache";
}

std::string mesh_cache_key(const MeshRequest& request) {
  // The request text is stored in the cache file and compared on load, so a hash collision
  // cannot return a wrong mesh.
  return hex_digest(mesh_request_text(request) + ready_worker().identity);
}

MeshResult mesh_layout(const MeshRequest& request, bool use_cache) {
  const auto start = std::chrono::steady_clock::now();
  MeshResult result;
  result.cache_key = mesh_cache_key(request);
  const std::string text = mesh_request_text(request);
  std::string dir = cache_dir();
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    static std::once_flag warned;
    std::call_once(warned, [&] { std::fprintf(stderr, "cavsim: warning: the cache directory %s cannot be made (%s); meshes are kept in %s\n", dir.c_str(), ec.message().c_str(), std::filesystem::temp_directory_path().c_str()); });
    dir = std::filesystem::temp_directory_path().string();
  }
  const std::string base = dir + "/mesh-" + result.cache_key;
  result.msh_path = base + ".msh";
  if (use_cache && std::filesystem::exists(result.msh_path) && read_cached_mesh(base + ".bin", text, result.mesh)) {
    result.from_cache = true;
  } else if (const auto crash = mesh_in_worker(text, base, 1), again = crash ? mesh_in_worker(text, base, 2) : std::nullopt; !crash || !again) {
    if (!read_cached_mesh(base + ".bin", text, result.mesh)) throw NumericalError("mesher: cannot read the mesh worker's result " + base + ".bin");
  } else {
    // gmsh also crashes deterministically on some size combinations (seen: the pad at
    // --size 12, an uncaught exception in the 3D mesher). Element sizes 0.1 % smaller move every
    // decision of the size field; that mesh is kept under the request asked for, so the
    // cache serves it next time, and the caller is told.
    MeshRequest nudged = request;
    nudged.layout.mesh = scaled_element_sizes(request.layout.mesh, 1 - 1e-3);
    const std::string nudged_text = mesh_request_text(nudged);
    if (const auto third = mesh_in_worker(nudged_text, base, 1))
      throw NumericalError("mesher: " + *crash + "; a second attempt: " + *again + "; at 0.999 x the element sizes: " + *third);
    if (!read_cached_mesh(base + ".bin", nudged_text, result.mesh) || !write_cached_mesh(base + ".bin", text, result.mesh))
      throw NumericalError("mesher: cannot read or store the mesh worker's result " + base + ".bin");
    std::fprintf(stderr, "cavsim: warning: gmsh failed twice on this mesh; meshed at 0.999 x the element sizes instead\n");
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace cavsim