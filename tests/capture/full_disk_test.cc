// A capture whose disk fills up in the middle of a session: the test mounts a small tmpfs (root
// only; skipped with a message otherwise) and captures on the virtual rig into it. The capture must
// stop with a message naming the session folder and the lack of space, every frame it recorded
// whole with its checksum, and nothing half-written under frames/ that could pass for a frame;
// once the filesystem is grown, `--resume` completes the session with every frame exactly once.
// Then `process` on a disk with 64 KB left: the step fails whole, naming the folder that is full,
// and the next run, with space again, completes.
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>

#include "capture/capture_job.h"
#include "capture/session/session.h"
#include "core/file_util.h"
#include "tests/testing/testing.h"
#include "tests/testing/virtual_rig.h"

namespace m23 {
namespace {

namespace fs = std::filesystem;

// A tmpfs of `size` (mount(8)'s form, "700k") at `dir`, unmounted by the destructor.
class TmpfsMount {
 public:
  TmpfsMount(const fs::path& dir, const std::string& size) : dir_(dir) {
    fs::create_directories(dir);
    if (::mount("tmpfs", dir.c_str(), "tmpfs", 0, ("size=" + size).c_str()) != 0) {
      error_ = std::strerror(errno);
    }
  }
  ~TmpfsMount() {
    if (error_.empty()) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  const std::string& error() const { return error_; }
  bool Resize(const std::string& size) {
    return ::mount(nullptr, dir_.c_str(), nullptr, MS_REMOUNT, ("size=" + size).c_str()) == 0;
  }

 private:
  fs::path dir_;
  std::string error_;
};

// Every regular file under `dir`, relative to `base`.
std::set<std::string> FilesUnder(const fs::path& dir, const fs::path& base) {
  std::set<std::string> files;
  std::error_code error;
  for (auto it = fs::recursive_directory_iterator(dir, error); !error && it != fs::recursive_directory_iterator();
       it.increment(error)) {
    if (it->is_regular_file()) files.insert(fs::relative(it->path(), base).string());
  }
  return files;
}

std::set<std::string> RecordedFiles(const Session& session) {
  std::set<std::string> files;
  for (const FrameRecord& frame : session.frames())
    for (const FrameFile& file : frame.files) files.insert(file.path);
  return files;
}

TEST(FullDisk, CaptureStopsNamingTheFolderAndResumesOnceThereIsSpace) {
  if (::geteuid() != 0) GTEST_SKIP() << "mounting the small tmpfs this test fills needs root";
  const fs::path dir = testing::MakeTempDir("full_disk");
  const fs::path rig = dir / "rig.toml";
  // 2 views x (ambient + 4 LEDs) of 320 x 240: 10 frames of 461 KB. The download refuses a frame
  // unless 1 MiB would be left after it, so 2600 KB hold 3 frames.
  ASSERT_TRUE(WriteFileAtomic(rig, testing::SmallVirtualRig("[0, 3, 12, 18]", 2,
                                                            "object = \"sphere\"\nwidth_px = 320\nheight_px = "
                                                            "240\nfocal_px = 750\nsamples_per_pixel = 1\n"))
                  .ok());
  TmpfsMount disk(dir / "disk", "2600k");
  if (!disk.error().empty()) GTEST_SKIP() << "cannot mount a tmpfs here: " << disk.error();
  const fs::path session_dir = dir / "disk" / "session";

  CaptureJobOptions job;
  job.rig_file = rig;
  job.session_dir = session_dir;
  job.render_executable = M23_MERGE23D;
  job.install_signals = false;
  const CaptureSessionResult full = RunCaptureJob(job);
  ASSERT_FALSE(full.usable()) << "2600 KB held the whole session? " << full.message;
  const std::string message = full.status.message() + " | " + full.message;
  EXPECT_NE(message.find(session_dir.string()), std::string::npos) << message;
  EXPECT_TRUE(message.find("no space left") != std::string::npos ||
              message.find("No space left") != std::string::npos || message.find("disk full") != std::string::npos)
      << message;
  EXPECT_GT(full.frames_captured, 0) << message;
  EXPECT_LT(full.frames_captured, full.frames_total) << message;

  {  // What was recorded is whole (LoadSession checks every checksum), and nothing else is there.
    const StatusOr<Session> stopped = LoadSession(session_dir);
    ASSERT_TRUE(stopped.ok()) << stopped.status().ToString();
    EXPECT_NE(stopped->status(), SessionStatus::kComplete);
    EXPECT_EQ(static_cast<int>(stopped->frames().size()), full.frames_captured);
    EXPECT_EQ(FilesUnder(session_dir / "frames", session_dir), RecordedFiles(*stopped));
  }

  ASSERT_TRUE(disk.Resize("32m")) << std::strerror(errno);
  job.rig_file.clear();
  job.resume = true;
  const CaptureSessionResult resumed = RunCaptureJob(job);
  ASSERT_TRUE(resumed.usable()) << resumed.message;
  EXPECT_EQ(resumed.frames_skipped, full.frames_captured);
  EXPECT_EQ(resumed.frames_skipped + resumed.frames_captured, resumed.frames_total);
  const StatusOr<Session> complete = LoadSession(session_dir);
  ASSERT_TRUE(complete.ok()) << complete.status().ToString();
  EXPECT_EQ(complete->status(), SessionStatus::kComplete);
  EXPECT_EQ(static_cast<int>(complete->frames().size()), resumed.frames_total);
  EXPECT_EQ(FilesUnder(session_dir / "frames", session_dir), RecordedFiles(*complete));
  std::printf("full disk after %d of %d frames: %s\n", full.frames_captured, full.frames_total,
              full.status.message().c_str());
}

// `process` on a session whose disk has almost no space left: the step that cannot write fails,
// naming what it could not write, no step is left half-written and nothing earlier is lost; once
// there is space again the next run completes from that step.
TEST(FullDisk, ProcessFailsAStepWholeAndResumesOnceThereIsSpace) {
  if (::geteuid() != 0) GTEST_SKIP() << "mounting the small tmpfs this test fills needs root";
  const fs::path dir = testing::MakeTempDir("full_disk_process");
  ASSERT_TRUE(WriteFileAtomic(dir / "rig.toml", testing::ProcessingTestRig()).ok());
  TmpfsMount disk(dir / "disk", "64m");
  if (!disk.error().empty()) GTEST_SKIP() << "cannot mount a tmpfs here: " << disk.error();
  const fs::path session = dir / "disk" / "session";
  CaptureJobOptions job;
  job.rig_file = dir / "rig.toml";
  job.session_dir = session;
  job.render_executable = M23_MERGE23D;
  job.install_signals = false;
  ASSERT_TRUE(RunCaptureJob(job).usable());
  // Fill the disk but for 64 KB: the frames are read, the first output that does not fit fails.
  const uintmax_t free_bytes = fs::space(dir / "disk").available;
  ASSERT_GT(free_bytes, 64u << 10);
  {
    std::ofstream filler(dir / "disk" / "filler", std::ios::binary);
    const std::string block(1 << 16, 'x');
    for (uintmax_t written = 0; written + (64u << 10) + block.size() <= free_bytes; written += block.size())
      filler.write(block.data(), static_cast<std::streamsize>(block.size()));
  }
  const std::string command = std::string(M23_MERGE23D) + " --log-level warn process " + session.string() + " > " +
                              (dir / "out.txt").string() + " 2>&1";
  const int failed = std::system(command.c_str());
  const std::string out = ReadTextFile(dir / "out.txt").ok() ? *ReadTextFile(dir / "out.txt") : "";
  EXPECT_NE(failed, 0) << out;
  EXPECT_TRUE(out.find("No space left") != std::string::npos || out.find("no space left") != std::string::npos ||
              out.find("disk full") != std::string::npos)
      << out;
  // No temporary step folder is left, and every step folder there has its stamp (it is whole).
  const fs::path run = session / "processed" / "default";
  for (const auto& entry : fs::directory_iterator(run)) {
    const std::string name = entry.path().filename().string();
    EXPECT_NE(name[0], '.') << "left behind: " << name;
    if (entry.is_directory()) {
      EXPECT_TRUE(fs::exists(entry.path() / "stamp.json")) << name << " is not whole";
    }
  }
  fs::remove(dir / "disk" / "filler");
  ASSERT_EQ(std::system(command.c_str()), 0) << *ReadTextFile(dir / "out.txt");
  for (const char* step : {"calibrate", "ps", "align", "merge", "report"}) {
    EXPECT_TRUE(fs::exists(run / step / "stamp.json")) << step;
  }
  const size_t failed_at = out.find("failed:");
  std::printf("process with 64 KB left: %s\n", out.substr(failed_at, out.find('\n', failed_at) - failed_at).c_str());
}
}  // namespace
}  // namespace m23
