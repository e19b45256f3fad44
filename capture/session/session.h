// A capture session on disk: the manifest (session.json), the journal (journal.jsonl), the rig
// config used (rig.toml) and the captured frames (frames/). docs/session-format.md has the layout,
// the schema and the crash guarantees; this header is the one place that reads and writes them.
//
//   LoadSession(dir)       reads and validates a session (manifest + journal replay, checksums);
//   SessionWriter::Create  starts a new session;   SessionWriter::Resume  continues one.
//
// Errors of a session on disk are InvalidInput (NotFound for a missing session.json) naming the
// file and the entry, e.g. "session.json: frames[12] (v01/l05): sha256 mismatch for
// frames/v01/l05.dng".
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "capture/session/journal.h"
#include "core/geometry.h"
#include "core/json.h"
#include "core/status.h"
#include "lights/lights.h"

namespace m23 {

/// The manifest's schema version this code reads and writes.
inline constexpr int kSessionSchemaVersion = 1;

/// Whether `lights` (a session's) record their nominal positions. False for a session written
/// before positions were recorded in session.json (2026-12-20): readers take them from its
/// rig.toml (SessionLights) and resume ignores them (the sequencer's SameLights).
bool RecordsNominalPositions(const std::vector<LightInfo>& lights);

/// The light index of a frame taken with every light off (ambient / dark frame).
inline constexpr int kAmbientLight = -1;

/// One view (turntable position or object placement).
struct ViewInfo {
  int index = 0;     ///< 0, 1, ... in capture order.
  std::string name;  ///< e.g. "front"; unique in the session.
  /// The view's pose as the rig knew it at capture time (cam_from_object: a turntable's angle and
  /// the object's place on it), the starting point of alignment; absent when the rig does not know.
  std::optional<Rigid3d> nominal_cam_from_world;
  /// The views' nominal poses are related by a fixed rig (one object pose on a turntable, one
  /// camera), so alignment may move them together.
  bool tied = false;
  /// The turntable's angle for this view, degrees from its home switch, on a whole motor step;
  /// absent when an operator placed the object.
  std::optional<double> stage_angle_deg;
  // No operator==: a pose read back from the manifest is not bit for bit the one written (the
  // sequencer's SameViews compares views within a tolerance).
};

/// The camera as it was when the session was created.
struct SessionCamera {
  std::string model;                            ///< e.g. "Canon EOS 5D Mark III".
  std::string port;                             ///< e.g. "usb:001,007".
  std::map<std::string, std::string> settings;  ///< Logical name -> value applied (iso, shutter, ...).
  /// The shutter of each light's highlight frame (`[capture] highlight_shutter`), e.g. "1/8000";
  /// empty when the session takes none.
  std::string highlight_shutter;

  bool operator==(const SessionCamera&) const = default;
};

/// What a session is, fixed when it is created.
struct SessionHeader {
  int schema_version = kSessionSchemaVersion;
  std::string session_id;    ///< Made by Create() when empty, e.g. "20261213T150615Z-3f9a1c".
  std::string created_time;  ///< ISO 8601 UTC, made by Create() when empty.
  std::string rig_name;      ///< The rig config's name.
  SessionCamera camera;
  std::vector<ViewInfo> views;
  std::vector<LightInfo> lights;
};

/// One file of a frame (an exposure may give RAW and JPEG).
struct FrameFile {
  std::string path;    ///< Relative to the session folder, e.g. "frames/v00/l05.dng".
  std::string sha256;  ///< Hex SHA-256 of its bytes.
  uint64_t size_bytes = 0;

  bool operator==(const FrameFile&) const = default;
};

/// What the frame's file says about its exposure, and what the frame check measured.
struct FrameExposure {
  double exposure_s = 0;          ///< Exposure time, s (0: unknown).
  double iso = 0;                 ///< ISO speed (0: unknown).
  double aperture_f = 0;          ///< f-number (0: unknown).
  double focal_length_mm = 0;     ///< Focal length, mm (0: unknown).
  double mean_level = 0;          ///< Mean of the decoded frame, 0..65535 linear.
  double high_level = 0;          ///< The check's high percentile of the decoded frame, 0..65535.
  double saturated_fraction = 0;  ///< Fraction of pixels at the decoder's saturation level.

  bool operator==(const FrameExposure&) const = default;
};

/// One exposure of the session, recorded once it has been downloaded, checked and journaled.
/// A frame is identified by its view, its light and whether it is a highlight frame.
struct FrameRecord {
  int view = 0;               ///< ViewInfo::index.
  int light = kAmbientLight;  ///< LightInfo::channel, or kAmbientLight for the ambient frame.
  /// A highlight frame: the same light at the session's highlight shutter (much shorter), taken so
  /// that the mirror spheres' highlights do not clip; light calibration reads only these for the
  /// highlights, and nothing else reads them (docs/light-calibration.md).
  bool highlight = false;
  std::vector<FrameFile> files;  ///< RAW first when there are several.
  FrameExposure exposure;
  std::string capture_time;   ///< ISO 8601 UTC with milliseconds.
  std::string status = "ok";  ///< "ok": it passed the frame checks (the only status written now).

