// The merge23d binary end to end: exit statuses, messages, --json outputs.
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/file_util.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/mesh_io.h"
#include "reconstruct/synthetic.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

struct CommandResult {
  int exit_code = -1;
  std::string out;  // stdout and stderr together when `merge` is true
};

CommandResult RunMerge23d_Env(const std::string& env, const std::string& args, bool merge_stderr = true) {
  const std::string command = env + std::string(M23_BINARY) + " " + args + (merge_stderr ? " 2>&1" : " 2>/dev/null");
  CommandResult run;
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) return run;
  std::array<char, 4096> buffer;
  while (size_t n = std::fread(buffer.data(), 1, buffer.size(), pipe)) run.out.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return run;
}

CommandResult RunMerge23d(const std::string& args, bool merge_stderr = true) {
  return RunMerge23d_Env("", args, merge_stderr);
}

TEST(Cli, HelpOnEverySubcommand) {
  for (const char* cmd :
       {"--help", "simulate --help", "eval --help", "merge --help", "align --help", "blend --help", "enhance --help",
        "ps --help", "bench --help", "bench render --help", "bench align --help", "bench paper --help",
        "bench ps --help", "rig --help", "rig lights --help", "rig camera --help"}) {
    const CommandResult run = RunMerge23d(cmd);
    EXPECT_EQ(run.exit_code, 0) << cmd;
    EXPECT_NE(run.out.find("Usage:"), std::string::npos) << cmd;
  }
}

TEST(Cli, BadSceneAndBadValuesExitTwoWithTheField) {
  const auto dir = testing::MakeTempDir("cli");
  CommandResult run = RunMerge23d("simulate --scene teapot --out " + (dir / "x").string());
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("scene: 'teapot' is neither one of cube, sphere, bumpy, vase"), std::string::npos) << run.out;
  EXPECT_FALSE(std::filesystem::exists(dir / "x"));
  run = RunMerge23d("simulate --scene sphere --resolution 64by48 --out " + (dir / "y").string());
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("--resolution: expected WIDTHxHEIGHT"), std::string::npos) << run.out;
  // Usage errors CLI11 finds itself (an unknown flag, a value that is not a number) are bad input
  // too: 2, not CLI11's own codes.
  run = RunMerge23d("simulate --no-such-flag --out " + (dir / "u").string());
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("--no-such-flag"), std::string::npos) << run.out;
  run = RunMerge23d("simulate --views many --out " + (dir / "v").string());
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("--views"), std::string::npos) << run.out;
  run = RunMerge23d("--log-level chatty simulate --out " + (dir / "z").string());
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("unknown level 'chatty'"), std::string::npos) << run.out;
}

// Hostile values at the boundary: each is bad input (exit 2) naming the flag, field or file,
// never a crash, a hang or an allocation the machine cannot make.
TEST(Cli, HostileValuesAreBadInputNamingWhatIsWrong) {
  const auto dir = testing::MakeTempDir("cli-hostile");
  const std::string ply_header =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 4\nproperty list uchar int vertex_indices\nend_header\n";
  const std::string faces = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  const std::string good = (dir / "good.ply").string(), far = (dir / "far.ply").string(),
                    pair = (dir / "pair.ply").string();
  std::ofstream(good) << ply_header << "0 0 0\n1 0 0\n0 1 0\n0 0 1\n" << faces;
  std::ofstream(far) << ply_header << "0 0 0\n1 0 0\n0 1 0\n0 0 1e20\n" << faces;
  std::ofstream(pair) << ply_header << "0 0 0\n1 0 0\n0 1 0\n0 0 1\n2 0 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
  std::ofstream(dir / "session.json") << "{}";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"eval --mesh " + far + " --truth " + good, far + ": vertex 3 at (0, 0, 1e+20)"},
      {"eval --mesh " + pair + " --truth " + good, pair + ": face 0 has 2 vertex indices"},
      {"eval --mesh " + good + " --truth " + good + " --samples 2000000000", "samples: must be in [1000, 50000000]"},
      {"process --all " + dir.string() + " --jobs 100000", "--jobs"},
      {"simulate --scene cube --seed -1 --out " + (dir / "s").string(), "--seed"},
      {"process " + dir.string() + " --all " + dir.string(), "not both"},
      {"process " + dir.string() + " --steps ''", "--steps: expected step names"},
      {std::string("capture --rig ") + M23_SOURCE_DIR + "/config/virtual-rig.toml --out " + (dir / "c").string() +
           " --sim-speed 1e-9",
       "sim_speed: expected simulated seconds per second in [0.1, 4]"},
      {std::string("capture --rig ") + M23_SOURCE_DIR + "/config/virtual-rig.toml --out " + (dir / "c").string() +
           " --sim-speed 0",
       "sim_speed"},
  };
  for (const auto& [args, expected] : cases) {
    const CommandResult run = RunMerge23d(args);
    EXPECT_EQ(run.exit_code, 2) << args << "\n" << run.out;
    EXPECT_NE(run.out.find(expected), std::string::npos) << args << "\n" << run.out;
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "c" / "session.json"));
}

