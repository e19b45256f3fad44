// The session store: round trip, the validation errors of LoadSession (each naming its entry),
// the journal's torn last line, and what Resume cleans up.
#include <gtest/gtest.h>

#include <fstream>

#include "capture/session/session.h"
#include "core/file_util.h"
#include "core/hash.h"
#include "core/time.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

SessionHeader TestHeader() {
  SessionHeader header;
  header.rig_name = "test-rig";
  header.camera = {"merge23d Fake DSLR", "fake:", {{"iso", "200"}}};
  header.views = {
      {0, "front",
       Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY())), Eigen::Vector3d(0.01, -0.02, 0.6)),
       true},
      {1, "back", std::nullopt, true}};
  header.lights = {{0, "led00", LightKind::kLed, Eigen::Vector3d(0, 0, -1), Eigen::Vector3d(0.1, -0.2, 0.3)},
                   {5, "led05", LightKind::kLed, std::nullopt, std::nullopt},
                   {7, "flash", LightKind::kFlash, std::nullopt, std::nullopt}};
  return header;
}

// Writes a frame's file into place and records it (`highlight`: as a highlight frame).
Status AddFrame(SessionWriter* writer, int view, int light, const std::string& bytes, bool highlight = false) {
  const std::string relative = SessionWriter::FramePath(view, light, ".JPG", highlight);
  const fs::path dir = writer->session().dir();
  M23_RETURN_IF_ERROR(WriteFileAtomic(dir / relative, bytes));
  FrameRecord frame;
  frame.view = view;
  frame.light = light;
  frame.highlight = highlight;
  frame.files = {{relative, Sha256OfBytes(bytes), bytes.size()}};
  frame.exposure.exposure_s = 1.0 / 60;
  frame.exposure.high_level = 1000 + light;
  frame.capture_time = UtcTimestampNow();
  return writer->AppendFrame(frame);
}

// A complete session of 2 views x (ambient + 3 lights) in `dir`.
void MakeSession(const fs::path& dir) {
  auto writer = SessionWriter::Create(dir, TestHeader(), "name = \"test-rig\"\n");
  ASSERT_TRUE(writer.ok()) << writer.status().ToString();
  for (int v = 0; v < 2; ++v)
    for (int light : {kAmbientLight, 0, 5, 7}) {
      ASSERT_TRUE(AddFrame(writer->get(), v, light, "frame " + std::to_string(v) + "/" + std::to_string(light)).ok());
    }
  ASSERT_TRUE((*writer)->SetStatus(SessionStatus::kComplete).ok());
}

// Edits session.json through `edit` and returns LoadSession's error message.
std::string LoadAfterEdit(const fs::path& dir, const std::function<void(Json&)>& edit) {
  const std::string original = *ReadTextFile(dir / "session.json");
  Json manifest = Json::parse(original);
  edit(manifest);
  EXPECT_TRUE(WriteJsonFile(dir / "session.json", manifest).ok());
  fs::remove(dir / "journal.jsonl");  // the manifest alone: the journal would replay the originals
  auto loaded = LoadSession(dir);
  EXPECT_FALSE(loaded.ok());
  EXPECT_TRUE(WriteFileAtomic(dir / "session.json", original).ok());  // the next edit starts afresh
  return loaded.ok() ? "" : loaded.status().message();
}

