#pragma once
// Fill-reducing orderings kept in the cache directory beside the meshes. METIS on the pad's
// node graph takes about 0.4 s of a 2 s indentation; a run on a cached mesh factorises the
// same pattern again, so its ordering is read back instead (METIS is deterministic: the
// factor, and every answer, is the same to the last bit).
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace cavsim {

// Whether orderings are read from and written to the cache (default on; `--no-cache` turns
// it off with the mesh cache).
void use_ordering_cache(bool on);

// A 64-bit digest of what an ordering depends on: the arrays given in turn (FNV-1a over
// their bytes, word by word).
class OrderingKey {
 public:
  template <class T>
  OrderingKey& add(const T* data, std::size_t count) {
    mix(reinterpret_cast<const unsigned char*>(data), count * sizeof(T));
    return *this;
  }
  std::string hex() const;

 private:
  void mix(const unsigned char* bytes, std::size_t size);
  std::uint64_t hash_ = 1469598103934665603ull;
};

// The ordering stored under key, when it is a permutation of 0..n−1; none otherwise (not
// cached, another size, a damaged file, or the cache turned off).
std::optional<std::vector<int>> cached_ordering(const OrderingKey& key, int n);
// Stores perm under key (atomically; a cache that cannot be written is skipped).
void store_ordering(const OrderingKey& key, const std::vector<int>& perm);

}  // namespace cavsim