// A short faulted soak (bench soak, the real firmware in simavr): every kind of fault injected,
// and still every planned frame recorded once, each showing its own light.
TEST(Cli, ShortFaultedSoakLosesNoFrame) {
  const CommandResult run = RunMerge23d(
      "--log-level off bench soak --views 3 --lights 8 --busy 0.1 --timeout 0.1 --corrupt 0.1 --disconnect 0.05 "
      "--controller-reset 0.05 --line-flip 0.002 --line-drop 0.002 --seed 3",
      false);
  ASSERT_EQ(run.exit_code, 0) << run.out;
  const Json j = Json::parse(run.out, nullptr, false);
  ASSERT_TRUE(j.is_object()) << run.out;
  EXPECT_EQ(j["frames_recorded"], 27);
  EXPECT_EQ(j["lost"], 0);
  EXPECT_EQ(j["duplicated"], 0);
  EXPECT_EQ(j["wrong_light"], 0);
  int injected = 0;
  for (const auto& [kind, count] : j["injected"].items()) injected += count.get<int>();
  EXPECT_GE(injected, 5) << j.dump();  // the faults were there to survive
  EXPECT_GT(j["retries"].get<int>(), 0);
}

TEST(Cli, ConfigFileErrorsNameFileAndField) {
  const auto dir = testing::MakeTempDir("cli");
  const auto config = dir / "sim.toml";
  std::FILE* f = std::fopen(config.c_str(), "w");
  std::fputs("[simulate]\nscene = \"sphere\"\nviews = \"four\"\n", f);
  std::fclose(f);
  const CommandResult run = RunMerge23d("simulate --config " + config.string() + " --out " + (dir / "o").string());
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find(config.string() + ":3:9: field 'simulate.views': expected an integer"), std::string::npos)
      << run.out;
}

TEST(Cli, MissingMeshExitsTwoNamingIt) {
  const CommandResult run = RunMerge23d("eval --mesh /nonexistent/a.ply --truth /nonexistent/b.ply");
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("/nonexistent/a.ply: no such file"), std::string::npos) << run.out;
}

