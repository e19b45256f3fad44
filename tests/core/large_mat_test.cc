#include "core/large_mat.h"

#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>

namespace m23 {
namespace {

constexpr uintptr_t kHugePage = uintptr_t{2} << 20;

// The mapping of /proc/self/smaps that holds `address`: its range and its VmFlags line (empty
// flags if none holds it).
struct Mapping {
  uintptr_t begin = 0, end = 0;
  std::string flags;
};
Mapping MappingAt(const void* address) {
  const uintptr_t a = reinterpret_cast<uintptr_t>(address);
  std::ifstream smaps("/proc/self/smaps");
  std::string line;
  Mapping current;
  bool inside = false;
  while (std::getline(smaps, line)) {
    uintptr_t begin = 0, end = 0;
    char dash = 0;
    std::istringstream header(line);
    if (header >> std::hex >> begin >> dash >> end && dash == '-') {
      inside = begin <= a && a < end;
      current = {begin, end, ""};
    } else if (inside && line.rfind("VmFlags:", 0) == 0) {
      current.flags = line;
      return current;
    }
  }
  return {};
}

// Whether the page at p is mapped (mincore fails with ENOMEM on an unmapped page).
bool PageMapped(const void* p) {
  const uintptr_t page = static_cast<uintptr_t>(::sysconf(_SC_PAGESIZE));
  unsigned char residency = 0;
  return ::mincore(reinterpret_cast<void*>(reinterpret_cast<uintptr_t>(p) & ~(page - 1)), 1, &residency) == 0;
}

TEST(LargeMat, LargeBuffersAreAlignedContinuousAndAdvisedForHugePages) {
  if (!std::ifstream("/sys/kernel/mm/transparent_hugepage/enabled")) {
    GTEST_SKIP() << "this kernel has no transparent huge pages: MADV_HUGEPAGE is refused";
  }
  cv::Mat m = NewLargeMat(1000, 1000, CV_32FC3);  // 12 MB
  ASSERT_EQ(m.rows, 1000);
  ASSERT_EQ(m.cols, 1000);
  ASSERT_EQ(m.type(), CV_32FC3);
  EXPECT_TRUE(m.isContinuous());
  EXPECT_EQ(m.step[0], 1000 * 3 * sizeof(float));
  EXPECT_EQ(reinterpret_cast<uintptr_t>(m.data) % kHugePage, 0u);
  EXPECT_EQ(m.u->currAllocator, LargeMatAllocator());
  // One mapping of its own, exactly the buffer rounded up to 2 MB (the slack before and after the
  // aligned start unmapped), with the MADV_HUGEPAGE flag ("hg"), whether or not the kernel then
  // backs it with 2 MB pages.
  const Mapping mapping = MappingAt(m.data);
  ASSERT_FALSE(mapping.flags.empty()) << "no mapping in /proc/self/smaps holds the buffer";
  EXPECT_EQ(mapping.begin, reinterpret_cast<uintptr_t>(m.data));
  EXPECT_EQ(mapping.end - mapping.begin, 6 * kHugePage);  // 12,000,000 bytes in 2 MB pieces
  EXPECT_NE(mapping.flags.find(" hg"), std::string::npos) << mapping.flags;

  // A usable matrix: written, read back, cloned (the clone through OpenCV's allocator).
  for (int y = 0; y < m.rows; ++y) {
    for (int x = 0; x < m.cols; ++x) m.at<cv::Vec3f>(y, x) = cv::Vec3f(y, x, y * 1000.f + x);
  }
  const cv::Mat copy = m.clone();
  EXPECT_EQ(copy.u->currAllocator, cv::Mat::getStdAllocator());
  EXPECT_EQ(cv::norm(copy, m, cv::NORM_INF), 0.0);
  EXPECT_EQ(m.at<cv::Vec3f>(999, 998)[2], 999998.f);
}

TEST(LargeMat, TheMappingLivesAsLongAsAnyViewAndIsUnmappedAfterTheLast) {
  cv::Mat m = NewLargeMat(2048, 2048, CV_8UC1);  // 4 MB, two huge pages exactly
  const uchar* data = m.data;
  const size_t bytes = m.total() * m.elemSize();
  cv::Mat view = m(cv::Rect(100, 1500, 50, 50));
  view.setTo(7);
  m.release();
  ASSERT_TRUE(PageMapped(data));  // the view holds it
  ASSERT_TRUE(PageMapped(data + bytes - 1));
  EXPECT_EQ(view.at<uchar>(49, 49), 7);
  view.release();
  EXPECT_FALSE(PageMapped(data));
  EXPECT_FALSE(PageMapped(data + bytes / 2));
  EXPECT_FALSE(PageMapped(data + bytes - 1));
}

TEST(LargeMat, SmallBuffersGoToOpenCvsAllocator) {
  cv::Mat m = NewLargeMat(100, 100, CV_32FC1);  // 40 KB
  ASSERT_EQ(m.size(), cv::Size(100, 100));
  EXPECT_EQ(m.u->currAllocator, cv::Mat::getStdAllocator());
  m.setTo(1.5f);
  EXPECT_EQ(cv::sum(m)[0], 15000.0);
}

}  // namespace
}  // namespace m23
