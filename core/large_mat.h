// Large image buffers that fault in 2 MB pages. A first touch of a 4 KB page costs about 9 us on
// the virtual machines the project runs on (measured: 29 MB first touched in 64 ms with 4 KB pages,
// 4 ms with 2 MB ones), and two threads faulting at once gain little (39 ms), so a solver that
// first-touches fresh outputs spends a large part of its time, unscaled, in the kernel. The
// merge23d binary also runs with glibc's malloc.hugetlb tunable (apps/main.cc), which gives every
// large malloc'd buffer the same pages; this allocator is what the library guarantees for its own
// images wherever it runs (tests, other programs).
#pragma once

#include <opencv2/core.hpp>

namespace m23 {

/// An allocator for cv::Mat: buffers of at least 1 MB are mapped whole in 2 MB-aligned pieces
/// (the size rounded up to 2 MB, so at most 2 MB is unused) and marked MADV_HUGEPAGE, which the
/// kernel honours where transparent huge pages are "madvise" or "always"; smaller ones go to
/// OpenCV's own allocator. A failed mapping throws cv::Exception (StsNoMem), which cv::Mat::create
/// catches to allocate the buffer through OpenCV's allocator instead (in 4 KB pages, the same data).
cv::MatAllocator* LargeMatAllocator();

/// A new, uninitialised rows x cols matrix of `type` from LargeMatAllocator().
cv::Mat NewLargeMat(int rows, int cols, int type);

}  // namespace m23