// The binary starts itself again once with glibc's huge-page tunable and OpenMP's passive wait
// policy (apps/main.cc): the same process (the pid the shell exec'd), the user's own tunables and
// policy kept, no huge pages with M23_HUGE_PAGES=0.
TEST(Cli, RestartsOnceInItsTunedEnvironmentAsTheSameProcess) {
  const std::string args = " --log-level debug eval --mesh /nonexistent/a.ply --truth /nonexistent/b.ply";
  const auto run_in_shell = [&](const std::string& env) {
    return RunMerge23d_Env("sh -c 'echo shell $$; exec env " + env + " ", args + "' ");
  };
  CommandResult run = run_in_shell("");
  EXPECT_EQ(run.exit_code, 2) << run.out;
  const size_t shell = run.out.find("shell ");
  ASSERT_NE(shell, std::string::npos) << run.out;
  const std::string pid = run.out.substr(shell + 6, run.out.find('\n', shell) - shell - 6);
  EXPECT_NE(run.out.find("process " + pid +
                         ": large allocations on transparent huge pages (GLIBC_TUNABLES="
                         "glibc.malloc.hugetlb=1)"),
            std::string::npos)
      << run.out;
  EXPECT_NE(run.out.find("process " + pid + ": OMP_WAIT_POLICY=passive"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("/nonexistent/a.ply: no such file"), std::string::npos) << run.out;
  run = run_in_shell("OMP_WAIT_POLICY=active");
  EXPECT_NE(run.out.find(": OMP_WAIT_POLICY=active"), std::string::npos) << run.out;
  run = run_in_shell("GLIBC_TUNABLES=glibc.malloc.arena_max=2");
  EXPECT_NE(run.out.find("(GLIBC_TUNABLES=glibc.malloc.arena_max=2:glibc.malloc.hugetlb=1)"), std::string::npos)
      << run.out;
  run = run_in_shell("M23_HUGE_PAGES=0");
  EXPECT_EQ(run.exit_code, 2) << run.out;
  EXPECT_EQ(run.out.find("huge pages"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find(": OMP_WAIT_POLICY=passive"), std::string::npos) << run.out;
}

TEST(Cli, SimulateThenEvalJson) {
  const auto dir = testing::MakeTempDir("cli");
  const std::string out = (dir / "scene").string();
  CommandResult run =
      RunMerge23d("--log-level warn simulate --scene bumpy --level 4 --views 2 --resolution 120x90 --out " + out);
  ASSERT_EQ(run.exit_code, 0) << run.out;
  run = RunMerge23d("eval --mesh " + out + "/coarse.ply --truth " + out + "/truth.ply --json --samples 20000",
                    /*merge_stderr=*/false);
  ASSERT_EQ(run.exit_code, 0);
  const Json json = Json::parse(run.out);
  for (const char* key : {"rms_over_radius", "mean_over_radius", "p95_over_radius", "hausdorff_over_radius",
                          "normal_mean_deg", "normal_median_deg"}) {
    ASSERT_TRUE(json.contains(key)) << key;
    EXPECT_GT(json[key].get<double>(), 0) << key;
  }
  EXPECT_LT(json["rms_over_radius"].get<double>(), json["hausdorff_over_radius"].get<double>());
}

// Issue 16: simulate writes through a staging folder: a second, smaller scene into the same
// --out replaces views/ whole (no view of the first scene is left beside the new ones), and other
// files the user keeps there stay.
TEST(Cli, SimulateReplacesAnOlderSceneWhole) {
  const auto dir = testing::MakeTempDir("cli");
  const std::string out = (dir / "scene").string();
  const std::string common = "--log-level warn simulate --scene sphere --level 3 --resolution 64x48 --out " + out;
  ASSERT_EQ(RunMerge23d(common + " --views 4").exit_code, 0);
  ASSERT_TRUE(std::filesystem::exists(dir / "scene" / "views" / "003"));
  std::ofstream(dir / "scene" / "notes.txt") << "mine\n";
  const CommandResult run = RunMerge23d(common + " --views 2");
  ASSERT_EQ(run.exit_code, 0) << run.out;
  int views = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir / "scene" / "views")) views += entry.is_directory();
  EXPECT_EQ(views, 2);
  EXPECT_TRUE(std::filesystem::exists(dir / "scene" / "notes.txt"));
  for (const auto& entry : std::filesystem::directory_iterator(dir / "scene")) {
    EXPECT_EQ(entry.path().filename().string().find("staging"), std::string::npos) << entry.path();
  }
}

