#include "core/file_util.h"

#include <gtest/gtest.h>

#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

TEST(FileUtil, AtomicWriteReplacesWholeFile) {
  const fs::path dir = testing::MakeTempDir("atomic");
  const fs::path file = dir / "out.json";
  ASSERT_TRUE(WriteFileAtomic(file, "first").ok());
  ASSERT_TRUE(WriteFileAtomic(file, "second").ok());
  EXPECT_EQ(*ReadTextFile(file), "second");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);  // no temporaries left
}

TEST(FileUtil, FailedWriteLeavesNoFileUnderFinalName) {
  const fs::path dir = testing::MakeTempDir("atomic");
  const fs::path file = dir / "mesh.ply";
  const Status s = WriteAtomically(file, [](const fs::path& temp) {
    std::FILE* f = std::fopen(temp.c_str(), "w");
    std::fputs("ply\nhalf a file", f);
    std::fclose(f);
    return IoError("simulated failure half way");
  });
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_FALSE(fs::exists(file));
  EXPECT_TRUE(fs::is_empty(dir)) << "the temporary file must be removed";
}

TEST(FileUtil, ReadMissingFileIsNotFound) {
  const auto text = ReadTextFile("/nonexistent/m23/file.txt");
  EXPECT_EQ(text.status().code(), StatusCode::kNotFound);
  EXPECT_NE(text.status().message().find("/nonexistent/m23/file.txt"), std::string::npos);
}

TEST(FileUtil, SyncDirectory) {
  const fs::path dir = testing::MakeTempDir("atomic");
  EXPECT_TRUE(SyncDirectory(dir).ok());
  const Status missing = SyncDirectory(dir / "absent");
  EXPECT_EQ(missing.code(), StatusCode::kIoError);
  EXPECT_NE(missing.message().find("absent"), std::string::npos);
}

}  // namespace
}  // namespace m23