TEST(SessionStore, RoundTrip) {
  const fs::path dir = testing::MakeTempDir("store");
  MakeSession(dir);
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_EQ(session->status(), SessionStatus::kComplete);
  EXPECT_EQ(session->header().rig_name, "test-rig");
  EXPECT_EQ(session->header().camera.settings.at("iso"), "200");
  ASSERT_EQ(session->lights().size(), 3u);
  EXPECT_EQ(session->lights()[0].nominal_direction->z(), -1);
  ASSERT_TRUE(session->lights()[0].nominal_position);  // the near-light model's distance, recorded
  EXPECT_EQ(*session->lights()[0].nominal_position, Eigen::Vector3d(0.1, -0.2, 0.3));
  EXPECT_FALSE(session->lights()[1].nominal_direction);
  EXPECT_FALSE(session->lights()[1].nominal_position);
  EXPECT_EQ(session->FindLight(7)->kind, LightKind::kFlash);
  // Each view's nominal pose as the rig knew it (to 1e-12: the file holds a rotation matrix).
  const ViewInfo& front = session->views()[0];
  ASSERT_TRUE(front.nominal_cam_from_world);
  EXPECT_LT(
      front.nominal_cam_from_world->rotation.angularDistance(TestHeader().views[0].nominal_cam_from_world->rotation),
      1e-12);
  EXPECT_LT((front.nominal_cam_from_world->translation - Eigen::Vector3d(0.01, -0.02, 0.6)).norm(), 1e-15);
  EXPECT_TRUE(front.tied);
  EXPECT_FALSE(session->views()[1].nominal_cam_from_world);
  ASSERT_EQ(session->frames().size(), 8u);
  EXPECT_EQ(session->FramesOfView(1).size(), 4u);
  const FrameRecord* frame = session->FindFrame(1, 5);
  ASSERT_NE(frame, nullptr);
  EXPECT_EQ(frame->Key(), "v01/l05");
  EXPECT_EQ(frame->files[0].path, "frames/v01/l05.jpg");
  EXPECT_EQ(*ReadTextFile(session->PathOf(frame->files[0])), "frame 1/5");
  EXPECT_EQ(session->FindFrame(0, kAmbientLight)->files[0].path, "frames/v00/ambient.jpg");
  EXPECT_EQ(*ReadTextFile(dir / "rig.toml"), "name = \"test-rig\"\n");
  EXPECT_TRUE(session->unreferenced_files().empty());
  // The manifest alone (journal gone) holds the same.
  fs::remove(dir / "journal.jsonl");
  auto manifest_only = LoadSession(dir);
  ASSERT_TRUE(manifest_only.ok()) << manifest_only.status().ToString();
  EXPECT_EQ(manifest_only->frames(), session->frames());
}

TEST(SessionStore, JournalIsReplayedOverALaggingManifest) {
  const fs::path dir = testing::MakeTempDir("store");
  auto writer = SessionWriter::Create(dir, TestHeader(), "");
  ASSERT_TRUE(writer.ok());
  ASSERT_TRUE(AddFrame(writer->get(), 0, kAmbientLight, "a").ok());
  ASSERT_TRUE(AddFrame(writer->get(), 0, 0, "b").ok());
  // The manifest still says no frames (it is rewritten at milestones only).
  EXPECT_TRUE(ReadJsonFile(dir / "session.json")->at("frames").empty());
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_EQ(session->frames().size(), 2u);
  EXPECT_EQ(session->status(), SessionStatus::kRunning);
}

TEST(SessionStore, UnknownSchemaVersion) {
  const fs::path dir = testing::MakeTempDir("store");
  MakeSession(dir);
  const std::string error = LoadAfterEdit(dir, [](Json& j) { j["schema_version"] = 2; });
  EXPECT_NE(error.find("session.json: unknown schema_version 2"), std::string::npos) << error;
}

TEST(SessionStore, PathsLeavingTheSession) {
  const fs::path dir = testing::MakeTempDir("store");
  MakeSession(dir);
  std::string error = LoadAfterEdit(dir, [](Json& j) { j["frames"][3]["files"][0]["path"] = "/etc/passwd"; });
  EXPECT_NE(error.find("session.json: frames[3] (v00/l07): path /etc/passwd is absolute"), std::string::npos) << error;
  error = LoadAfterEdit(dir, [](Json& j) { j["frames"][2]["files"][0]["path"] = "frames/../../secret.jpg"; });
  EXPECT_NE(error.find("frames[2] (v00/l05): path frames/../../secret.jpg leaves the session folder (..)"),
            std::string::npos)
      << error;
  // A symlink inside frames/ that points out of the session.
  const fs::path outside = testing::MakeTempDir("outside");
  ASSERT_TRUE(WriteFileAtomic(outside / "l05.jpg", "frame 0/5").ok());
  fs::remove_all(dir / "frames/v00");
  fs::create_directory_symlink(fs::absolute(outside), dir / "frames/v00");
  error = LoadAfterEdit(dir, [](Json&) {});
  EXPECT_NE(error.find("leaves the session folder through a symlink"), std::string::npos) << error;
  EXPECT_NE(error.find("session.json: frames[0] (v00/ambient)"), std::string::npos) << error;
}

