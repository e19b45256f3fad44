#include "core/file_util.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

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

TEST(FileUtil, ConfinedToRefusesLinksOutOfTheRootAndAllowsLinksInside) {
  const fs::path dir = testing::MakeTempDir("confined");
  const fs::path root = dir / "session", outside = dir / "elsewhere";
  fs::create_directories(root / "frames" / "v00");
  fs::create_directories(outside);
  std::ofstream(outside / "precious.txt") << "keep";
  EXPECT_TRUE(CheckConfinedTo(root, root / "frames").ok());
  EXPECT_TRUE(CheckConfinedTo(root, root / "not" / "yet" / "there").ok());
  // A link inside that stays inside is fine.
  fs::create_directory_symlink(root / "frames" / "v00", root / "frames" / "alias");
  EXPECT_TRUE(CheckConfinedTo(root, root / "frames").ok());
  // A link deeper down that leads out is named.
  fs::create_directory_symlink(outside, root / "frames" / "v00" / "out");
  Status s = CheckConfinedTo(root, root / "frames");
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find((root / "frames" / "v00" / "out").string()), std::string::npos) << s.message();
  fs::remove(root / "frames" / "v00" / "out");
  // The path itself leading out, directly or through a parent.
  fs::create_directory_symlink(outside, root / "processed");
  s = CheckConfinedTo(root, root / "processed" / "default");
  EXPECT_EQ(s.code(), StatusCode::kInvalidInput);
  EXPECT_NE(s.message().find("outside"), std::string::npos) << s.message();
  EXPECT_FALSE(CheckConfinedTo(root, root / "..").ok());
  EXPECT_EQ(*ReadTextFile(outside / "precious.txt"), "keep");
}

// A commit into a user's folder whose rename fails partway (an immutable file, chattr +i, which
// even root cannot rename) puts back what it had moved: the folder holds the previous outputs,
// never a mix of old and new. Both phases: a namesake that cannot be moved aside, and a new
// output that cannot be moved in after others were.
TEST(FileUtil, StagedOutputsCommitAllOrNothing) {
  const fs::path dir = testing::MakeTempDir("staged_all_or_nothing");
  const fs::path out = dir / "out";
  fs::create_directories(out / "b_views");
  for (const char* name : {"a.exr", "c.exr"}) std::ofstream(out / name) << "old";
  std::ofstream(out / "b_views" / "v.txt") << "old";
  const auto immutable = [](const fs::path& p, bool on) {
    return std::system(("chattr " + std::string(on ? "+i " : "-i ") + p.string() + " 2>/dev/null").c_str()) == 0;
  };
  if (!immutable(out / "c.exr", true)) GTEST_SKIP() << "chattr +i is not possible here (needs root and ext4 or alike)";
  const auto expect_old = [&](const std::string& when) {
    EXPECT_EQ(*ReadTextFile(out / "a.exr"), "old") << when;
    EXPECT_EQ(*ReadTextFile(out / "b_views" / "v.txt"), "old") << when;
    EXPECT_FALSE(fs::exists(out / "b_views" / "w.txt")) << when;
    EXPECT_EQ(*ReadTextFile(out / "c.exr"), "old") << when;
    EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 4) << when;  // + staging
  };
  {  // c.exr cannot be moved aside, after a.exr and b_views were.
    auto staged = StagedOutputDir::Make(out, StagedOutputDir::Mode::kReplaceEntries);
    ASSERT_TRUE(staged.ok());
    for (const char* name : {"a.exr", "c.exr"}) std::ofstream(staged->path() / name) << "new";
    fs::create_directory(staged->path() / "b_views");
    std::ofstream(staged->path() / "b_views" / "w.txt") << "new";
    const Status committed = staged->Commit();
    EXPECT_EQ(committed.code(), StatusCode::kIoError);
    EXPECT_NE(committed.message().find("c.exr: cannot move the previous output aside (nothing was replaced)"),
              std::string::npos)
        << committed.message();
    expect_old("aside");
  }
  immutable(out / "c.exr", false);
  {  // The new c.exr cannot be moved in, after the new a.exr and b_views were.
    auto staged = StagedOutputDir::Make(out, StagedOutputDir::Mode::kReplaceEntries);
    ASSERT_TRUE(staged.ok());
    for (const char* name : {"a.exr", "c.exr"}) std::ofstream(staged->path() / name) << "new";
    fs::create_directory(staged->path() / "b_views");
    std::ofstream(staged->path() / "b_views" / "w.txt") << "new";
    ASSERT_TRUE(immutable(staged->path() / "c.exr", true));
    const Status committed = staged->Commit();
    immutable(staged->path() / "c.exr", false);  // so that the staging folder can be removed
    EXPECT_NE(committed.message().find("c.exr: cannot move the new output into place (the previous outputs were put "
                                       "back)"),
              std::string::npos)
        << committed.message();
    expect_old("in");
  }
  EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 3);  // no staging left
}

