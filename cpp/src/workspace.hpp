// Workspace buffers (internal): grown to the size a solve needs, never shrunk, so a warm
// solver does not allocate.
#pragma once

#include <cstddef>
#include <vector>

namespace teamstack {
namespace detail {

/// Grows v to at least n elements (workspaces grow, never shrink).
template <class T>
inline void grow(std::vector<T>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}

}  // namespace detail
}  // namespace teamstack
