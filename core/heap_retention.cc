#include "core/heap_retention.h"

#include <malloc.h>

#include <climits>
#include <mutex>

namespace m23 {
namespace {

// glibc's defaults (malloc/malloc.c: DEFAULT_MMAP_MAX, DEFAULT_TRIM_THRESHOLD).
constexpr int kDefaultMmapMax = 65536;
constexpr int kDefaultTrimThreshold = 128 * 1024;

std::mutex& RetentionMutex() {
  static std::mutex mutex;
  return mutex;
}
int retention_depth = 0;  // guarded by RetentionMutex()

}  // namespace

ScopedHeapRetention::ScopedHeapRetention() {
  std::lock_guard lock(RetentionMutex());
  if (retention_depth++ > 0) return;
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, INT_MAX);  // mallopt's largest: 2 GB may stay free at the heap's top
}

ScopedHeapRetention::~ScopedHeapRetention() {
  std::lock_guard lock(RetentionMutex());
  if (--retention_depth > 0) return;
  mallopt(M_MMAP_MAX, kDefaultMmapMax);
  mallopt(M_TRIM_THRESHOLD, kDefaultTrimThreshold);
  malloc_trim(0);
}

}  // namespace m23