TEST(FileUtil, StagedOutputsReplaceOnlyOnCommit) {
  const fs::path dir = testing::MakeTempDir("staged");
  const fs::path out = dir / "out";
  fs::create_directories(out / "views");
  std::ofstream(out / "normals.exr") << "good";
  std::ofstream(out / "views" / "old.txt") << "good";
  std::ofstream(out / "notes.txt") << "the user's";
  {
    // A failed run: destroyed uncommitted, it leaves the folder exactly as it was.
    auto staged = StagedOutputDir::Make(out, StagedOutputDir::Mode::kReplaceEntries);
    ASSERT_TRUE(staged.ok()) << staged.status().ToString();
    std::ofstream(staged->path() / "normals.exr") << "bad";
  }
  EXPECT_EQ(*ReadTextFile(out / "normals.exr"), "good");
  EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 3);
  {
    auto staged = StagedOutputDir::Make(out, StagedOutputDir::Mode::kReplaceEntries);
    ASSERT_TRUE(staged.ok());
    std::ofstream(staged->path() / "normals.exr") << "new";
    fs::create_directory(staged->path() / "views");
    std::ofstream(staged->path() / "views" / "new.txt") << "new";
    ASSERT_TRUE(staged->Commit().ok());
  }
  EXPECT_EQ(*ReadTextFile(out / "normals.exr"), "new");
  EXPECT_TRUE(fs::exists(out / "views" / "new.txt"));
  EXPECT_FALSE(fs::exists(out / "views" / "old.txt"));        // an output folder is replaced whole
  EXPECT_EQ(*ReadTextFile(out / "notes.txt"), "the user's");  // what is not an output stays
  EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 3);  // no staging left

  // A folder the command owns is replaced whole; CommitAs keeps a failed run beside it.
  const fs::path calib = dir / "calib";
  fs::create_directories(calib);
  std::ofstream(calib / "lights.json") << "good";
  {
    auto staged = StagedOutputDir::Make(calib, StagedOutputDir::Mode::kReplaceFolder);
    ASSERT_TRUE(staged.ok());
    std::ofstream(staged->path() / "calibration.json") << "unusable";
    ASSERT_TRUE(staged->CommitAs(dir / "calib.failed").ok());
  }
  EXPECT_EQ(*ReadTextFile(calib / "lights.json"), "good");
  EXPECT_EQ(*ReadTextFile(dir / "calib.failed" / "calibration.json"), "unusable");
  {
    auto staged = StagedOutputDir::Make(calib, StagedOutputDir::Mode::kReplaceFolder);
    ASSERT_TRUE(staged.ok());
    std::ofstream(staged->path() / "calibration.json") << "usable";
    ASSERT_TRUE(staged->Commit().ok());
  }
  EXPECT_FALSE(fs::exists(calib / "lights.json"));
  EXPECT_EQ(*ReadTextFile(calib / "calibration.json"), "usable");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 3);  // out, calib, calib.failed
}

// Issue 16: an atomic write over a symlinked file (a session's rig.toml linked elsewhere)
// replaces the link by the new file; the link's target is never written.
TEST(WriteFileAtomic, ReplacesASymlinkNotItsTarget) {
  const fs::path dir = testing::MakeTempDir("atomic_link");
  std::ofstream(dir / "theirs.toml") << "their profile";
  fs::create_symlink(dir / "theirs.toml", dir / "rig.toml");
  ASSERT_TRUE(WriteFileAtomic(dir / "rig.toml", "our profile").ok());
  EXPECT_FALSE(fs::is_symlink(dir / "rig.toml"));
  EXPECT_EQ(*ReadTextFile(dir / "rig.toml"), "our profile");
  EXPECT_EQ(*ReadTextFile(dir / "theirs.toml"), "their profile");
}

// Issue 16: an output folder (a session's calib/, an output entry such as views/) that is a
// symlink out of where the command writes: the commit fails naming it, and nothing in the
// symlink's target is written, replaced or removed.
TEST(StagedOutputDir, AnOutputLinkedElsewhereIsNeverWrittenThrough) {
  const fs::path dir = testing::MakeTempDir("staged_link");
  const fs::path outside = dir / "outside";
  fs::create_directories(outside);
  std::ofstream(outside / "someone.txt") << "theirs";
  fs::create_directories(dir / "session");
  fs::create_directory_symlink(outside, dir / "session" / "calib");
  {
    auto staged = StagedOutputDir::Make(dir / "session" / "calib", StagedOutputDir::Mode::kReplaceFolder);
    ASSERT_TRUE(staged.ok());
    std::ofstream(staged->path() / "lights.json") << "new";
    const Status commit = staged->Commit();
    ASSERT_FALSE(commit.ok());
    EXPECT_NE(commit.message().find("calib"), std::string::npos) << commit.message();
  }
  fs::create_directories(dir / "out");
  fs::create_directory_symlink(outside, dir / "out" / "views");
  {
    auto staged = StagedOutputDir::Make(dir / "out", StagedOutputDir::Mode::kReplaceEntries);
    ASSERT_TRUE(staged.ok());
    fs::create_directories(staged->path() / "views");
    std::ofstream(staged->path() / "views" / "000.txt") << "new";
    EXPECT_FALSE(staged->Commit().ok());
  }
  EXPECT_EQ(*ReadTextFile(outside / "someone.txt"), "theirs");
  EXPECT_EQ(std::distance(fs::directory_iterator(outside), fs::directory_iterator()), 1);
  EXPECT_TRUE(fs::is_symlink(dir / "session" / "calib"));  // the link itself is left as it was
  for (const fs::path& folder : {dir / "session", dir / "out"}) {
    for (const auto& entry : fs::directory_iterator(folder)) {
      EXPECT_EQ(entry.path().filename().string().find(".merge23d-"), std::string::npos) << entry.path();
    }
  }
}

}  // namespace
}  // namespace m23