// merge23d align, blend and enhance one after the other, exchanging files; and align started from
// picked 2D-3D points (solvePnP) instead of the initial poses. The poses are aligned on the truth
// mesh, whose pose the optimiser recovers on this small relief (the coarse one barely shows it;
// tests/reconstruct/alignment_test.cc covers the coarse armadillo); the blend and the enhancement
// run on the coarse mesh, in the same frame.
TEST(Cli, AlignBlendEnhanceChain) {
  const auto dir = testing::MakeTempDir("cli_chain");
  const std::string scene = (dir / "scene").string(), views = scene + "/views";
  CommandResult run = RunMerge23d(
      "--log-level warn simulate --scene bumpy --level 5 --views 2 --resolution 240x180 --init-rot-deg 3 "
      "--init-trans-frac 0.02 --seed 5 --out " +
      scene);
  ASSERT_EQ(run.exit_code, 0) << run.out;
  const std::string mesh = " --mesh " + scene + "/coarse.ply --views " + views;
  const std::string truth_mesh = " --mesh " + scene + "/truth.ply --views " + views + " --blur-edges 0";
  run = RunMerge23d("--log-level warn align" + truth_mesh + " --init-rot-deg 3 --init-trans-frac 0.02 --out " +
                        (dir / "poses.json").string() + " --json",
                    /*merge_stderr=*/false);
  ASSERT_EQ(run.exit_code, 0) << run.out;
  Json json = Json::parse(run.out);
  ASSERT_EQ(json["views"].size(), 2u);
  for (const auto& view : json["views"]) {
    // From 3 degrees and 0.02 of the size.
    EXPECT_LT(view["rotation_error_deg"].get<double>(), 0.3) << view.dump();
    EXPECT_LT(view["translation_error_frac"].get<double>(), 0.005) << view.dump();
  }
  run = RunMerge23d("--log-level warn blend" + mesh + " --poses " + (dir / "poses.json").string() + " --out " +
                    (dir / "blended.ply").string());
  ASSERT_EQ(run.exit_code, 0) << run.out;
  run = RunMerge23d("--log-level warn enhance --mesh " + (dir / "blended.ply").string() + " --out " +
                    (dir / "enhanced.ply").string());
  ASSERT_EQ(run.exit_code, 0) << run.out;
  double rms[2];
  const char* meshes[2] = {"/coarse.ply", "/../enhanced.ply"};
  for (int k = 0; k < 2; ++k) {
    run = RunMerge23d("eval --mesh " + scene + meshes[k] + " --truth " + scene + "/truth.ply --json", false);
    ASSERT_EQ(run.exit_code, 0) << run.out;
    rms[k] = Json::parse(run.out)["rms_over_radius"].get<double>();
  }
  std::cout << "chain: rms " << rms[0] << " -> " << rms[1] << " of the radius\n";
  EXPECT_LT(rms[1], 0.9 * rms[0]);

  // A poses file without one of the views: exit 2, naming the file and the view.
  ASSERT_TRUE(WriteJsonFile(dir / "one.json", Json{{"000", json["views"][0]["cam_from_world"]}}).ok());
  run = RunMerge23d("blend" + mesh + " --poses " + (dir / "one.json").string() + " --out " + (dir / "x.ply").string());
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("one.json: no pose for view '001'"), std::string::npos) << run.out;

  // Eight truth points per view, "picked" at their true pixels: the pose solvePnP gives is then
  // refined by the alignment as from any start.
  auto truth = ReadMesh(scene + "/truth.ply");
  ASSERT_TRUE(truth.ok());
  Json points = Json::object();
  for (const char* name : {"000", "001"}) {
    auto camera = ReadViewCamera(views + "/" + name + "/camera.json");
    ASSERT_TRUE(camera.ok());
    Json list = Json::array();
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d x = truth->vertices[k * truth->vertices.size() / 8];
      const Eigen::Vector2d px = camera->intrinsics.Project(*camera->cam_from_world_true * x);
      list.push_back({{"pixel", {px.x(), px.y()}}, {"point", {x.x(), x.y(), x.z()}}});
    }
    points[name] = list;
  }
  ASSERT_TRUE(WriteJsonFile(dir / "points.json", points).ok());
  run = RunMerge23d("--log-level warn align" + truth_mesh + " --init-points " + (dir / "points.json").string() +
                        " --out " + (dir / "poses2.json").string() + " --json",
                    false);
  ASSERT_EQ(run.exit_code, 0) << run.out;
  for (const auto& view : Json::parse(run.out)["views"]) {
    EXPECT_LT(view["rotation_error_deg"].get<double>(), 0.3) << view.dump();
    EXPECT_LT(view["translation_error_frac"].get<double>(), 0.005) << view.dump();
  }
}

}  // namespace
}  // namespace m23