TEST(SessionStore, MissingOrAlteredFrame) {
  const fs::path dir = testing::MakeTempDir("store");
  MakeSession(dir);
  // Altered, same size: only the checksum tells. Found through the journal and the manifest.
  ASSERT_TRUE(WriteFileAtomic(dir / "frames/v01/l05.jpg", "frame 1/6").ok());
  auto loaded = LoadSession(dir);
  ASSERT_FALSE(loaded.ok());
  EXPECT_EQ(loaded.status().message(), "session.json: frames[6] (v01/l05): sha256 mismatch for frames/v01/l05.jpg");
  ASSERT_TRUE(WriteFileAtomic(dir / "frames/v01/l05.jpg", "frame 1/5").ok());
  ASSERT_TRUE(LoadSession(dir).ok());
  fs::remove(dir / "frames/v00/l00.jpg");
  loaded = LoadSession(dir);
  ASSERT_FALSE(loaded.ok());
  EXPECT_EQ(loaded.status().message(), "session.json: frames[1] (v00/l00): missing frame file frames/v00/l00.jpg");
  // Resuming does not paper over a recorded frame that is gone.
  EXPECT_FALSE(SessionWriter::Resume(dir).ok());
}

TEST(SessionStore, FrameOfAnUnknownLightOrView) {
  const fs::path dir = testing::MakeTempDir("store");
  MakeSession(dir);
  std::string error = LoadAfterEdit(dir, [](Json& j) { j["frames"][2]["light"] = 6; });
  EXPECT_NE(error.find("session.json: frames[2] (v00/l06): light 6 is not in the lights list"), std::string::npos)
      << error;
  error = LoadAfterEdit(dir, [](Json& j) { j["frames"][2]["view"] = 4; });
  EXPECT_NE(error.find("session.json: frames[2] (v04/l05): view 4 is not in the views list"), std::string::npos)
      << error;
}

TEST(SessionStore, DuplicateFrameEntries) {
  const fs::path dir = testing::MakeTempDir("store");
  MakeSession(dir);
  const std::string error = LoadAfterEdit(dir, [](Json& j) { j["frames"].push_back(j["frames"][6]); });
  EXPECT_NE(error.find("session.json: frames[8] (v01/l05): duplicate frame entry (also session.json: frames[6])"),
            std::string::npos)
      << error;
  // The same frame journaled twice.
  const fs::path dir2 = testing::MakeTempDir("store");
  MakeSession(dir2);
  const std::string journal = *ReadTextFile(dir2 / "journal.jsonl");
  const size_t start = journal.find("{\"frame\"");
  ASSERT_NE(start, std::string::npos);
  const std::string line = journal.substr(start, journal.find('\n', start) + 1 - start);
  std::ofstream(dir2 / "journal.jsonl", std::ios::app) << line;
  auto loaded = LoadSession(dir2);
  ASSERT_FALSE(loaded.ok());
  EXPECT_NE(loaded.status().message().find("journal.jsonl: line 11 (v00/ambient): duplicate frame entry"),
            std::string::npos)
      << loaded.status().message();
}

TEST(SessionStore, BadLightsAndViews) {
  const fs::path dir = testing::MakeTempDir("store");
  MakeSession(dir);
  std::string error = LoadAfterEdit(dir, [](Json& j) { j["lights"][1]["channel"] = 0; });
  EXPECT_NE(error.find("session.json: lights[1]: duplicate channel 0"), std::string::npos) << error;
  error = LoadAfterEdit(dir, [](Json& j) { j["lights"][2]["kind"] = "laser"; });
  EXPECT_NE(error.find("session.json: lights[2]: kind: unknown light kind 'laser'"), std::string::npos) << error;
  error = LoadAfterEdit(dir, [](Json& j) { j["lights"][0]["nominal_position"] = {0.1, "up", 0.3}; });
  EXPECT_NE(error.find("session.json: lights[0]: 'nominal_position' must be an array of 3 numbers"), std::string::npos)
      << error;
  error = LoadAfterEdit(dir, [](Json& j) { j["views"][1]["index"] = 3; });
  EXPECT_NE(error.find("session.json: views[1]: index 3, expected 1"), std::string::npos) << error;
  error = LoadAfterEdit(dir, [](Json& j) { j["views"][0]["nominal_cam_from_world"]["translation"] = "far"; });
  EXPECT_NE(error.find("session.json: views[0]: nominal_cam_from_world"), std::string::npos) << error;
}

