// A capture session on the fake rig, run in its own process so that the crash test can kill -9
// it at any moment: session_crash_helper SESSION_DIR. Exit status: 0 complete, 3 interrupted,
// 1 failed.
#include <cstdio>

#include "capture/session/sequencer.h"
#include "core/logging.h"
#include "tests/capture/session/fake_rig.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s SESSION_DIR\n", argv[0]);
    return 2;
  }
  (void)m23::SetLogLevel("warn");
  m23::testing::FakeRigOptions options;
  options.capture_delay_ms = 10;
  m23::testing::FakeRig rig(options);
  m23::testing::RecordingStage stage;
  std::atomic<bool> stop{false};
  auto signals = m23::InstallStopSignals(&stop);
  m23::SequencerDevices devices;
  devices.camera = &rig.camera();
  devices.lights = &rig.lights();
  devices.stage = &stage;
  devices.stop = &stop;
  const m23::CaptureSessionResult result =
      m23::RunSequencer(m23::testing::FakeRigPlan(3, 6), devices, {argv[1], "fake-rig", "name = \"fake-rig\"\n"});
  std::printf("%s\n", result.BriefReport().c_str());
  if (result.outcome == m23::CaptureOutcome::kComplete) return 0;
  return result.outcome == m23::CaptureOutcome::kInterrupted ? 3 : 1;
}
