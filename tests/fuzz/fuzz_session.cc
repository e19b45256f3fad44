// LoadSession on an arbitrary session.json and journal.jsonl (the input split at its first
// "\n--journal--\n"): no crash, and a session it accepts has frames inside the session folder.
#include <cstddef>
#include <cstdint>

#include "capture/session/session.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  static const std::string kSeparator = "\n--journal--\n";
  const size_t cut = input.find(kSeparator);
  const std::string manifest = input.substr(0, cut);
  const std::string journal = cut == std::string::npos ? "" : input.substr(cut + kSeparator.size());
  const auto dir = m23::fuzz::ScratchDir() / "session";
  m23::fuzz::WriteScratch("session/session.json", manifest);
  m23::fuzz::WriteScratch("session/journal.jsonl", journal);
  m23::fuzz::WriteScratch("session/frames/v00/l00.jpg", "frame");
  const m23::StatusOr<m23::Session> session = m23::LoadSession(dir);
  if (session.ok()) {
    for (const m23::FrameRecord& frame : session->frames()) {
      for (const m23::FrameFile& file : frame.files) {
        const std::filesystem::path p = session->PathOf(file).lexically_normal();
        if (p.string().rfind(dir.string(), 0) != 0) m23::fuzz::Fail("a frame outside the session: " + p.string());
      }
    }
  }
  return 0;
}