TEST(SessionStore, TornJournalLineIsIgnoredAndDroppedOnResume) {
  const fs::path dir = testing::MakeTempDir("store");
  {
    auto writer = SessionWriter::Create(dir, TestHeader(), "");
    ASSERT_TRUE(writer.ok());
    ASSERT_TRUE(AddFrame(writer->get(), 0, kAmbientLight, "a").ok());
    ASSERT_TRUE(AddFrame(writer->get(), 0, 0, "b").ok());
  }
  // A crash in the middle of the third frame's line: its file is in place, its line cut short.
  ASSERT_TRUE(WriteFileAtomic(dir / "frames/v00/l05.jpg", "c").ok());
  std::ofstream(dir / "journal.jsonl", std::ios::app) << "{\"frame\":{\"view\":0,\"light\":5,\"fil";
  auto session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_TRUE(session->journal_torn_tail());
  EXPECT_EQ(session->frames().size(), 2u);
  EXPECT_EQ(session->unreferenced_files(), std::vector<std::string>{"frames/v00/l05.jpg"});
  {
    auto writer = SessionWriter::Resume(dir);
    ASSERT_TRUE(writer.ok()) << writer.status().ToString();
    EXPECT_FALSE(fs::exists(dir / "frames/v00/l05.jpg")) << "an unjournaled frame file is removed, to be retaken";
    ASSERT_TRUE(AddFrame(writer->get(), 0, 5, "c2").ok());
  }
  session = LoadSession(dir);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  EXPECT_FALSE(session->journal_torn_tail());
  EXPECT_EQ(session->frames().size(), 3u);
  EXPECT_EQ(*ReadTextFile(session->PathOf(session->FindFrame(0, 5)->files[0])), "c2");
  // A bad line before the last is corruption, not a crash.
  std::string journal = *ReadTextFile(dir / "journal.jsonl");
  journal.insert(journal.find('\n') + 1, "garbage\n");
  ASSERT_TRUE(WriteFileAtomic(dir / "journal.jsonl", journal).ok());
  auto corrupted = LoadSession(dir);
  ASSERT_FALSE(corrupted.ok());
  EXPECT_NE(corrupted.status().message().find("journal.jsonl: line 2: not a JSON object"), std::string::npos)
      << corrupted.status().message();
}

TEST(SessionStore, CreateRefusesAnExistingSessionOrForeignFolder) {
  const fs::path dir = testing::MakeTempDir("store");
  MakeSession(dir);
  auto again = SessionWriter::Create(dir, TestHeader(), "");
  ASSERT_FALSE(again.ok());
  EXPECT_NE(again.status().message().find("already holds a session"), std::string::npos);
  const fs::path foreign = testing::MakeTempDir("store");
  ASSERT_TRUE(WriteFileAtomic(foreign / "notes.txt", "mine").ok());
  auto refused = SessionWriter::Create(foreign, TestHeader(), "");
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("not empty (notes.txt)"), std::string::npos);
  // What a Create() killed before session.json leaves behind is written over.
  const fs::path crashed = testing::MakeTempDir("store");
  ASSERT_TRUE(WriteFileAtomic(crashed / "rig.toml", "old").ok());
  ASSERT_TRUE(WriteFileAtomic(crashed / "journal.jsonl", "{\"type\":\"run\"}\n").ok());
  ASSERT_TRUE(EnsureDirectory(crashed / "frames").ok());
  EXPECT_TRUE(SessionWriter::Create(crashed, TestHeader(), "new").ok());
  EXPECT_EQ(*ReadTextFile(crashed / "rig.toml"), "new");
}

