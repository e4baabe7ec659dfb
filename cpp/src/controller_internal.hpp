// Internals shared by the controller's source files (not installed).
#pragma once

#include <vector>

#include "teamstack/controller.hpp"
#include "teamstack/tasks.hpp"
#include "workspace.hpp"

namespace teamstack {
namespace controller_detail {

using detail::grow;

inline bool is_trigger(Policy p) { return p == Policy::Early || p == Policy::Paper; }

}  // namespace controller_detail
}  // namespace teamstack
