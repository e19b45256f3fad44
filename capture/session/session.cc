#include "capture/session/session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <random>
#include <set>
#include <tuple>

#include "core/file_util.h"
#include "core/hash.h"
#include "core/logging.h"
#include "core/time.h"

namespace m23 {
namespace fs = std::filesystem;

namespace {

constexpr char kManifestName[] = "session.json";
constexpr char kJournalName[] = "journal.jsonl";
constexpr char kRigName[] = "rig.toml";
constexpr char kFramesDir[] = "frames";
constexpr char kIncomingDir[] = ".incoming";

}  // namespace

namespace {

std::string NewSessionId() {
  const std::time_t seconds = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y%m%dT%H%M%SZ", &utc);
  std::random_device device;
  char suffix[16];
  std::snprintf(suffix, sizeof suffix, "-%06x", device() & 0xFFFFFFu);
  return std::string(text) + suffix;
}

// ---- JSON of the parts ------------------------------------------------------------------------

// The fields of FrameExposure as the manifest names them (one table for writing and reading).
constexpr std::pair<const char*, double FrameExposure::*> kExposureFields[] = {
    {"exposure_s", &FrameExposure::exposure_s},
    {"iso", &FrameExposure::iso},
    {"aperture_f", &FrameExposure::aperture_f},
    {"focal_length_mm", &FrameExposure::focal_length_mm},
    {"mean_level", &FrameExposure::mean_level},
    {"high_level", &FrameExposure::high_level},
    {"saturated_fraction", &FrameExposure::saturated_fraction},
};

Json LightToJson(const LightInfo& light) {
  Json j = {{"channel", light.channel}, {"name", light.name}, {"kind", LightKindName(light.kind)}};
  if (light.nominal_direction) j["nominal_direction"] = Vector3ToJson(*light.nominal_direction);
  if (light.nominal_position) j["nominal_position"] = Vector3ToJson(*light.nominal_position);
  return j;
}

Json FrameToJson(const FrameRecord& frame) {
  Json files = Json::array();
  for (const FrameFile& f : frame.files) {
    files.push_back({{"path", f.path}, {"sha256", f.sha256}, {"size_bytes", f.size_bytes}});
  }
  Json exposure = Json::object();
  for (const auto& [name, member] : kExposureFields) exposure[name] = frame.exposure.*member;
  Json j = {{"view", frame.view},
            {"light", frame.light},
            {"files", files},
            {"exposure", exposure},
            {"capture_time", frame.capture_time},
            {"status", frame.status}};
  if (frame.highlight) j["highlight"] = true;  // absent: a normal frame (sessions before 2026-12-23 have none)
  return j;
}

Status ParseLight(const Json& j, const std::string& context, LightInfo* light) {
  M23_RETURN_IF_ERROR(GetJsonField(j, "channel", context, &light->channel));
  M23_RETURN_IF_ERROR(GetJsonField(j, "name", context, &light->name));
  std::string kind;
  M23_RETURN_IF_ERROR(GetJsonField(j, "kind", context, &kind));
  auto parsed = ParseLightKind(kind);
  if (!parsed.ok()) return parsed.status().WithContext(context + ": kind");
  light->kind = *parsed;
  if (j.contains("nominal_direction")) {
    M23_RETURN_IF_ERROR(GetJsonVector3(j, "nominal_direction", context, &light->nominal_direction.emplace()));
  }
  if (j.contains("nominal_position")) {
    M23_RETURN_IF_ERROR(GetJsonVector3(j, "nominal_position", context, &light->nominal_position.emplace()));
  }
  if (light->channel < 0)
    return InvalidInput(context + ": channel must be >= 0, got " + std::to_string(light->channel));
  if (light->name.empty()) return InvalidInput(context + ": name is empty");
  return Status::Ok();
}

Status ParseFrame(const Json& j, const std::string& context, FrameRecord* frame) {
  M23_RETURN_IF_ERROR(GetJsonField(j, "view", context, &frame->view));
  M23_RETURN_IF_ERROR(GetJsonField(j, "light", context, &frame->light));
  if (j.contains("highlight")) M23_RETURN_IF_ERROR(GetJsonField(j, "highlight", context, &frame->highlight));
  const std::string keyed = context + " (" + frame->Key() + ")";
  Json files;
  M23_RETURN_IF_ERROR(GetJsonField(j, "files", keyed, &files));
  if (!files.is_array() || files.empty()) return InvalidInput(keyed + ": 'files' must be a non-empty array");
  for (size_t i = 0; i < files.size(); ++i) {
    const std::string file_context = keyed + ": files[" + std::to_string(i) + "]";
    FrameFile f;
    M23_RETURN_IF_ERROR(GetJsonField(files[i], "path", file_context, &f.path));
    M23_RETURN_IF_ERROR(GetJsonField(files[i], "sha256", file_context, &f.sha256));
    M23_RETURN_IF_ERROR(GetJsonField(files[i], "size_bytes", file_context, &f.size_bytes));
    frame->files.push_back(std::move(f));
  }
  Json exposure;
  M23_RETURN_IF_ERROR(GetJsonField(j, "exposure", keyed, &exposure));
  for (const auto& [name, member] : kExposureFields) {
    M23_RETURN_IF_ERROR(GetJsonField(exposure, name, keyed + ": exposure", &(frame->exposure.*member)));
  }
  M23_RETURN_IF_ERROR(GetJsonField(j, "capture_time", keyed, &frame->capture_time));
  M23_RETURN_IF_ERROR(GetJsonField(j, "status", keyed, &frame->status));
  if (frame->status != "ok") return InvalidInput(keyed + ": status '" + frame->status + "', expected \"ok\"");
  return Status::Ok();
}

StatusOr<SessionStatus> ParseStatusName(const std::string& name, const std::string& context) {
  for (SessionStatus s :
       {SessionStatus::kRunning, SessionStatus::kComplete, SessionStatus::kInterrupted, SessionStatus::kFailed}) {
    if (name == SessionStatusName(s)) return s;
  }
  return InvalidInput(context + ": unknown status '" + name + "' (running, complete, interrupted, failed)");
}

// Whether `path` is `root` or below it, component by component.
bool IsInside(const fs::path& path, const fs::path& root) {
  auto p = path.begin();
  for (auto r = root.begin(); r != root.end(); ++r, ++p) {
    if (r->empty()) continue;  // a trailing separator
    if (p == path.end() || *p != *r) return false;
  }
  return true;
}

// A recorded frame path must be relative, stay inside the session folder (no "..", no symlink
// leading out) and lie under frames/.
Status CheckFramePath(const fs::path& dir, const std::string& relative, const std::string& context) {
  const fs::path path(relative);
  if (relative.empty()) return InvalidInput(context + ": empty path");
  if (path.is_absolute()) {
    return InvalidInput(context + ": path " + relative +
                        " is absolute; frame paths are relative to the session folder");
  }
  for (const fs::path& part : path) {
    if (part == "..") return InvalidInput(context + ": path " + relative + " leaves the session folder (..)");
  }
  if (*path.begin() != kFramesDir) return InvalidInput(context + ": path " + relative + " is not under frames/");
  std::error_code ec;
  const fs::path root = fs::weakly_canonical(dir, ec);
  const fs::path real = fs::weakly_canonical(dir / path, ec);
  if (ec || !IsInside(real, root / kFramesDir)) {
    return InvalidInput(context + ": path " + relative +
                        " leaves the session folder through a symlink (it resolves to " + real.string() + ")");
  }
  return Status::Ok();
}

// Checks one frame against the session: view, light, paths, and (when `files_on_disk`) that its
// files exist with their size and checksum.
Status CheckFrame(const Session& session, const FrameRecord& frame, const std::string& context, bool files_on_disk,
                  bool verify_checksums) {
  const std::string keyed = context + " (" + frame.Key() + ")";
  if (frame.view < 0 || frame.view >= static_cast<int>(session.views().size())) {
    return InvalidInput(keyed + ": view " + std::to_string(frame.view) + " is not in the views list (0 to " +
                        std::to_string(static_cast<int>(session.views().size()) - 1) + ")");
  }
  if (frame.light != kAmbientLight && session.FindLight(frame.light) == nullptr) {
    return InvalidInput(keyed + ": light " + std::to_string(frame.light) + " is not in the lights list");
  }
  if (frame.highlight && session.header().camera.highlight_shutter.empty()) {
    return InvalidInput(keyed + ": a highlight frame, and the session has no camera.highlight_shutter");
  }
  if (frame.files.empty()) return InvalidInput(keyed + ": no files");
  for (const FrameFile& file : frame.files) {
    M23_RETURN_IF_ERROR(CheckFramePath(session.dir(), file.path, keyed));
    if (!files_on_disk) continue;
    const fs::path path = session.PathOf(file);
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return InvalidInput(keyed + ": missing frame file " + file.path);
    const uint64_t size = fs::file_size(path, ec);
    if (ec || size != file.size_bytes) {
      return InvalidInput(keyed + ": size mismatch for " + file.path + " (recorded " + std::to_string(file.size_bytes) +
                          " bytes, found " + std::to_string(size) + ")");
    }
    if (verify_checksums) {
      M23_ASSIGN_OR_RETURN(const std::string sha, Sha256OfFile(path));
      if (sha != file.sha256) return InvalidInput(keyed + ": sha256 mismatch for " + file.path);
    }
  }
  return Status::Ok();
}

Status ParseHeader(const Json& j, const std::string& context, SessionHeader* header) {
  if (!j.is_object()) return InvalidInput(context + ": expected a JSON object");
  M23_RETURN_IF_ERROR(GetJsonField(j, "schema_version", context, &header->schema_version));
  if (header->schema_version != kSessionSchemaVersion) {
    return InvalidInput(context + ": unknown schema_version " + std::to_string(header->schema_version) +
                        " (this merge23d reads version " + std::to_string(kSessionSchemaVersion) + ")");
  }
  M23_RETURN_IF_ERROR(GetJsonField(j, "session_id", context, &header->session_id));
  M23_RETURN_IF_ERROR(GetJsonField(j, "created_time", context, &header->created_time));
  M23_RETURN_IF_ERROR(GetJsonField(j, "rig_name", context, &header->rig_name));
  Json camera;
  M23_RETURN_IF_ERROR(GetJsonField(j, "camera", context, &camera));
  M23_RETURN_IF_ERROR(GetJsonField(camera, "model", context + ": camera", &header->camera.model));
  M23_RETURN_IF_ERROR(GetJsonField(camera, "port", context + ": camera", &header->camera.port));
  M23_RETURN_IF_ERROR(GetJsonField(camera, "settings", context + ": camera", &header->camera.settings));
  if (camera.contains("highlight_shutter")) {
    M23_RETURN_IF_ERROR(
        GetJsonField(camera, "highlight_shutter", context + ": camera", &header->camera.highlight_shutter));
  }
  Json views, lights;
  M23_RETURN_IF_ERROR(GetJsonField(j, "views", context, &views));
  M23_RETURN_IF_ERROR(GetJsonField(j, "lights", context, &lights));
  if (!views.is_array() || views.empty()) return InvalidInput(context + ": 'views' must be a non-empty array");
  if (!lights.is_array()) return InvalidInput(context + ": 'lights' must be an array");
  std::set<std::string> view_names;
  for (size_t i = 0; i < views.size(); ++i) {
    const std::string c = context + ": views[" + std::to_string(i) + "]";
    ViewInfo view;
    M23_RETURN_IF_ERROR(GetJsonField(views[i], "index", c, &view.index));
    M23_RETURN_IF_ERROR(GetJsonField(views[i], "name", c, &view.name));
    if (views[i].contains("nominal_cam_from_world")) {
      M23_ASSIGN_OR_RETURN(view.nominal_cam_from_world,
                           Rigid3dFromJson(views[i]["nominal_cam_from_world"], c + ": nominal_cam_from_world"));
    }
    if (views[i].contains("tied")) M23_RETURN_IF_ERROR(GetJsonField(views[i], "tied", c, &view.tied));
    if (views[i].contains("stage_angle_deg")) {
      M23_RETURN_IF_ERROR(GetJsonField(views[i], "stage_angle_deg", c, &view.stage_angle_deg.emplace()));
      if (!std::isfinite(*view.stage_angle_deg)) return InvalidInput(c + ": stage_angle_deg: must be finite");
    }
    if (view.index != static_cast<int>(i)) {
      return InvalidInput(c + ": index " + std::to_string(view.index) + ", expected " + std::to_string(i));
    }
    if (!view_names.insert(view.name).second) return InvalidInput(c + ": duplicate view name '" + view.name + "'");
    header->views.push_back(view);
  }
  std::set<int> channels;
  std::set<std::string> light_names;
  for (size_t i = 0; i < lights.size(); ++i) {
    const std::string c = context + ": lights[" + std::to_string(i) + "]";
    LightInfo light;
    M23_RETURN_IF_ERROR(ParseLight(lights[i], c, &light));
    if (!channels.insert(light.channel).second) {
      return InvalidInput(c + ": duplicate channel " + std::to_string(light.channel));
    }
    if (!light_names.insert(light.name).second) return InvalidInput(c + ": duplicate light name '" + light.name + "'");
    header->lights.push_back(light);
  }
  return Status::Ok();
}

// Files under frames/ that no frame records, relative to `dir`.
std::vector<std::string> FindUnreferencedFiles(const fs::path& dir, const std::vector<FrameRecord>& frames) {
  std::set<std::string> referenced;
  for (const FrameRecord& frame : frames)
    for (const FrameFile& file : frame.files) referenced.insert(fs::path(file.path).lexically_normal().string());
  std::vector<std::string> unreferenced;
  std::error_code ec;
  if (!fs::is_directory(dir / kFramesDir, ec)) return unreferenced;
  for (auto it = fs::recursive_directory_iterator(dir / kFramesDir, ec); !ec && it != fs::end(it); it.increment(ec)) {
    if (it->is_directory(ec)) continue;
    const std::string relative = fs::relative(it->path(), dir, ec).lexically_normal().string();
    if (!referenced.count(relative)) unreferenced.push_back(relative);
  }
  std::sort(unreferenced.begin(), unreferenced.end());
  return unreferenced;
}

// Whether a name is one of AtomicOutput's temporary files (".stem.part-PID-N.ext").
bool IsTemporaryName(const std::string& name) {
  return !name.empty() && name[0] == '.' && name.find(".part-") != std::string::npos;
}

}  // namespace

// ---- Names ------------------------------------------------------------------------------------

const char* SessionStatusName(SessionStatus status) {
  switch (status) {
    case SessionStatus::kRunning: return "running";
    case SessionStatus::kComplete: return "complete";
    case SessionStatus::kInterrupted: return "interrupted";
    case SessionStatus::kFailed: return "failed";
  }
  return "?";
}

std::string FrameRecord::Key() const {
  char view_part[16];
  std::snprintf(view_part, sizeof view_part, "v%02d/", view);
  const char* suffix = highlight ? "-highlight" : "";
  if (light == kAmbientLight) return std::string(view_part) + "ambient" + suffix;
  char light_part[16];
  std::snprintf(light_part, sizeof light_part, "l%02d", light);
  return std::string(view_part) + light_part + suffix;
}

// ---- Session ----------------------------------------------------------------------------------

bool RecordsNominalPositions(const std::vector<LightInfo>& lights) {
  return std::any_of(lights.begin(), lights.end(), [](const LightInfo& l) { return l.nominal_position.has_value(); });
}

const LightInfo* Session::FindLight(int channel) const {
  for (const LightInfo& light : header_.lights)
    if (light.channel == channel) return &light;
  return nullptr;
}

const FrameRecord* Session::FindFrame(int view, int light, bool highlight) const {
  for (const FrameRecord& frame : frames_)
    if (frame.view == view && frame.light == light && frame.highlight == highlight) return &frame;
  return nullptr;
}

std::vector<const FrameRecord*> Session::FramesOfView(int view) const {
  std::vector<const FrameRecord*> out;
  for (const FrameRecord& frame : frames_)
    if (frame.view == view && !frame.highlight) out.push_back(&frame);
  return out;
}

Json Session::ToJson() const {
  Json views = Json::array(), lights = Json::array(), frames = Json::array();
  for (const ViewInfo& v : header_.views) {
    Json view = {{"index", v.index}, {"name", v.name}};
    if (v.nominal_cam_from_world) view["nominal_cam_from_world"] = Rigid3dToJson(*v.nominal_cam_from_world);
    if (v.tied) view["tied"] = true;
    if (v.stage_angle_deg) view["stage_angle_deg"] = *v.stage_angle_deg;
    views.push_back(view);
  }
  for (const LightInfo& l : header_.lights) lights.push_back(LightToJson(l));
  for (const FrameRecord& f : frames_) frames.push_back(FrameToJson(f));
  Json camera = {{"model", header_.camera.model}, {"port", header_.camera.port}, {"settings", header_.camera.settings}};
  if (!header_.camera.highlight_shutter.empty()) camera["highlight_shutter"] = header_.camera.highlight_shutter;
  return {{"schema_version", header_.schema_version},
          {"session_id", header_.session_id},
          {"created_time", header_.created_time},
          {"rig_name", header_.rig_name},
          {"rig_config", kRigName},
          {"camera", camera},
          {"views", views},
          {"lights", lights},
          {"frames", frames},
          {"status", {{"state", SessionStatusName(status_)}, {"message", status_message_}}}};
}

StatusOr<Session> LoadSession(const fs::path& dir, const LoadSessionOptions& options) {
  Session session;
  session.dir_ = dir;
  const fs::path manifest_path = dir / kManifestName;
  std::error_code ec;
  if (!fs::exists(manifest_path, ec)) return NotFound(manifest_path.string() + ": no session here (no session.json)");
  M23_ASSIGN_OR_RETURN(const Json manifest, ReadJsonFile(manifest_path));
  M23_RETURN_IF_ERROR(ParseHeader(manifest, kManifestName, &session.header_));

  // Frames of the manifest, then those the journal adds; `origins` names each for messages.
  std::vector<std::string> origins;
  Json frames;
  M23_RETURN_IF_ERROR(GetJsonField(manifest, "frames", kManifestName, &frames));
  if (!frames.is_array()) return InvalidInput(std::string(kManifestName) + ": 'frames' must be an array");
  std::map<std::tuple<int, int, bool>, size_t> index_of;
  for (size_t i = 0; i < frames.size(); ++i) {
    const std::string origin = std::string(kManifestName) + ": frames[" + std::to_string(i) + "]";
    FrameRecord frame;
    M23_RETURN_IF_ERROR(ParseFrame(frames[i], origin, &frame));
    auto [it, inserted] =
        index_of.emplace(std::make_tuple(frame.view, frame.light, frame.highlight), session.frames_.size());
    if (!inserted) {
      return InvalidInput(origin + " (" + frame.Key() + "): duplicate frame entry (also " + origins[it->second] + ")");
    }
    session.frames_.push_back(std::move(frame));
    origins.push_back(origin);
  }
  Json status;
  M23_RETURN_IF_ERROR(GetJsonField(manifest, "status", kManifestName, &status));
  std::string state;
  M23_RETURN_IF_ERROR(GetJsonField(status, "state", std::string(kManifestName) + ": status", &state));
  M23_RETURN_IF_ERROR(
      GetJsonField(status, "message", std::string(kManifestName) + ": status", &session.status_message_));
  M23_ASSIGN_OR_RETURN(session.status_, ParseStatusName(state, std::string(kManifestName) + ": status"));

  // Journal replay: the manifest may lag behind it (it is rewritten at milestones only).
  M23_ASSIGN_OR_RETURN(const JournalContents journal, ReadJournal(dir / kJournalName));
  session.journal_torn_tail_ = journal.torn_tail;
  session.journal_valid_bytes_ = journal.valid_bytes;
  std::set<std::tuple<int, int, bool>> journaled;
  for (size_t i = 0; i < journal.entries.size(); ++i) {
    const Json& entry = journal.entries[i];
    const std::string origin = std::string(kJournalName) + ": line " + std::to_string(journal.line_numbers[i]);
    std::string type;
    M23_RETURN_IF_ERROR(GetJsonField(entry, "type", origin, &type));
    if (type == "frame") {
      Json frame_json;
      M23_RETURN_IF_ERROR(GetJsonField(entry, "frame", origin, &frame_json));
      FrameRecord frame;
      M23_RETURN_IF_ERROR(ParseFrame(frame_json, origin, &frame));
      const auto key = std::make_tuple(frame.view, frame.light, frame.highlight);
      if (!journaled.insert(key).second) {
        return InvalidInput(origin + " (" + frame.Key() + "): duplicate frame entry (journaled twice)");
      }
      auto it = index_of.find(key);
      if (it != index_of.end()) {
        if (!(session.frames_[it->second] == frame)) {
          return InvalidInput(origin + " (" + frame.Key() + "): differs from " + origins[it->second]);
        }
        continue;
      }
      index_of.emplace(key, session.frames_.size());
      session.frames_.push_back(std::move(frame));
      origins.push_back(origin);
    } else if (type == "status") {
      std::string journal_state;
      M23_RETURN_IF_ERROR(GetJsonField(entry, "state", origin, &journal_state));
      M23_RETURN_IF_ERROR(GetJsonField(entry, "message", origin, &session.status_message_));
      M23_ASSIGN_OR_RETURN(session.status_, ParseStatusName(journal_state, origin));
    } else if (type == "run") {
      session.status_ = SessionStatus::kRunning;
      session.status_message_.clear();
    } else {
      return InvalidInput(origin + ": unknown entry type '" + type + "' (run, frame, status)");
    }
  }

  for (size_t i = 0; i < session.frames_.size(); ++i) {
    M23_RETURN_IF_ERROR(CheckFrame(session, session.frames_[i], origins[i], true, options.verify_checksums));
  }
  session.unreferenced_files_ = FindUnreferencedFiles(dir, session.frames_);
  return session;
}

// ---- SessionWriter ----------------------------------------------------------------------------

StatusOr<std::unique_ptr<SessionWriter>> SessionWriter::Create(const fs::path& dir, SessionHeader header,
                                                               const std::string& rig_toml) {
  std::error_code ec;
  if (fs::exists(dir / kManifestName, ec)) {
    return InvalidInput(dir.string() + ": already holds a session (session.json); resume it instead");
  }
  // Without session.json nothing was ever journaled, so what a crashed Create() left (rig.toml,
  // an empty journal, empty folders, temporary files) may be written over; anything else may be
  // someone's data.
  if (fs::is_directory(dir, ec)) {
    for (const auto& entry : fs::directory_iterator(dir, ec)) {
      const std::string name = entry.path().filename().string();
      if (name == kRigName || name == kJournalName || IsTemporaryName(name)) continue;
      if (name == kFramesDir && FindUnreferencedFiles(dir, {}).empty()) continue;
      return InvalidInput(dir.string() + ": not empty (" + name + ") and not a session; choose a new folder");
    }
  }
  if (header.schema_version != kSessionSchemaVersion) {
    return InvalidInput("session header: schema_version must be " + std::to_string(kSessionSchemaVersion));
  }
  M23_RETURN_IF_ERROR(CheckConfinedTo(dir, dir / kFramesDir));
  if (header.session_id.empty()) header.session_id = NewSessionId();
  if (header.created_time.empty()) header.created_time = UtcTimestampNow();
  M23_RETURN_IF_ERROR(EnsureDirectory(dir / kFramesDir));
  M23_RETURN_IF_ERROR(WriteFileAtomic(dir / kRigName, rig_toml));
  M23_ASSIGN_OR_RETURN(JournalWriter journal, JournalWriter::Open(dir / kJournalName, 0));
  M23_RETURN_IF_ERROR(journal.Append({{"type", "run"}, {"time", UtcTimestampNow()}, {"resume", false}}));

  Session session;
  session.dir_ = dir;
  session.header_ = std::move(header);
  // Validate the header as LoadSession will, so a session this writes always loads.
  {
    SessionHeader check;
    Json j = session.ToJson();
    M23_RETURN_IF_ERROR(ParseHeader(j, "session header", &check));
  }
  std::unique_ptr<SessionWriter> writer(new SessionWriter(std::move(session), std::move(journal)));
  M23_RETURN_IF_ERROR(writer->WriteManifest());  // last: its presence marks the session as created
  GetLogger("capture")->info("session {} created in {}", writer->session_.header_.session_id, dir.string());
  return writer;
}

StatusOr<std::unique_ptr<SessionWriter>> SessionWriter::Resume(const fs::path& dir) {
  // Before anything is removed or written: frames/ and what it holds, and the journal (appended
  // in place), stay inside the session.
  M23_RETURN_IF_ERROR(CheckConfinedTo(dir, dir / kFramesDir));
  M23_RETURN_IF_ERROR(CheckConfinedTo(dir, dir / kJournalName));
  M23_ASSIGN_OR_RETURN(Session session, LoadSession(dir));
  auto log = GetLogger("capture");
  if (session.journal_torn_tail_) log->warn("{}: dropping the torn last line of the journal", dir.string());
  M23_ASSIGN_OR_RETURN(JournalWriter journal, JournalWriter::Open(dir / kJournalName, session.journal_valid_bytes_));
  // A file under frames/ that no journal line records was never completed (the crash came
  // between its rename and its journal line, or during its download): it is removed and the
  // frame is taken again. docs/session-format.md, "Crash and resume".
  std::set<fs::path> touched;
  for (const std::string& relative : session.unreferenced_files_) {
    log->info("{}: removing {} (not recorded in the journal; the frame will be taken again)", dir.string(), relative);
    std::error_code ec;
    fs::remove(dir / relative, ec);
    if (ec) return IoError((dir / relative).string() + ": cannot remove: " + ec.message());
    touched.insert((dir / relative).parent_path());
  }
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (IsTemporaryName(entry.path().filename().string())) {
      fs::remove(entry.path(), ec);
      touched.insert(dir);
    }
  }
  for (const fs::path& folder : touched) M23_RETURN_IF_ERROR(SyncDirectory(folder));
  session.unreferenced_files_.clear();
  session.journal_torn_tail_ = false;
  std::unique_ptr<SessionWriter> writer(new SessionWriter(std::move(session), std::move(journal)));
  M23_RETURN_IF_ERROR(writer->journal_.Append({{"type", "run"}, {"time", UtcTimestampNow()}, {"resume", true}}));
  writer->session_.status_ = SessionStatus::kRunning;
  writer->session_.status_message_.clear();
  M23_RETURN_IF_ERROR(writer->WriteManifest());
  log->info("session {} resumed in {}: {} frames already recorded", writer->session_.header_.session_id, dir.string(),
            writer->session_.frames_.size());
  return writer;
}

