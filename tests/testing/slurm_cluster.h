// A private single-node Slurm cluster for tests (Debian's slurm-wlm and munge, installed by
// scripts/install-deps): a munge key, munged, slurmctld and slurmd on a generated slurm.conf in
// a temporary folder, on free loopback ports. SLURM_CONF points at it for this process and its
// children; nothing is written to /etc. The destructor stops each daemon by its pid.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

namespace m23::testing {

class SlurmCluster {
 public:
  /// Starts the cluster in `dir` and waits until its node is idle. On failure, null and `*why`
  /// says which daemon did not start and what its log ends with; "not installed" when the
  /// daemons are absent.
  static std::unique_ptr<SlurmCluster> Start(const std::filesystem::path& dir, int cpus, std::string* why);
  ~SlurmCluster();
  SlurmCluster(const SlurmCluster&) = delete;
  SlurmCluster& operator=(const SlurmCluster&) = delete;

  const std::filesystem::path& dir() const { return dir_; }
  /// The partition jobs go to by default.
  static constexpr const char* kPartition = "m23test";

 private:
  SlurmCluster() = default;
  std::filesystem::path dir_;
};

/// Whether Slurm's daemons and munged are installed (the tests skip with a message otherwise).
bool SlurmInstalled();

}  // namespace m23::testing