TEST(SessionStore, ResumeAndCreateNeverFollowALinkOutOfTheSession) {
  const fs::path base = testing::MakeTempDir("store");
  const fs::path outside = base / "elsewhere";
  ASSERT_TRUE(WriteFileAtomic(outside / "v00" / "l00.jpg", "someone's photo").ok());
  ASSERT_TRUE(WriteFileAtomic(outside / "journal.jsonl", "someone's log").ok());
  // Resume of a session, no frame recorded yet, whose frames/ leads out: the files over there
  // look unreferenced, and must not be removed.
  const fs::path dir = base / "session";
  ASSERT_TRUE(SessionWriter::Create(dir, TestHeader(), "").ok());
  fs::remove_all(dir / "frames");
  fs::create_directory_symlink(outside, dir / "frames");
  auto resumed = SessionWriter::Resume(dir);
  ASSERT_FALSE(resumed.ok());
  EXPECT_NE(resumed.status().message().find("outside"), std::string::npos) << resumed.status().message();
  // The same one level down, and for the journal (appended in place).
  fs::remove(dir / "frames");
  fs::create_directories(dir / "frames");
  fs::create_directory_symlink(outside / "v00", dir / "frames" / "v00");
  EXPECT_FALSE(SessionWriter::Resume(dir).ok());
  fs::remove(dir / "frames" / "v00");
  fs::remove(dir / "journal.jsonl");
  fs::create_symlink(outside / "journal.jsonl", dir / "journal.jsonl");
  EXPECT_FALSE(SessionWriter::Resume(dir).ok());
  // A new session whose (empty) frames/ leads out.
  const fs::path fresh = base / "fresh";
  fs::create_directories(fresh);
  fs::create_directories(base / "empty-elsewhere");
  fs::create_directory_symlink(base / "empty-elsewhere", fresh / "frames");
  EXPECT_FALSE(SessionWriter::Create(fresh, TestHeader(), "").ok());
  EXPECT_EQ(*ReadTextFile(outside / "v00" / "l00.jpg"), "someone's photo");
  EXPECT_EQ(*ReadTextFile(outside / "journal.jsonl"), "someone's log");
  EXPECT_TRUE(fs::is_empty(base / "empty-elsewhere"));
}

// The files a session rewrites whole (session.json, and rig.toml at creation) are replaced by
// rename: a link in their place is replaced, never written through.
TEST(SessionStore, ManifestAndProfileLinksAreReplacedNotWrittenThrough) {
  const fs::path base = testing::MakeTempDir("store");
  const fs::path dir = base / "session";
  MakeSession(dir);
  const fs::path outside = base / "elsewhere";
  fs::create_directories(outside);
  fs::copy_file(dir / "session.json", outside / "session.json");
  const std::string manifest = *ReadTextFile(outside / "session.json");
  fs::remove(dir / "session.json");
  fs::create_symlink(outside / "session.json", dir / "session.json");
  {
    auto resumed = SessionWriter::Resume(dir);  // reads through the link, then rewrites the manifest
    ASSERT_TRUE(resumed.ok()) << resumed.status().ToString();
    ASSERT_TRUE((*resumed)->SetStatus(SessionStatus::kComplete).ok());
  }
  EXPECT_FALSE(fs::is_symlink(dir / "session.json"));
  EXPECT_EQ(*ReadTextFile(outside / "session.json"), manifest);
  ASSERT_TRUE(LoadSession(dir).ok());

  const fs::path fresh = base / "fresh";
  fs::create_directories(fresh);
  ASSERT_TRUE(WriteFileAtomic(outside / "rig.toml", "someone's profile").ok());
  fs::create_symlink(outside / "rig.toml", fresh / "rig.toml");
  ASSERT_TRUE(SessionWriter::Create(fresh, TestHeader(), "ours").ok());
  EXPECT_EQ(*ReadTextFile(fresh / "rig.toml"), "ours");
  EXPECT_EQ(*ReadTextFile(outside / "rig.toml"), "someone's profile");
}