StatusOr<fs::path> SessionWriter::ViewFrameDir(int view) const {
  char name[16];
  std::snprintf(name, sizeof name, "v%02d", view);
  const fs::path path = session_.dir_ / kFramesDir / name;
  std::error_code ec;
  if (!fs::is_directory(path, ec)) {
    M23_RETURN_IF_ERROR(EnsureDirectory(path));
    M23_RETURN_IF_ERROR(SyncDirectory(path.parent_path()));
  }
  return path;
}

fs::path SessionWriter::IncomingDir() const {
  return session_.dir_ / kFramesDir / kIncomingDir;
}

std::string SessionWriter::FramePath(int view, int light, const std::string& extension, bool highlight) {
  FrameRecord key;
  key.view = view;
  key.light = light;
  key.highlight = highlight;
  std::string ext = extension;
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return std::string(kFramesDir) + "/" + key.Key() + ext;
}

Status SessionWriter::AppendFrame(FrameRecord frame) {
  const std::string context = "new frame";
  if (session_.FindFrame(frame.view, frame.light, frame.highlight) != nullptr) {
    return InvalidInput(context + " (" + frame.Key() + "): already recorded in the session");
  }
  // The files were just verified by the caller; the paths and the lists are checked here.
  M23_RETURN_IF_ERROR(CheckFrame(session_, frame, context, true, /*verify_checksums=*/false));
  M23_RETURN_IF_ERROR(journal_.Append({{"type", "frame"}, {"frame", FrameToJson(frame)}}));
  session_.frames_.push_back(std::move(frame));
  return Status::Ok();
}

Status SessionWriter::SetStatus(SessionStatus status, const std::string& message) {
  M23_RETURN_IF_ERROR(journal_.Append(
      {{"type", "status"}, {"state", SessionStatusName(status)}, {"message", message}, {"time", UtcTimestampNow()}}));
  session_.status_ = status;
  session_.status_message_ = message;
  return WriteManifest();
}

Status SessionWriter::WriteManifest() {
  M23_RETURN_IF_ERROR(WriteJsonFile(session_.dir_ / kManifestName, session_.ToJson()));
  return SyncDirectory(session_.dir_);
}

}  // namespace m23
