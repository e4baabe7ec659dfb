// Union-find over an index array (internal): the root of c's set, halving the path on the way.
#pragma once

#include <cstddef>
#include <vector>

namespace teamstack {
namespace detail {

inline int find_root(std::vector<int>& parent, int c) {
  while (parent[static_cast<size_t>(c)] != c) {
    parent[static_cast<size_t>(c)] = parent[static_cast<size_t>(parent[static_cast<size_t>(c)])];
    c = parent[static_cast<size_t>(c)];
  }
  return c;
}

}  // namespace detail
}  // namespace teamstack
