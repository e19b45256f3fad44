// Photometric stereo against renders with known normals: a large and a small sphere (the small
// one in front, casting shadows on the large one), Lambertian with per-channel albedo and
// per-light, per-channel intensities, optionally with cast shadows (rays toward each light), a
// Blinn-Phong highlight, room light removed through an ambient frame and near lights; 16-bit quantisation and
// seeded Gaussian sensor noise.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>

#include "core/json.h"
#include "core/raycaster.h"
#include "core/shapes.h"
#include "image/row_decode.h"
#include "pipeline/ps_files.h"
#include "reconstruct/photometric/photometric_stereo.h"
#include "tests/reconstruct/photometric/decoder.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

struct RenderOptions {
  bool cast_shadows = false;  // visibility of each light by a ray from the surface
  double specular = 0;        // Blinn-Phong weight (white), exponent 40
  double shadow_fill = 0.1;   // a shadowed sample keeps this fraction of its direct light (soft shadows)
  double ambient = 0;         // room light in every frame, fraction of full scale times albedo; its
                              // frame (all lights off, own noise) is given to the solver
  bool near = false;          // point lights 4 units from the object's centre, inverse-square
  double noise_dn = 20;       // sensor noise, 16-bit counts (standard deviation)
  int lights = 24;
  uint64_t seed = 1;
};

struct Capture {
  std::vector<cv::Mat> images;  // CV_16UC3, B, G, R
  cv::Mat ambient;              // CV_16UC3 frame with every light off, or empty
  LightSet lights;
  NormalMap truth;
  cv::Mat albedo;  // CV_32FC3, B, G, R
  cv::Mat depth;   // CV_32F
  CameraIntrinsics intrinsics;
};

Mesh TwoSpheres(int* big_faces) {
  Mesh mesh = MakeSphere(5);
  *big_faces = static_cast<int>(mesh.faces.size());
  const Mesh small = MakeSphere(4);
  const int offset = static_cast<int>(mesh.vertices.size());
  for (size_t v = 0; v < small.vertices.size(); ++v) {
    mesh.vertices.push_back(0.45 * small.vertices[v] + Eigen::Vector3d(0.85, -0.65, -0.75));
    mesh.normals.push_back(small.normals[v]);
  }
  for (const Eigen::Vector3i& f : small.faces) mesh.faces.push_back(f + Eigen::Vector3i::Constant(offset));
  return mesh;
}