namespace m23 {
namespace {

#ifdef M23_HAVE_LIGHT_SIM
// `merge23d rig lights --sim`: the real firmware in simavr behind the real serial driver.
TEST(CliRig, LightsOnTheSimulatedController) {
  CommandResult run = RunMerge23d("--log-level warn rig lights --sim --json on 12", /*merge_stderr=*/false);
  ASSERT_EQ(run.exit_code, 0) << run.out;
  const Json status = Json::parse(run.out);
  EXPECT_EQ(status["lit_channel"].get<int>(), 12);
  EXPECT_EQ(status["channels"].get<int>(), 64);
  run = RunMerge23d("rig lights --sim on 64");
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("channel 64: the controller on"), std::string::npos) << run.out;
  run = RunMerge23d("rig lights --sim dance");
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("unknown action 'dance'"), std::string::npos) << run.out;
}
#endif

// Issue 16: permission problems say so and name the path, never "no such file". The tests run as
// root, for whom permissions do not apply, so these run merge23d as nobody (util-linux's setpriv).
TEST(CliRig, PermissionProblemsAreNamedAsSuch) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to run merge23d as nobody (setpriv)";
  const std::filesystem::path dir = testing::MakeTempDir("permissions");
  std::filesystem::permissions(dir, std::filesystem::perms::owner_all | std::filesystem::perms::group_read |
                                        std::filesystem::perms::group_exec | std::filesystem::perms::others_read |
                                        std::filesystem::perms::others_exec);
  const std::string as_nobody = "setpriv --reuid=65534 --regid=65534 --clear-groups ";
  if (std::system((as_nobody + "test -x " + std::string(M23_BINARY)).c_str()) != 0) {
    GTEST_SKIP() << "nobody cannot run " << M23_BINARY << " (a build under a private folder)";
  }
  const std::string profile = "[rig]\nname = \"perm\"\n[camera]\ndriver = \"fake\"\n[lights]\nchannels = [0]\n";
  ASSERT_TRUE(WriteFileAtomic(dir / "fake.toml", profile + "[lights.controller]\nkind = \"fake\"\n").ok());
  // A session folder this user may not create.
  CommandResult run = RunMerge23d_Env(
      as_nobody, "capture --rig " + (dir / "fake.toml").string() + " --out " + (dir / "session").string());
  EXPECT_EQ(run.exit_code, 1) << run.out;
  EXPECT_NE(run.out.find((dir / "session").string()), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("Permission denied"), std::string::npos) << run.out;
  EXPECT_FALSE(std::filesystem::exists(dir / "session"));
  // A controller port this user may not open: the doctor and the driver say which group to join.
  const std::filesystem::path port = dir / "ttyM23";
  ASSERT_TRUE(WriteFileAtomic(port, "").ok());
  std::filesystem::permissions(port, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  ASSERT_TRUE(WriteFileAtomic(dir / "serial.toml",
                              profile + "[lights.controller]\nkind = \"serial\"\nport = \"" + port.string() + "\"\n")
                  .ok());
  run = RunMerge23d_Env(as_nobody, "rig doctor --rig " + (dir / "serial.toml").string());
  EXPECT_EQ(run.exit_code, 1) << run.out;
  EXPECT_NE(run.out.find(port.string() + " is not readable and writable by this user"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("sudo usermod -aG"), std::string::npos) << run.out;
  run = RunMerge23d_Env(as_nobody, "rig lights --port " + port.string() + " status");
  EXPECT_NE(run.exit_code, 0) << run.out;
  EXPECT_NE(run.out.find(port.string() + ": permission denied"), std::string::npos) << run.out;
  EXPECT_EQ(run.out.find("no such"), std::string::npos) << run.out;
}

TEST(CliRig, MissingPortIsNamed) {
  const CommandResult run = RunMerge23d("rig lights --port /dev/ttyM23NONE status");
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("/dev/ttyM23NONE: no such serial port"), std::string::npos) << run.out;
}

}  // namespace
}  // namespace m23

