// Forked worker processes claiming items from a shared counter: every item once, slow
// items do not hold up the rest, and a worker can stop claiming.
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cerrno>
#include <chrono>
#include <map>
#include <stdexcept>
#include <thread>

#include "sim/worker_processes.hpp"

using namespace cavsim;

namespace {
// Items as received: item → pid of the worker that pressed it (a repeat is an error).
struct Received {
  std::map<int, int> worker_of_item;
  int repeats = 0;
  bool add(const std::string& message) {
    const auto colon = message.find(':');
    const int item = std::stoi(message.substr(0, colon)), pid = std::stoi(message.substr(colon + 1));
    repeats += worker_of_item.count(item) ? 1 : 0;
    worker_of_item[item] = pid;
    return true;
  }
};
std::string tagged(int item) { return std::to_string(item) + ":" + std::to_string(::getpid()); }
}  // namespace

TEST_CASE("worker processes claim every item once, and a slow item does not hold up the others", "[sim][workers]") {
  Received got;
  const int items = 10;
  // Item 0 takes half a second, the rest nothing: a fixed split would leave 5 items
  // behind it on its worker; claiming as they go, the other worker takes them.
  const std::string failures = run_items_in_worker_processes(
      items, 2, 1,
      [](int item, const auto& send) {
        if (item == 0) std::this_thread::sleep_for(std::chrono::milliseconds(500));
        send(tagged(item));
        return true;
      },
      [&](const std::string& m) { return got.add(m); });
  CHECK(failures.empty());
  CHECK(got.repeats == 0);
  REQUIRE(got.worker_of_item.size() == items);
  int with_slow = 0;
  for (const auto& [item, pid] : got.worker_of_item) with_slow += pid == got.worker_of_item.at(0) ? 1 : 0;
  CHECK(with_slow < items / 2);
}

TEST_CASE("a worker whose body returns false claims no further item", "[sim][workers]") {
  Received got;
  const std::string failures = run_items_in_worker_processes(
      8, 1, 1,
      [](int item, const auto& send) {
        send(tagged(item));
        return item < 3;
      },
      [&](const std::string& m) { return got.add(m); });
  CHECK(failures.empty());
  REQUIRE(got.worker_of_item.size() == 4);
  CHECK(got.worker_of_item.rbegin()->first == 3);
}

TEST_CASE("a message too long for the pipe fails its worker instead of arriving cut", "[sim][workers]") {
  int received = 0;
  const std::string failures = run_in_worker_processes(
      1, 1, [](int, const auto& send) { send(std::string(kMaxWorkerMessageBytes + 1, 'x')); },
      [&](const std::string&) {
        ++received;
        return true;
      });
  CHECK(received == 0);
  CHECK(failures == "worker processes: worker 0 failed");
}

TEST_CASE("when the parent's receive throws, the workers are stopped and reaped before it propagates", "[sim][workers]") {
  const auto start = std::chrono::steady_clock::now();
  CHECK_THROWS_WITH(run_in_worker_processes(
                        2, 1,
                        [](int job, const auto& send) {
                          send(std::to_string(job));
                          std::this_thread::sleep_for(std::chrono::seconds(30));  // still pressing
                        },
                        [](const std::string&) -> bool { throw std::runtime_error("receive failed"); }),
                    "receive failed");
  CHECK(std::chrono::steady_clock::now() - start < std::chrono::seconds(10));
  // No child is left: neither running nor a zombie.
  CHECK(::waitpid(-1, nullptr, WNOHANG) == -1);
  CHECK(errno == ECHILD);
}