Capture Render(const RenderOptions& o) {
  Capture cap;
  int big_faces = 0;
  const Mesh mesh = TwoSpheres(&big_faces);
  auto caster = RayCaster::Create(mesh);
  M23_CHECK(caster.ok()) << caster.status().ToString();
  cap.intrinsics = CameraIntrinsics::FromFieldOfView(200, 160, 36);
  const Eigen::Vector3d t(0, 0, 5);  // camera at (0, 0, -5) looking along +z: world axes = camera axes
  const RenderedView view = (*caster)->Render(cap.intrinsics, Rigid3d(Eigen::Quaterniond::Identity(), t));
  cap.truth = {view.normals.clone(), view.mask.clone()};
  cap.depth = view.depth.clone();
  const int w = cap.intrinsics.width, h = cap.intrinsics.height;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!view.mask.at<uint8_t>(y, x)) cap.truth.normals.at<cv::Vec3f>(y, x) = cv::Vec3f(0, 0, 0);
    }
  }

  const Eigen::Vector3d center_in_cam = t;
  for (int i = 0; i < o.lights; ++i) {
    const double elevation = (15.0 + 40.0 * (i % 5) / 4.0) * M_PI / 180;
    const double azimuth = 2 * M_PI * i / o.lights;
    Light light;
    light.direction = Eigen::Vector3d(std::sin(elevation) * std::cos(azimuth), std::sin(elevation) * std::sin(azimuth),
                                      -std::cos(elevation));
    light.intensity_rgb =
        Eigen::Vector3d(1 + 0.2 * std::sin(i), 1 + 0.15 * std::cos(1.3 * i), 0.9 + 0.1 * std::sin(2 * i));
    if (o.near) light.position = center_in_cam + 4.0 * light.direction;
    cap.lights.lights.push_back(light);
  }
  cap.lights.source = "synthetic lights";

  // Surface points, normals and albedo of the hit pixels.
  std::vector<cv::Point> pixels;
  std::vector<Eigen::Vector3d> points, normals, albedo_bgr;
  cap.albedo = cv::Mat(h, w, CV_32FC3, cv::Scalar::all(0));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!view.mask.at<uint8_t>(y, x)) continue;
      pixels.emplace_back(x, y);
      points.push_back(cap.intrinsics.Unproject(Eigen::Vector2d(x, y)) * view.depth.at<float>(y, x));
      const cv::Vec3f n = view.normals.at<cv::Vec3f>(y, x);
      normals.emplace_back(n[0], n[1], n[2]);
      const bool big = view.triangle_id.at<int>(y, x) < big_faces;
      albedo_bgr.push_back(big ? Eigen::Vector3d(0.4, 0.55, 0.7) : Eigen::Vector3d(0.8, 0.6, 0.35));
      const Eigen::Vector3d& a = albedo_bgr.back();
      cap.albedo.at<cv::Vec3f>(y, x) = cv::Vec3f(a[0], a[1], a[2]);
    }
  }
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0, o.noise_dn);
  const double scale = o.near ? 52000.0 * 16 : 52000.0;
  for (int i = 0; i < o.lights; ++i) {
    const Light& light = cap.lights.lights[i];
    std::vector<Eigen::Vector3d> origins(points.size()), directions(points.size());
    for (size_t p = 0; p < points.size(); ++p) {
      directions[p] = o.near ? (*light.position - points[p]).normalized() : light.direction;
      origins[p] = points[p] - t + 1e-3 * normals[p];  // world frame
    }
    std::vector<float> hit;
    if (o.cast_shadows) hit = (*caster)->CastRays(origins, directions);
    cv::Mat image(h, w, CV_16UC3, cv::Scalar::all(0));
    for (size_t p = 0; p < points.size(); ++p) {
      const Eigen::Vector3d& l = directions[p];
      const double falloff = o.near ? 1.0 / (*light.position - points[p]).squaredNorm() : 1.0;
      const bool lit = !o.cast_shadows || std::isinf(hit[p]);
      const double shade = std::max(0.0, l.dot(normals[p]));
      const Eigen::Vector3d half = (l - points[p].normalized()).normalized();
      const double spec = shade > 0 ? o.specular * std::pow(std::max(0.0, half.dot(normals[p])), 40) : 0;
      cv::Vec3w& out = image.at<cv::Vec3w>(pixels[p]);
      for (int c = 0; c < 3; ++c) {
        const double e = light.intensity_rgb[2 - c];
        const double direct = (lit ? 1.0 : o.shadow_fill) * scale * falloff * e * (albedo_bgr[p][c] * shade + spec);
        const double v = direct + 52000.0 * o.ambient * albedo_bgr[p][c] + noise(rng);
        out[c] = static_cast<uint16_t>(std::clamp(std::lround(v), 0L, 65535L));
      }
    }
    cap.images.push_back(image);
  }
  if (o.ambient > 0) {
    cap.ambient = cv::Mat(h, w, CV_16UC3, cv::Scalar::all(0));
    for (size_t p = 0; p < points.size(); ++p) {
      cv::Vec3w& out = cap.ambient.at<cv::Vec3w>(pixels[p]);
      for (int c = 0; c < 3; ++c) {
        const double v = 52000.0 * o.ambient * albedo_bgr[p][c] + noise(rng);
        out[c] = static_cast<uint16_t>(std::clamp(std::lround(v), 0L, 65535L));
      }
    }
  }
  return cap;
}

struct Outcome {
  AngularErrorStats errors;
  PsResult result;
};