TEST(SessionStore, AppendFrameRejectsDuplicatesAndUnknownLights) {
  const fs::path dir = testing::MakeTempDir("store");
  auto writer = SessionWriter::Create(dir, TestHeader(), "");
  ASSERT_TRUE(writer.ok());
  ASSERT_TRUE(AddFrame(writer->get(), 0, 0, "a").ok());
  const Status duplicate = AddFrame(writer->get(), 0, 0, "a");
  EXPECT_NE(duplicate.message().find("(v00/l00): already recorded"), std::string::npos) << duplicate.message();
  const Status unknown = AddFrame(writer->get(), 0, 3, "a");
  EXPECT_NE(unknown.message().find("(v00/l03): light 3 is not in the lights list"), std::string::npos)
      << unknown.message();
}

// Highlight frames (a second, short exposure of a light) are frames of their own: recorded beside
// the lit frame of the same light, read back from the journal and from the manifest, not among a
// view's frames, and only in a session that has a highlight shutter.
TEST(SessionStore, HighlightFramesBesideTheLitFrames) {
  const fs::path dir = testing::MakeTempDir("store");
  SessionHeader header = TestHeader();
  header.camera.highlight_shutter = "1/8000";
  {
    auto writer = SessionWriter::Create(dir, header, "");
    ASSERT_TRUE(writer.ok()) << writer.status().ToString();
    ASSERT_TRUE(AddFrame(writer->get(), 0, kAmbientLight, "ambient").ok());
    ASSERT_TRUE(AddFrame(writer->get(), 0, 5, "lit").ok());
    ASSERT_TRUE(AddFrame(writer->get(), 0, kAmbientLight, "ambient short", true).ok());
    ASSERT_TRUE(AddFrame(writer->get(), 0, 5, "lit short", true).ok());
    const Status twice = AddFrame(writer->get(), 0, 5, "lit short", true);
    EXPECT_NE(twice.message().find("(v00/l05-highlight): already recorded"), std::string::npos) << twice.message();
  }
  for (const bool from_manifest : {false, true}) {  // the journal alone, then the manifest alone
    if (from_manifest) {
      auto writer = SessionWriter::Resume(dir);
      ASSERT_TRUE(writer.ok()) << writer.status().ToString();
      ASSERT_TRUE((*writer)->SetStatus(SessionStatus::kComplete).ok());
      fs::remove(dir / "journal.jsonl");
    }
    auto session = LoadSession(dir);
    ASSERT_TRUE(session.ok()) << session.status().ToString();
    EXPECT_EQ(session->header().camera.highlight_shutter, "1/8000");
    EXPECT_EQ(session->frames().size(), 4u);
    ASSERT_EQ(session->FramesOfView(0).size(), 2u);
    for (const FrameRecord* f : session->FramesOfView(0)) EXPECT_FALSE(f->highlight);
    const FrameRecord* lit = session->FindFrame(0, 5);
    const FrameRecord* shorter = session->FindFrame(0, 5, true);
    ASSERT_TRUE(lit && shorter);
    EXPECT_EQ(lit->files[0].path, "frames/v00/l05.jpg");
    EXPECT_EQ(shorter->files[0].path, "frames/v00/l05-highlight.jpg");
    EXPECT_TRUE(shorter->highlight);
    EXPECT_EQ(*ReadTextFile(session->PathOf(shorter->files[0])), "lit short");
    EXPECT_EQ(session->FindFrame(0, kAmbientLight, true)->Key(), "v00/ambient-highlight");
    EXPECT_EQ(session->FindFrame(0, 0, true), nullptr);
  }
  // Without its shutter the session's highlight frames are an error naming the frame.
  const std::string message = LoadAfterEdit(dir, [](Json& m) { m["camera"].erase("highlight_shutter"); });
  EXPECT_NE(message.find("(v00/ambient-highlight): a highlight frame, and the session has no camera.highlight_shutter"),
            std::string::npos)
      << message;
  EXPECT_EQ(LoadAfterEdit(dir, [](Json& m) { m["frames"][2]["highlight"] = "yes"; }),
            "session.json: frames[2]: field 'highlight' has the wrong type (string)");
}

}  // namespace
}  // namespace m23
