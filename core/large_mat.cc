#include "core/large_mat.h"

#include <sys/mman.h>

#include <cstdint>

namespace m23 {
namespace {

constexpr size_t kHugePage = size_t{2} << 20;
constexpr size_t kSmallest = size_t{1} << 20;

size_t RoundUp(size_t bytes) {
  return (bytes + kHugePage - 1) / kHugePage * kHugePage;
}

// OpenCV's StdMatAllocator with the mapping above in place of fastMalloc.
class HugePageMatAllocator final : public cv::MatAllocator {
 public:
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data, size_t* step, cv::AccessFlag flags,
                         cv::UMatUsageFlags usage) const override {
    size_t total = CV_ELEM_SIZE(type);
    for (int i = 0; i < dims; ++i) total *= sizes[i];
    if (data || total < kSmallest) {
      return cv::Mat::getStdAllocator()->allocate(dims, sizes, type, data, step, flags, usage);
    }
    // Continuous, as OpenCV's allocator lays a new matrix out.
    size_t stride = CV_ELEM_SIZE(type);
    for (int i = dims - 1; i >= 0; --i) {
      if (step) step[i] = stride;
      stride *= sizes[i];
    }
    const size_t mapped = RoundUp(total) + kHugePage;  // room to align the start
    void* map = ::mmap(nullptr, mapped, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (map == MAP_FAILED) CV_Error_(cv::Error::StsNoMem, ("failed to map %zu bytes", mapped));
    // Keep the 2 MB-aligned part only, so that every page of the buffer can be a huge one.
    const uintptr_t begin = reinterpret_cast<uintptr_t>(map);
    const uintptr_t aligned = (begin + kHugePage - 1) & ~(kHugePage - 1);
    if (aligned > begin) ::munmap(map, aligned - begin);
    const uintptr_t end = aligned + RoundUp(total);
    if (begin + mapped > end) ::munmap(reinterpret_cast<void*>(end), begin + mapped - end);
    ::madvise(reinterpret_cast<void*>(aligned), RoundUp(total), MADV_HUGEPAGE);  // a hint
    cv::UMatData* u = new cv::UMatData(this);
    u->data = u->origdata = reinterpret_cast<uchar*>(aligned);
    u->size = total;
    return u;
  }

  bool allocate(cv::UMatData* u, cv::AccessFlag, cv::UMatUsageFlags) const override { return u != nullptr; }

  void deallocate(cv::UMatData* u) const override {
    if (!u) return;
    CV_Assert(u->urefcount == 0 && u->refcount == 0);
    ::munmap(u->origdata, RoundUp(u->size));
    delete u;
  }
};

}  // namespace

cv::MatAllocator* LargeMatAllocator() {
  static HugePageMatAllocator* const allocator = new HugePageMatAllocator;  // never destroyed: outlives every Mat
  return allocator;
}

cv::Mat NewLargeMat(int rows, int cols, int type) {
  cv::Mat mat;
  mat.allocator = LargeMatAllocator();
  mat.create(rows, cols, type);
  return mat;
}

}  // namespace m23