namespace m23 {
namespace {

// `merge23d rig camera --virtual`: the real libgphoto2 front end and our driver on the virtual camlib.
TEST(CliRig, CameraOnTheVirtualCamlib) {
  const auto dir = testing::MakeTempDir("cli-camera");
  std::filesystem::create_directories(dir / "vcam" / "queue");
  const std::string prefix = "HOME=" + dir.string() + " ";  // keep ~/.gphoto out of the test
  const std::string root = " --virtual --virtual-root " + (dir / "vcam").string();
  CommandResult run = RunMerge23d_Env(prefix, "rig camera summary" + root);
  ASSERT_EQ(run.exit_code, 0) << run.out;
  EXPECT_NE(run.out.find("merge23d Virtual DSLR"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("iso: 100"), std::string::npos) << run.out;
  run = RunMerge23d_Env(prefix, "rig camera set iso=12345" + root);
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.out.find("the camera does not offer '12345'; it offers: 100, 200"), std::string::npos) << run.out;
}

}  // namespace
}  // namespace m23

namespace m23 {
namespace {

TEST(CliPs, UwGreySphereAndAWrongLightFile) {
  M23_REQUIRE_SHARED_DATA(list, "psm-uw/gray.txt");
  M23_REQUIRE_SHARED_DATA(lights, "psm-uw/lights.txt");
  const auto dir = testing::MakeTempDir("cli-ps");
  CommandResult run = RunMerge23d("--log-level warn ps --images " + list.string() + " --lights " + lights.string() +
                                      " --gamma 1 --json --out " + (dir / "gray").string(),
                                  /*merge_stderr=*/false);
  ASSERT_EQ(run.exit_code, 0) << run.out;
  const Json summary = Json::parse(run.out);
  EXPECT_GT(summary["pixels"].get<int>(), 30000);  // the sphere's mask is about 37,000 pixels
  EXPECT_TRUE(summary["usable"].get<bool>());
  EXPECT_TRUE(std::filesystem::exists(dir / "gray" / "normals.exr"));
  // A run that fails (a mask that leaves no pixel) leaves the good run's outputs as they were,
  // and what else is in --out.
  const auto before = ReadTextFile(dir / "gray" / "normals.exr");
  ASSERT_TRUE(before.ok());
  std::ofstream(dir / "gray" / "notes.txt") << "mine";
  const auto entries = [&] {
    return std::distance(std::filesystem::directory_iterator(dir / "gray"), std::filesystem::directory_iterator());
  };
  const auto count = entries();
  const auto map = ReadNormalMap(dir / "gray" / "normals.exr");
  ASSERT_TRUE(map.ok());
  ASSERT_TRUE(WriteMask(dir / "none.png", cv::Mat::zeros(map->mask.size(), CV_8U)).ok());
  run = RunMerge23d("--log-level warn ps --images " + list.string() + " --lights " + lights.string() +
                    " --gamma 1 --mask " + (dir / "none.png").string() + " --out " + (dir / "gray").string());
  EXPECT_EQ(run.exit_code, 1) << run.out;
  EXPECT_NE(run.out.find("left as it was"), std::string::npos) << run.out;
  EXPECT_EQ(*ReadTextFile(dir / "gray" / "normals.exr"), *before);
  EXPECT_EQ(*ReadTextFile(dir / "gray" / "notes.txt"), "mine");
  EXPECT_EQ(entries(), count);  // nothing added, nothing staged left behind
  // Eleven directions for twelve images.
  const auto short_lights = dir / "eleven.txt";
  std::FILE* f = std::fopen(short_lights.c_str(), "w");
  std::fputs("11\n", f);
  for (int i = 0; i < 11; ++i) std::fputs("0 0 1\n", f);
  std::fclose(f);
  run = RunMerge23d("ps --images " + list.string() + " --lights " + short_lights.string() + " --out " +
                    (dir / "bad").string());
  EXPECT_EQ(run.exit_code, 2) << run.out;
  EXPECT_NE(run.out.find("eleven.txt"), std::string::npos) << run.out;
}

}  // namespace
}  // namespace m23