  /// "v01/l05", "v01/ambient" or "v01/l05-highlight": how messages name the frame, and its file's
  /// name under frames/.
  std::string Key() const;
  bool operator==(const FrameRecord&) const = default;
};

/// Where a session stands.
enum class SessionStatus { kRunning, kComplete, kInterrupted, kFailed };
/// "running", "complete", "interrupted", "failed".
const char* SessionStatusName(SessionStatus status);

/// How LoadSession checks a session.
struct LoadSessionOptions {
  bool verify_checksums = true;  ///< Hash every frame file and compare (false: sizes only).
};

/// A session read from disk and validated. Frames are in capture order.
class Session {
 public:
  const std::filesystem::path& dir() const { return dir_; }
  const SessionHeader& header() const { return header_; }
  const std::vector<ViewInfo>& views() const { return header_.views; }
  const std::vector<LightInfo>& lights() const { return header_.lights; }
  const std::vector<FrameRecord>& frames() const { return frames_; }
  SessionStatus status() const { return status_; }
  /// Why the session stopped (empty when running or complete).
  const std::string& status_message() const { return status_message_; }

  /// The light of `channel`, or null.
  const LightInfo* FindLight(int channel) const;
  /// The frame of view `view` under light `light` (kAmbientLight for ambient), or null;
  /// `highlight`: its highlight frame instead.
  const FrameRecord* FindFrame(int view, int light, bool highlight = false) const;
  /// The frames of one view, in capture order (ambient first when there is one), without the
  /// highlight frames (FindFrame(view, light, true) finds those).
  std::vector<const FrameRecord*> FramesOfView(int view) const;
  /// The absolute path of a frame's file.
  std::filesystem::path PathOf(const FrameFile& file) const { return dir_ / file.path; }
  /// Files under frames/ that no frame records (left by a crash between a file's rename and its
  /// journal line; SessionWriter::Resume removes them). Relative paths, sorted.
  const std::vector<std::string>& unreferenced_files() const { return unreferenced_files_; }
  /// Whether the journal's damaged last line was ignored on loading.
  bool journal_torn_tail() const { return journal_torn_tail_; }

  /// The manifest as JSON (the schema of docs/session-format.md).
  Json ToJson() const;

 private:
  friend StatusOr<Session> LoadSession(const std::filesystem::path&, const LoadSessionOptions&);
  friend class SessionWriter;

  std::filesystem::path dir_;
  SessionHeader header_;
  std::vector<FrameRecord> frames_;
  SessionStatus status_ = SessionStatus::kRunning;
  std::string status_message_;
  std::vector<std::string> unreferenced_files_;
  bool journal_torn_tail_ = false;
  int64_t journal_valid_bytes_ = 0;
};

/// Reads session.json, replays journal.jsonl on it and validates the result: schema version,
/// views and lights (unique names and channels), every frame (its light exists, no duplicate
/// view/light, its files exist inside the session folder, are no symlinks leaving it, and match
/// their size and sha256). Each error names the file and the entry.
StatusOr<Session> LoadSession(const std::filesystem::path& dir, const LoadSessionOptions& options = {});

/// Writes a session: the journal first (the source of truth while capturing), the manifest
/// rewritten from it at milestones. Every file goes through a temporary name, fsync and rename,
/// and its folder is synced.
class SessionWriter {
 public:
  /// Starts a session in `dir` (created when missing; it must hold no session yet): writes
  /// rig.toml (`rig_toml`, the config text), an empty journal, frames/, and session.json last,
  /// status "running". Fills in the header's id and time when empty.
  static StatusOr<std::unique_ptr<SessionWriter>> Create(const std::filesystem::path& dir, SessionHeader header,
                                                         const std::string& rig_toml);

  /// Continues the session in `dir`: loads and validates it (a recorded frame whose file is
  /// missing or altered is an error), drops a torn last journal line, removes temporary files
  /// and the unreferenced frame files a crash left, and marks it "running" again.
  static StatusOr<std::unique_ptr<SessionWriter>> Resume(const std::filesystem::path& dir);

  /// The session as it stands (header, frames recorded so far, status).
  const Session& session() const { return session_; }

  /// Where the files of view `view` go ("frames/v00", absolute), created when missing.
  StatusOr<std::filesystem::path> ViewFrameDir(int view) const;
  /// A folder for the camera's downloads before they are renamed into place (frames/.incoming).
  std::filesystem::path IncomingDir() const;
  /// The final relative path of a frame's file: "frames/v00/l05.dng", "frames/v00/ambient.jpg",
  /// "frames/v00/l05-highlight.dng" (`extension` with its dot, any case; written in lower case).
  static std::string FramePath(int view, int light, const std::string& extension, bool highlight = false);

  /// Records a frame whose files are already in place and synced: validates it (view and light
  /// exist, not recorded already, files inside the session), then appends it to the journal.
  /// Once this returns Ok the frame survives any crash.
  Status AppendFrame(FrameRecord frame);

  /// Sets the session's status (journaled) and rewrites the manifest.
  Status SetStatus(SessionStatus status, const std::string& message = "");

  /// Rewrites session.json from the current state (atomically).
  Status WriteManifest();

 private:
  SessionWriter(Session session, JournalWriter journal) : session_(std::move(session)), journal_(std::move(journal)) {}

  Session session_;
  JournalWriter journal_;
};

}  // namespace m23
