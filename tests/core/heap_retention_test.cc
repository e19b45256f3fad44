#include "core/heap_retention.h"

#include <gtest/gtest.h>
#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>

namespace m23 {
namespace {

// Above malloc's largest mmap threshold (32 MB), so that by default it is mapped on its own.
constexpr size_t kBuffer = size_t{256} << 20;

// Whether the page at `address` is mapped and resident (an address, not a pointer: the buffers
// are freed before it is asked).
bool Resident(uintptr_t address) {
  const uintptr_t page = static_cast<uintptr_t>(::sysconf(_SC_PAGESIZE));
  unsigned char residency = 0;
  return ::mincore(reinterpret_cast<void*>(address & ~(page - 1)), 1, &residency) == 0 && (residency & 1) != 0;
}

uintptr_t MiddleOf(const char* buffer) {
  return reinterpret_cast<uintptr_t>(buffer) + kBuffer / 2;
}

// A large buffer, every page touched.
char* NewTouchedBuffer() {
  auto* p = static_cast<char*>(std::malloc(kBuffer));
  if (p) std::memset(p, 1, kBuffer);
  return p;
}

TEST(HeapRetention, KeepsFreedBuffersForTheNextOneWhileItLivesAndReturnsThemAfter) {
  // Without it, malloc maps a large buffer on its own and unmaps it when freed.
  const size_t mapped_alone = mallinfo2().hblkhd;
  char* outside = NewTouchedBuffer();
  ASSERT_NE(outside, nullptr);
  EXPECT_GE(mallinfo2().hblkhd, mapped_alone + kBuffer);
  const uintptr_t outside_middle = MiddleOf(outside);
  std::free(outside);
  EXPECT_FALSE(Resident(outside_middle));
  uintptr_t middle = 0;
  {
    const ScopedHeapRetention keep;
    const size_t mapped = mallinfo2().hblkhd;
    char* first = NewTouchedBuffer();
    ASSERT_NE(first, nullptr);
    EXPECT_EQ(mallinfo2().hblkhd, mapped) << "the buffer was mapped on its own";
    middle = MiddleOf(first);
    std::free(first);
    EXPECT_TRUE(Resident(middle)) << "the freed buffer went back to the system";
    EXPECT_GE(mallinfo2().fordblks, kBuffer);
    char* second = static_cast<char*>(std::malloc(kBuffer));
    EXPECT_EQ(MiddleOf(second), middle) << "the next buffer of the size is not the freed one";
    std::free(second);
    { const ScopedHeapRetention nested; }
    EXPECT_TRUE(Resident(middle)) << "an inner retention's end ended the outer one";
  }
  EXPECT_FALSE(Resident(middle)) << "the free memory stayed in the process after the last retention";
}

}  // namespace
}  // namespace m23
