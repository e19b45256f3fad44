#include "tests/testing/slurm_cluster.h"

#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include "core/subprocess.h"

namespace m23::testing {
namespace fs = std::filesystem;

namespace {

// A loopback port nobody listens on now.
int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof address;
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
    port = ntohs(address.sin_port);
  }
  close(fd);
  return port;
}

std::string Tail(const fs::path& file) {
  std::ifstream in(file);
  std::string line, out;
  while (std::getline(in, line)) out = out.size() > 2000 ? line + "\n" : out + line + "\n";
  return out;
}

// What `argv` printed (stdout and stderr), "" when it could not run.
std::string Run(const std::vector<std::string>& argv) {
  const StatusOr<CommandOutput> out = RunCommand(argv, std::chrono::seconds(10));
  return out.ok() ? out->out + out->err : "";
}

void StopByPidFile(const fs::path& pid_file) {
  std::ifstream in(pid_file);
  pid_t pid = 0;
  if (!(in >> pid) || pid <= 1) return;
  kill(pid, SIGTERM);
  for (int i = 0; i < 100 && kill(pid, 0) == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  if (kill(pid, 0) == 0) kill(pid, SIGKILL);
}

}  // namespace

bool SlurmInstalled() {
  return fs::exists("/usr/sbin/slurmctld") && fs::exists("/usr/sbin/slurmd") && fs::exists("/usr/sbin/munged") &&
         fs::exists("/usr/bin/sbatch");
}

std::unique_ptr<SlurmCluster> SlurmCluster::Start(const fs::path& dir, int cpus, std::string* why) {
  if (!SlurmInstalled()) {
    *why = "not installed (slurmctld, slurmd, munged, sbatch: scripts/install-deps installs slurm-wlm and munge)";
    return nullptr;
  }
  const auto start = std::chrono::steady_clock::now();
  std::unique_ptr<SlurmCluster> cluster(new SlurmCluster);
  cluster->dir_ = dir;
  fs::create_directories(dir / "state");
  fs::create_directories(dir / "spool");
  // munged: a key of its own and a socket here (Slurm is told where by AuthInfo).
  {
    std::ofstream key(dir / "munge.key", std::ios::binary);
    std::ifstream random("/dev/urandom", std::ios::binary);
    char bytes[1024];
    random.read(bytes, sizeof bytes);
    key.write(bytes, sizeof bytes);
  }
  fs::permissions(dir / "munge.key", fs::perms::owner_read);
  const std::string d = dir.string();
  const std::string munged = "/usr/sbin/munged --force --key-file=" + d + "/munge.key --socket=" + d +
                             "/munge.socket --pid-file=" + d + "/munged.pid --log-file=" + d +
                             "/munged.log --seed-file=" + d + "/munge.seed";
  if (std::system(munged.c_str()) != 0) {
    *why = "munged did not start: " + Tail(dir / "munged.log");
    return nullptr;
  }
  char host[256] = {};
  gethostname(host, sizeof host - 1);
  std::string short_host = host;
  short_host = short_host.substr(0, short_host.find('.'));
  std::ostringstream conf;
  conf << "ClusterName=m23test\n"
       << "SlurmctldHost=" << short_host << "(127.0.0.1)\n"
       << "SlurmctldPort=" << FreePort() << "\nSlurmdPort=" << FreePort() << "\n"
       << "SlurmUser="
       << (getuid() == 0         ? "root"
           : std::getenv("USER") ? std::getenv("USER")
                                 : "root")
       << "\n"
       << "AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket=" << d << "/munge.socket\n"
       << "StateSaveLocation=" << d << "/state\nSlurmdSpoolDir=" << d << "/spool\n"
       << "SlurmctldPidFile=" << d << "/slurmctld.pid\nSlurmdPidFile=" << d << "/slurmd.pid\n"
       << "SlurmctldLogFile=" << d << "/slurmctld.log\nSlurmdLogFile=" << d << "/slurmd.log\n"
       << "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n"
       << "AccountingStorageType=accounting_storage/none\n"
       << "JobCompType=jobcomp/filetxt\nJobCompLoc=" << d
       << "/jobcomp.txt\n"
       // Without DefMemPerCPU every job would claim the node's memory and jobs would run one at a time.
       << "SelectType=select/cons_tres\nSelectTypeParameters=CR_Core_Memory\nDefMemPerCPU=500\n"
       << "MpiDefault=none\nReturnToService=2\nSchedulerType=sched/backfill\n"
       << "NodeName=m23node NodeHostname=" << short_host << " NodeAddr=127.0.0.1 CPUs=" << cpus
       << " RealMemory=" << 1000 * cpus << " State=UNKNOWN\n"
       << "PartitionName=" << kPartition << " Nodes=m23node Default=YES MaxTime=INFINITE State=UP\n";
  {
    std::ofstream out(dir / "slurm.conf");
    out << conf.str();
  }
  setenv("SLURM_CONF", (dir / "slurm.conf").c_str(), 1);
  if (std::system("/usr/sbin/slurmctld -i") != 0) {
    *why = "slurmctld did not start: " + Tail(dir / "slurmctld.log");
    return nullptr;
  }
  if (std::system("/usr/sbin/slurmd -N m23node") != 0) {
    *why = "slurmd did not start: " + Tail(dir / "slurmd.log");
    return nullptr;
  }
  for (int i = 0; i < 200; ++i) {
    if (Run({"sinfo", "-h", "-o", "%T"}).find("idle") == 0) {
      std::printf("test Slurm cluster up (node idle) in %.2f s\n",
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
      return cluster;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  *why = "the node did not become idle in 20 s: " + Run({"sinfo"}) + Tail(dir / "slurmd.log");
  return nullptr;
}

SlurmCluster::~SlurmCluster() {
  StopByPidFile(dir_ / "slurmd.pid");
  StopByPidFile(dir_ / "slurmctld.pid");
  StopByPidFile(dir_ / "munged.pid");
}

}  // namespace m23::testing
