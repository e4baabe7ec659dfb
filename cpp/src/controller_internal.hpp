// Internals shared by the controller's source files (not installed).
#pragma once

#include <vector>

#include "teamstack/controller.hpp"
#include "teamstack/tasks.hpp"

namespace teamstack {
namespace controller_detail {

template <class T>
inline void grow(std::vector<T>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}

inline bool is_trigger(Policy p) { return p == Policy::Early || p == Policy::Paper; }

}  // namespace controller_detail
}  // namespace teamstack
