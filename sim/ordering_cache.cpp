#include "sim/ordering_cache.hpp"

#include <atomic>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>

#include "layouts/errors.hpp"
#include "layouts/files.hpp"
#include "mesher/mesher.hpp"

namespace cavsim {

namespace {
std::atomic<bool> ordering_cache_on{true};
constexpr char kMagic[] = "cavsim-ordering-v1 ";

std::string path_of(const OrderingKey& key) { return cache_dir() + "/ordering-" + key.hex() + ".bin"; }
}  // namespace

void use_ordering_cache(bool on) { ordering_cache_on = on; }

void OrderingKey::mix(const unsigned char* bytes, std::size_t size) {
  // Eight bytes a step: the pad's pattern is about 30 MB of indices.
  std::size_t k = 0;
  for (; k + 8 <= size; k += 8) {
    std::uint64_t word;
    std::memcpy(&word, bytes + k, 8);
    hash_ = (hash_ ^ word) * 1099511628211ull;
  }
  for (; k < size; ++k) hash_ = (hash_ ^ bytes[k]) * 1099511628211ull;
  hash_ = (hash_ ^ size) * 1099511628211ull;  // arrays of other lengths differ
}

std::string OrderingKey::hex() const {
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(hash_));
  return text;
}

std::optional<std::vector<int>> cached_ordering(const OrderingKey& key, int n) {
  if (!ordering_cache_on) return std::nullopt;
  std::ifstream in(path_of(key), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  const std::string header = kMagic + key.hex() + ' ' + std::to_string(n) + '\n';
  if (bytes.size() != header.size() + sizeof(int) * static_cast<std::size_t>(n) || bytes.compare(0, header.size(), header) != 0) return std::nullopt;
  std::vector<int> perm(n);
  std::memcpy(perm.data(), bytes.data() + header.size(), sizeof(int) * static_cast<std::size_t>(n));
  // Any permutation orders the factorisation correctly; anything else would not.
  std::vector<char> seen(n, 0);
  for (int row : perm) {
    if (row < 0 || row >= n || seen[row]) return std::nullopt;
    seen[row] = 1;
  }
  return perm;
}

void store_ordering(const OrderingKey& key, const std::vector<int>& perm) {
  if (!ordering_cache_on) return;
  std::string bytes = kMagic + key.hex() + ' ' + std::to_string(perm.size()) + '\n';
  bytes.append(reinterpret_cast<const char*>(perm.data()), sizeof(int) * perm.size());
  try {
    write_file_atomically(path_of(key), bytes);
  } catch (const InputError&) {
    // A cache that cannot be written costs the reuse only.
  }
}

}  // namespace cavsim
