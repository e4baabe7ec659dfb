// Counts heap allocations in a test executable: the global operator new and new[]
// replaced by malloc with a counter (and delete by free). Include it in one
// translation unit of the executable only (replacement operators are defined once).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

static std::atomic<long> g_allocations{0};

// The replacements below pair malloc with free. GCC's -Wmismatched-new-delete sees,
// after inlining std::vector's deallocation into main, a free() of memory that came
// from "operator new" and flags it, although both operators are the replaced ones.
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 11
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
