#include "sim/worker_processes.hpp"

#include <omp.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <initializer_list>
#include <new>
#include <string>
#include <thread>
#include <vector>

#include "layouts/errors.hpp"
#include "sim/sparse_solver.hpp"

namespace cavsim {

namespace {
// Cores allowed by the cgroup v2 CPU quotas ("quota period", or "max" for none) of this
// process's cgroup and every cgroup above it; `cores` when none caps it.
int cgroup_cpu_limit(int cores) {
  std::string group;
  if (std::FILE* file = std::fopen("/proc/self/cgroup", "r")) {
    char line[4096];
    while (std::fgets(line, sizeof line, file))
      if (std::strncmp(line, "0::", 3) == 0) group = std::string(line + 3, std::strcspn(line + 3, "\n"));
    std::fclose(file);
  }
  for (;;) {
    if (std::FILE* file = std::fopen(("/sys/fs/cgroup" + group + "/cpu.max").c_str(), "r")) {
      long long quota = 0, period = 0;
      if (std::fscanf(file, "%lld %lld", &quota, &period) == 2 && quota > 0 && period > 0)
        cores = static_cast<int>(std::min<long long>(cores, (quota + period - 1) / period));
      std::fclose(file);
    }
    if (group.empty() || group == "/") break;
    group = group.substr(0, group.find_last_of('/'));
  }
  return cores;
}

// Stops and reaps every worker, and closes the parent's ends of the pipe.
void kill_and_reap(const std::vector<pid_t>& workers, std::initializer_list<int> descriptors) {
  for (pid_t w : workers) ::kill(w, SIGKILL);
  for (int fd : descriptors) ::close(fd);
  for (pid_t w : workers) ::waitpid(w, nullptr, 0);
}
}  // namespace

int available_cores() {
  // The CPUs this process may run on (a batch job's allocation or taskset), not the
  // machine's: forking one finite-element process per core of the node would oversubscribe.
  cpu_set_t allowed;
  const int cores = ::sched_getaffinity(0, sizeof allowed, &allowed) == 0 ? CPU_COUNT(&allowed) : static_cast<int>(std::thread::hardware_concurrency());
  return std::max(1, cgroup_cpu_limit(cores));
}

std::string run_in_worker_processes(int count, int threads_per_worker,
                                    const std::function<void(int, const std::function<void(const std::string&)>&)>& body,
                                    const std::function<bool(const std::string&)>& receive) {
  int channel[2];
  if (::pipe(channel) != 0) throw NumericalError("worker processes: cannot create a pipe");
  std::fflush(nullptr);
  // libgomp's idle thread pool does not survive fork (a child's first parallel region
  // would wait for threads that exist only in the parent): release it first.
  if (omp_pause_resource_all(omp_pause_hard) != 0) throw NumericalError("worker processes: cannot release the OpenMP threads before forking");
  std::vector<pid_t> workers;
  for (int job = 0; job < count; ++job) {
    const pid_t pid = ::fork();
    if (pid < 0) {
      kill_and_reap(workers, {channel[0], channel[1]});
      throw NumericalError("worker processes: cannot start worker " + std::to_string(job));
    }
    if (pid == 0) {
      ::close(channel[0]);
      omp_set_num_threads(threads_per_worker);
      set_blas_threads(threads_per_worker);
      // A length prefix and the bytes in one write: atomic on a pipe up to PIPE_BUF.
      const auto send = [&](const std::string& message) {
        if (message.size() > kMaxWorkerMessageBytes)
          throw NumericalError("worker processes: a message of " + std::to_string(message.size()) + " bytes exceeds the limit of " +
                               std::to_string(kMaxWorkerMessageBytes));
        const std::uint32_t length = static_cast<std::uint32_t>(message.size());
        std::string record(sizeof length, '\0');
        std::memcpy(record.data(), &length, sizeof length);
        record += message;
        if (::write(channel[1], record.data(), record.size()) != static_cast<ssize_t>(record.size())) ::_exit(3);  // the parent went away
      };
      int status = 0;
      try {
        body(job, send);
      } catch (const std::exception& e) {
        std::fprintf(stderr, "cavsim: worker %d: %s\n", job, e.what());
        status = 1;
      }
      std::fflush(nullptr);
      ::_exit(status);  // no atexit handlers or static destructors of the parent's state
    }
    workers.push_back(pid);
  }
  ::close(channel[1]);
  std::string pending;
  char buffer[8192];
  bool stopped = false;
  try {
    for (ssize_t n; !stopped && (n = ::read(channel[0], buffer, sizeof buffer)) != 0;) {
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) break;
      pending.append(buffer, static_cast<size_t>(n));
      std::uint32_t length = 0;
      while (!stopped && pending.size() >= sizeof length) {
        std::memcpy(&length, pending.data(), sizeof length);
        if (pending.size() < sizeof length + length) break;
        stopped = !receive(pending.substr(sizeof length, length));
        pending.erase(0, sizeof length + length);
      }
    }
  } catch (...) {
    kill_and_reap(workers, {channel[0]});  // receive threw: no worker may press on for minutes
    throw;
  }
  if (stopped)
    for (pid_t w : workers) ::kill(w, SIGKILL);
  ::close(channel[0]);
  std::string failures;
  for (size_t job = 0; job < workers.size(); ++job) {
    int status = 0;
    ::waitpid(workers[job], &status, 0);
    if (stopped) continue;
    if (WIFSIGNALED(status)) failures += " worker " + std::to_string(job) + " died of signal " + std::to_string(WTERMSIG(status)) + ";";
    else if (WEXITSTATUS(status) != 0) failures += " worker " + std::to_string(job) + " failed;";
  }
  return failures.empty() ? "" : "worker processes:" + failures.substr(0, failures.size() - 1);
}

std::string run_items_in_worker_processes(int items, int count, int threads_per_worker,
                                          const std::function<bool(int, const std::function<void(const std::string&)>&)>& body,
                                          const std::function<bool(const std::string&)>& receive) {
  static_assert(std::atomic<int>::is_always_lock_free, "the shared counter must work across processes");
  void* shared = ::mmap(nullptr, sizeof(std::atomic<int>), PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
  if (shared == MAP_FAILED) throw NumericalError("worker processes: cannot map the shared item counter");
  auto* next_item = new (shared) std::atomic<int>(0);
  std::string failures;
  try {
    failures = run_in_worker_processes(
        count, threads_per_worker,
        [&](int, const auto& send) {
          for (int item; (item = next_item->fetch_add(1)) < items;)
            if (!body(item, send)) return;
        },
        receive);
  } catch (...) {
    ::munmap(shared, sizeof(std::atomic<int>));
    throw;
  }
  ::munmap(shared, sizeof(std::atomic<int>));
  return failures;
}

}  // namespace cavsim