Outcome Solve(const Capture& cap, const PsOptions& options, bool give_depth = false) {
  auto stack = InMemoryImageStack::Create(cap.images, cap.ambient);
  M23_CHECK(stack.ok()) << stack.status().ToString();
  auto result = RunPhotometricStereo(**stack, cap.lights, cap.truth.mask, options, give_depth ? cap.depth : cv::Mat());
  M23_CHECK(result.ok()) << result.status().ToString();
  return {CompareNormalMaps(result->normals, cap.truth), *result};
}

PsOptions Method(const std::string& method) {
  PsOptions o;
  o.method = method;
  o.tile_rows = 13;  // bands that do not divide the height
  return o;
}

double MedianAlbedoRelativeError(const PsResult& result, const Capture& cap) {
  std::vector<double> errors;
  for (int y = 0; y < cap.albedo.rows; ++y) {
    for (int x = 0; x < cap.albedo.cols; ++x) {
      if (!result.normals.mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f a = result.albedo.at<cv::Vec3f>(y, x), b = cap.albedo.at<cv::Vec3f>(y, x);
      for (int c = 0; c < 3; ++c) errors.push_back(std::abs(a[c] / 52000.0 - b[c]) / b[c]);
    }
  }
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  return errors[errors.size() / 2];
}

// Issue 6: Lambertian without shadows, L2 under 0.5 degrees mean error.
TEST(PhotometricSynthetic, LambertianL2UnderHalfDegree) {
  const Capture cap = Render({});
  const Outcome l2 = Solve(cap, Method("l2"));
  const Outcome robust = Solve(cap, Method("robust"));
  std::printf("measured lambertian: l2 mean %.3f median %.3f, robust mean %.3f median %.3f deg, %lld px\n",
              l2.errors.mean_deg, l2.errors.median_deg, robust.errors.mean_deg, robust.errors.median_deg,
              static_cast<long long>(l2.errors.pixels));
  EXPECT_GT(l2.errors.pixels, 0.95 * cv::countNonZero(cap.truth.mask));
  EXPECT_LT(l2.errors.mean_deg, 0.5);
  EXPECT_LT(robust.errors.mean_deg, 0.5);
  // Per-channel albedo, intensities divided out: the image scale is 52000 per unit albedo.
  EXPECT_LT(MedianAlbedoRelativeError(l2.result, cap), 0.01);
  EXPECT_LT(MedianAlbedoRelativeError(robust.result, cap), 0.01);
}

struct Comparison {
  Outcome l2, robust, rank_only;
};

Comparison Compare(const RenderOptions& r, const char* label) {
  const Capture cap = Render(r);
  PsOptions rank_only = Method("robust");
  rank_only.irls_iterations = 0;
  rank_only.consensus_triples = 0;
  Comparison out{Solve(cap, Method("l2")), Solve(cap, Method("robust")), Solve(cap, rank_only)};
  std::printf(
      "measured %s: l2 mean %.3f median %.3f; robust mean %.3f median %.3f (%.2f inliers of %d); "
      "rank-drop only mean %.3f median %.3f deg\n",
      label, out.l2.errors.mean_deg, out.l2.errors.median_deg, out.robust.errors.mean_deg, out.robust.errors.median_deg,
      out.robust.result.mean_inliers, r.lights, out.rank_only.errors.mean_deg, out.rank_only.errors.median_deg);
  return out;
}

// Single-channel input (the green channel, with the green intensities): the mono path.
TEST(PhotometricSynthetic, MonochromeImagesUseTheMeanIntensity) {
  Capture cap = Render({});
  for (cv::Mat& image : cap.images) {
    cv::Mat green;
    cv::extractChannel(image, green, 1);
    image = green;
  }
  for (Light& light : cap.lights.lights) light.intensity_rgb.setConstant(light.intensity_rgb[1]);
  const Outcome mono = Solve(cap, Method("robust"));
  std::printf("measured mono: robust mean %.3f deg\n", mono.errors.mean_deg);
  EXPECT_LT(mono.errors.mean_deg, 0.5);
  ASSERT_EQ(mono.result.albedo.channels(), 1);
  const cv::Vec3f truth = cap.albedo.at<cv::Vec3f>(80, 100);
  ASSERT_TRUE(mono.result.normals.mask.at<uint8_t>(80, 100));
  EXPECT_NEAR(mono.result.albedo.at<float>(80, 100) / 52000.0, truth[1], 0.01 * truth[1]);
}

// Issue 6: with cast shadows and highlights, robust clearly better than L2. Shadows are soft
// (10% of the direct light remains, so they stay above the noise floor and reach the solver) and
// a 2% room light is removed through the ambient frame. Measured (seed 1), mean / median degrees:
// shadows only, L2 1.264 / 0.019, robust 0.064 / 0.018; highlights only, L2 4.853 / 1.766, robust
// 0.859 / 0.183; both, L2 6.006 / 3.433, robust 0.898 / 0.176. Before the consensus start (issue
// 17) robust gave 0.72, 1.06 and 1.76: the crescent near the silhouette, shadowed from 25-50% of the
// lights, where soft shadows are brighter than the lit grazing samples and rank dropping alone
// keeps the wrong ones. What remains sits at the spheres' centres, where up to five lights of the
// innermost ring are in the highlight at once.
TEST(PhotometricSynthetic, RobustBeatsL2WithShadowsAndHighlights) {
  RenderOptions shadows;
  shadows.cast_shadows = true;
  shadows.ambient = 0.02;
  const Comparison s = Compare(shadows, "shadows");
  EXPECT_LT(s.robust.errors.mean_deg, 0.15);  // 20 times better than L2: the shadows are found
  EXPECT_LT(s.robust.errors.mean_deg, s.rank_only.errors.mean_deg);

  RenderOptions highlights;
  highlights.specular = 0.6;
  const Comparison h = Compare(highlights, "highlights");
  EXPECT_LT(h.robust.errors.mean_deg, 0.25 * h.l2.errors.mean_deg);

  RenderOptions both = shadows;
  both.specular = 0.6;
  const Comparison b = Compare(both, "shadows+highlights");
  EXPECT_GT(b.l2.errors.mean_deg, 4.0);
  EXPECT_LT(b.robust.errors.mean_deg, 1.0);  // issue 17's bound
  EXPECT_LT(b.robust.errors.median_deg, 0.25);
  EXPECT_LT(b.robust.errors.mean_deg, b.rank_only.errors.mean_deg);
}

// Issue 17: the block solver's robust path gives what the per-pixel solve gives. A pixel the
// least-squares fit explains (every residual within the cut at the minimum scale) keeps that fit;
// forcing every pixel through the per-pixel robust solve (min_scale_fraction tiny, so no pixel
// passes the test) changes the Lambertian result by less than 0.005 degree.
TEST(PhotometricSynthetic, PixelsTheLeastSquaresFitExplainsSkipTheRobustSolve) {
  const Capture cap = Render({});
  const Outcome fast = Solve(cap, Method("robust"));
  PsOptions all = Method("robust");
  all.min_scale_fraction = 1e-9;
  const Outcome slow = Solve(cap, all);
  std::printf("measured lambertian robust: %.4f deg with %lld of %lld pixels solved one by one, %.4f with all\n",
              fast.errors.mean_deg, static_cast<long long>(fast.result.robust_pixels),
              static_cast<long long>(fast.result.pixels), slow.errors.mean_deg);
  EXPECT_LT(fast.result.robust_pixels, 0.05 * fast.result.pixels);
  EXPECT_GT(slow.result.robust_pixels, 0.95 * slow.result.pixels);
  EXPECT_NEAR(fast.errors.mean_deg, slow.errors.mean_deg, 0.005);
}

TEST(PhotometricSynthetic, NearLightsNeedTheNearModel) {
  RenderOptions r;
  r.near = true;
  const Capture cap = Render(r);
  PsOptions near = Method("l2");
  near.near_light = true;
  near.intrinsics = cap.intrinsics;
  const Outcome with_model = Solve(cap, near, /*give_depth=*/true);
  near.near_depth = 5.0;  // a constant depth estimate: the object's distance from the rig
  const Outcome constant_depth = Solve(cap, near);
  const Outcome distant = Solve(cap, Method("l2"));
  std::printf("measured near lights: model+depth map %.3f, model+constant depth %.3f, distant model %.3f deg\n",
              with_model.errors.mean_deg, constant_depth.errors.mean_deg, distant.errors.mean_deg);
  EXPECT_LT(with_model.errors.mean_deg, 0.5);
  EXPECT_LT(constant_depth.errors.mean_deg, distant.errors.mean_deg);
  EXPECT_GT(distant.errors.mean_deg, 2 * with_model.errors.mean_deg);
}

TEST(PhotometricSynthetic, OptionsNameTheBadField) {
  PsOptions o;
  o.method = "l1";
  EXPECT_EQ(o.Check().message(), "ps: method: must be 'l2' or 'robust', got 'l1'");
  o = PsOptions();
  o.tile_rows = 0;
  EXPECT_EQ(o.Check().message(), "ps: tile_rows: must be >= 1, got 0");
  o = PsOptions();
  o.min_inliers = 2;
  EXPECT_EQ(o.Check().message(), "ps: min_inliers: must be >= 3, got 2");
  o = PsOptions();
  o.tukey_c = std::numeric_limits<double>::infinity();
  EXPECT_EQ(o.Check().code(), StatusCode::kInvalidInput);
}

// Writes the capture as 16-bit PNGs, a list, our lights.json and the truth; returns the list.
fs::path WriteCapture(const Capture& cap, const fs::path& dir) {
  std::ofstream list(dir / "images.txt");
  list << cap.images.size() << "\n";
  for (size_t i = 0; i < cap.images.size(); ++i) {
    const std::string name = "img_" + std::to_string(i) + ".png";
    M23_CHECK(WriteImage(dir / name, cap.images[i]).ok());
    list << name << "\n";
  }
  M23_CHECK(WriteLightsJson(dir / "lights.json", cap.lights).ok());
  M23_CHECK(WriteNormalMap(dir / "truth.exr", cap.truth).ok());
  M23_CHECK(WriteMask(dir / "mask.png", cap.truth.mask).ok());
  return dir / "images.txt";
}

// Arguments of a run on the capture written into `dir`, lights from our lights.json; the PNGs
// decoded by rows as `merge23d ps` does (`by_rows`), or whole through the scratch file.
PsCommandArgs ArgsFor(const Capture& cap, const fs::path& dir, bool by_rows = true) {
  PsCommandArgs args;
  args.images = WriteCapture(cap, dir).string();
  args.lights = (dir / "lights.json").string();
  args.out = (dir / "out").string();
  args.decode = testing::CameraDecoder();
  if (by_rows) args.open_rows = RowDecoderOpener();
  return args;
}

// Issue 17: frames decoded by rows while the solve runs give exactly the pixels, hence exactly the
// normals, albedo and confidence, of frames decoded whole into the scratch file, with an ambient
// frame and bands that do not divide the height.
TEST(PhotometricCommand, FilesByRowsGiveExactlyTheScratchStacksResult) {
  RenderOptions r;
  r.lights = 12;
  r.ambient = 0.05;
  r.cast_shadows = true;
  const Capture cap = Render(r);
  const fs::path dir = testing::MakeTempDir("ps_rows");
  std::vector<fs::path> files;
  for (size_t i = 0; i < cap.images.size(); ++i) {
    files.push_back(dir / ("img_" + std::to_string(i) + ".png"));
    ASSERT_TRUE(WriteImage(files.back(), cap.images[i]).ok());
  }
  ASSERT_TRUE(WriteImage(dir / "ambient.png", cap.ambient).ok());
  PsOptions options;
  options.tile_rows = 7;
  options.threads = 2;
  std::vector<PsResult> results;
  for (bool by_rows : {true, false}) {
    auto stack = OpenImageFiles(files, dir / "ambient.png", testing::CameraDecoder(), dir, options.tile_rows, 2,
                                by_rows ? RowDecoderOpener() : RowReaderOpener());
    ASSERT_TRUE(stack.ok()) << stack.status().ToString();
    ASSERT_TRUE((*stack)->has_ambient());
    auto result = RunPhotometricStereo(**stack, cap.lights, cap.truth.mask, options);
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    results.push_back(*std::move(result));
  }
  EXPECT_GT(results[0].pixels, 1000);
  EXPECT_EQ(results[0].pixels, results[1].pixels);
  EXPECT_EQ(cv::norm(results[0].normals.normals, results[1].normals.normals, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(results[0].normals.mask, results[1].normals.mask, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(results[0].albedo, results[1].albedo, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(results[0].confidence, results[1].confidence, cv::NORM_INF), 0.0);
  EXPECT_LT(CompareNormalMaps(results[0].normals, cap.truth).mean_deg, 1.0);
  // A stack by rows is read from the top in order; asking for another band is refused.
  auto stack = OpenImageFiles(files, {}, testing::CameraDecoder(), dir, 8, 1, RowDecoderOpener());
  ASSERT_TRUE(stack.ok());
  std::vector<cv::Mat> band;
  cv::Mat ambient;
  EXPECT_FALSE((*stack)->ReadRows(8, 8, &band, &ambient).ok());
  EXPECT_TRUE((*stack)->ReadRows(0, 8, &band, &ambient).ok());
  EXPECT_EQ(cv::norm(band[3], cap.images[3].rowRange(0, 8), cv::NORM_INF), 0.0);
}

TEST(PhotometricCommand, FilesThroughTheScratchStackGiveTheSameAccuracy) {
  const Capture cap = Render({});
  const fs::path dir = testing::MakeTempDir("ps_command");
  PsCommandArgs args = ArgsFor(cap, dir, /*by_rows=*/false);
  args.mask = (dir / "mask.png").string();
  args.truth = (dir / "truth.exr").string();
  args.json = true;
  args.options.method = "l2";
  args.options.tile_rows = 7;
  std::ostringstream out;
  const Status status = RunPsCommand(args, out);
  ASSERT_TRUE(status.ok()) << status.ToString();
  const Json summary = Json::parse(out.str());
  EXPECT_GT(summary["pixels"].get<int64_t>(), 0);
  EXPECT_GE(summary["seconds"].get<double>(), 0);
  EXPECT_LT(summary["mean_angular_error_deg"].get<double>(), 0.5) << out.str();
  EXPECT_LT(summary["median_angular_error_deg"].get<double>(), 0.5);
  for (const char* file : {"normals.exr", "normals.json", "normals_preview.png", "albedo.exr", "albedo_preview.png",
                           "mask.png", "confidence.exr", "ps.json"}) {
    EXPECT_TRUE(fs::exists(dir / "out" / file)) << file;
  }
  auto reread = ReadNormalMap(dir / "out" / "normals.exr", dir / "out" / "mask.png");
  ASSERT_TRUE(reread.ok()) << reread.status().ToString();
  EXPECT_LT(CompareNormalMaps(*reread, cap.truth).mean_deg, 0.5);
  for (const auto& entry : fs::directory_iterator(dir / "out")) {
    EXPECT_EQ(entry.path().filename().string().find("ps_scratch"), std::string::npos) << "scratch file left";
  }
}

// A frame whose pixel data ends early opens by rows (its header is whole) and fails when the solve
// reaches the cut: the run fails naming the file, and no outputs are left that look complete.
TEST(PhotometricCommand, FrameCutShortFailsByRowsNamingIt) {
  RenderOptions r;
  r.lights = 6;
  const Capture cap = Render(r);
  const fs::path dir = testing::MakeTempDir("ps_command");
  PsCommandArgs args = ArgsFor(cap, dir);
  args.options.tile_rows = 16;
  const fs::path cut = dir / "img_2.png";
  fs::resize_file(cut, fs::file_size(cut) * 2 / 3);
  std::ostringstream out;
  const Status status = RunPsCommand(args, out);
  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.code(), StatusCode::kInvalidInput);
  EXPECT_NE(status.message().find("img_2.png: PNG data"), std::string::npos) << status.ToString();
  EXPECT_FALSE(fs::exists(dir / "out" / "normals.exr"));
  EXPECT_FALSE(fs::exists(dir / "out" / "ps.json"));
}

TEST(PhotometricCommand, WrongLightCountNamesTheLightFile) {
  RenderOptions r;
  r.lights = 6;
  const Capture cap = Render(r);
  const fs::path dir = testing::MakeTempDir("ps_command");
  PsCommandArgs args = ArgsFor(cap, dir);
  std::ofstream(dir / "lights.txt") << "5\n0 0 1\n0.3 0 0.95\n0 0.3 0.95\n-0.3 0 0.95\n0 -0.3 0.95\n";
  args.lights = (dir / "lights.txt").string();
  std::ostringstream out;
  const Status status = RunPsCommand(args, out);
  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.code(), StatusCode::kInvalidInput);
  EXPECT_NE(status.message().find("lights.txt: 5 lights but"), std::string::npos) << status.message();
  EXPECT_NE(status.message().find("6 images"), std::string::npos) << status.message();
}

// Issue 17: frames are decoded on several threads; a frame of another size is still named against
// the list's first file, and the list's first bad file is the one named.
TEST(PhotometricCommand, ImageOfAnotherSizeNamesItAndTheFirst) {
  RenderOptions r;
  r.lights = 8;
  const Capture cap = Render(r);
  for (bool by_rows : {true, false}) {
    SCOPED_TRACE(by_rows ? "decoded by rows" : "through the scratch file");
    const fs::path dir = testing::MakeTempDir("ps_command");
    PsCommandArgs args = ArgsFor(cap, dir, by_rows);
    cv::Mat smaller;
    cv::resize(cap.images[5], smaller, cv::Size(100, 80));
    ASSERT_TRUE(WriteImage(dir / "img_5.png", smaller).ok());
    ASSERT_TRUE(WriteImage(dir / "img_6.png", smaller).ok());
    std::ostringstream out;
    const Status status = RunPsCommand(args, out);
    ASSERT_FALSE(status.ok());
    EXPECT_EQ(status.code(), StatusCode::kInvalidInput);
    EXPECT_NE(status.message().find("img_5.png: image is 100x80x3 but"), std::string::npos) << status.message();
    EXPECT_NE(status.message().find("img_0.png is 200x160x3"), std::string::npos) << status.message();
  }
}

TEST(PhotometricCommand, UnreadableImageNamesTheFile) {
  RenderOptions r;
  r.lights = 6;
  const Capture cap = Render(r);
  for (bool by_rows : {true, false}) {
    SCOPED_TRACE(by_rows ? "decoded by rows" : "through the scratch file");
    const fs::path dir = testing::MakeTempDir("ps_command");
    PsCommandArgs args = ArgsFor(cap, dir, by_rows);
    std::ofstream(dir / "img_3.png", std::ios::trunc) << "this is not a PNG";
    std::ostringstream out;
    const Status status = RunPsCommand(args, out);
    ASSERT_FALSE(status.ok());
    EXPECT_NE(status.message().find("img_3.png"), std::string::npos) << status.ToString();
    // A missing file named by the list: the list's line and the file.
    fs::remove(dir / "img_4.png");
    const Status missing = RunPsCommand(args, out);
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.message().find("images.txt:6"), std::string::npos) << missing.ToString();
    EXPECT_NE(missing.message().find("img_4.png"), std::string::npos) << missing.ToString();
  }
}

}  // namespace
}  // namespace m23
