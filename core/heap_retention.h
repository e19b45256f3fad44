// Freed memory kept for the next allocation, for work that allocates and frees buffers of
// hundreds of megabytes over and over. glibc's malloc maps each allocation above its mmap
// threshold (at most 32 MB) on its own and unmaps it when freed, so the next buffer of that size
// is faulted in afresh, page by page: on the virtual machines the project runs on a first touch
// costs about 9 us per 4 KB page (core/large_mat.h). The merge allocates the blend's pixels and
// systems and the enhancement's factor at every step; with freed memory kept, the
// 1,000,000-vertex merge took 73-75 s instead of 83-99 s, at 3.7 GB peak instead of 3.2 GB
// (docs/development.md, Memory and page faults).
#pragma once

namespace m23 {

/// While one lives, malloc takes every allocation from its heap (none mapped on its own, so
/// freed memory is reused) and returns no freed memory to the system. When the last one goes,
/// malloc's defaults come back and the free memory at the heap's top is returned. Process-wide:
/// what other threads allocate meanwhile is kept too. Nests; thread-safe.
class ScopedHeapRetention {
 public:
  ScopedHeapRetention();
  ~ScopedHeapRetention();
  ScopedHeapRetention(const ScopedHeapRetention&) = delete;
  ScopedHeapRetention& operator=(const ScopedHeapRetention&) = delete;
};

}  // namespace m23
