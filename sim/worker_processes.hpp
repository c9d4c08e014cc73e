#pragma once
// Work spread over forked worker processes, each sending short messages back to the parent
// through one pipe. Processes rather than threads: OpenBLAS called from two threads at once
// sums in a different order, and each worker can set its own OpenMP and BLAS thread counts
// without touching the parent's.
#include <functional>
#include <string>

namespace cavsim {

// The longest message a worker may send: a pipe write of at most PIPE_BUF bytes is atomic,
// so messages of several workers never interleave.
constexpr std::size_t kMaxWorkerMessageBytes = 4000;

// Forks `count` workers and runs body(job, send) in each (job = 0 … count-1), with OpenMP
// and BLAS set to threads_per_worker threads. send(bytes) passes one message (at most
// kMaxWorkerMessageBytes; a longer one throws NumericalError in the worker) to the parent, which calls receive(bytes)
// for every message in arrival order until all workers have exited. receive may return
// false to stop: the workers are then killed, as they are when receive throws (the
// exception then propagates). An exception escaping body ends that worker
// with status 1 after its message (what()) went to stderr. Returns "" when every worker
// exited with status 0, else a sentence naming the workers that failed or died.
std::string run_in_worker_processes(int count, int threads_per_worker,
                                    const std::function<void(int job, const std::function<void(const std::string&)>& send)>& body,
                                    const std::function<bool(const std::string&)>& receive);

// Items 0 … items-1 pressed by `count` workers as run_in_worker_processes does, each worker
// claiming the next unclaimed item whenever it is free (a counter in memory shared by the
// workers), so that slow items do not pile up on one worker. body(item, send) returns false
// to stop its worker claiming more.
std::string run_items_in_worker_processes(int items, int count, int threads_per_worker,
                                          const std::function<bool(int item, const std::function<void(const std::string&)>& send)>& body,
                                          const std::function<bool(const std::string&)>& receive);

// Cores this process may use (at least 1): its CPU affinity set, capped by the cgroup v2
// CPU quotas of its cgroup and the cgroups above it.
int available_cores();

}  // namespace cavsim
