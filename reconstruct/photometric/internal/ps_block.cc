#include "reconstruct/photometric/internal/ps_block.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstring>

// The vectorised stages work on 8 pixels at a time with GCC's vector extensions (also clang's),
// so each stage keeps its sums in registers while it walks the lights. On x86-64 with GCC they are
// built twice, for x86-64-v3 (AVX2 with FMA) and for the baseline SSE2, and the loader picks one
// for the machine (target_clones, an ifunc); elsewhere the compiler lowers the vectors to what the
// target has.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define M23_SIMD_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#pragma GCC diagnostic ignored "-Wpsabi"  // 32-byte vectors in always-inlined helpers only
#else
#define M23_SIMD_CLONES
#endif
#if defined(__clang__)
#pragma clang diagnostic ignored "-Wpsabi"  // clang: the same, for the baseline build's helpers
#endif
#define M23_INLINE inline __attribute__((always_inline))

namespace m23::ps_internal {
namespace {

constexpr int K = kBlockPixels;
constexpr int kLanes = 8;
constexpr int kPrefetchPixels = 64;
static_assert(K % kLanes == 0);

typedef float V __attribute__((vector_size(32)));
typedef int32_t VI __attribute__((vector_size(32)));
typedef uint16_t VU16 __attribute__((vector_size(16)));

M23_INLINE V Load(const float* p) {
  V v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
M23_INLINE void Store(float* p, V v) {
  std::memcpy(p, &v, sizeof v);
}
M23_INLINE V Splat(float x) {
  return V{} + x;
}
M23_INLINE V Select(VI mask, V a, V b) {
  return (V)((mask & (VI)a) | (~mask & (VI)b));
}
M23_INLINE V Max(V a, V b) {
  return Select(a > b, a, b);
}
M23_INLINE V Abs(V a) {
  return (V)((VI)a & 0x7fffffff);
}
M23_INLINE V ToFloat(const uint16_t* p) {
  VU16 raw;
  std::memcpy(&raw, p, sizeof raw);
  return __builtin_convertvector(__builtin_convertvector(raw, VI), V);
}

// 8 pixels of `CH` interleaved 16-bit channels as one float vector a channel; a chunk shorter
// than 8 is read through a zero-padded copy.
template <int CH>
M23_INLINE void LoadPixels(const uint16_t* src, int n, V* out) {
  uint16_t padded[kLanes * CH] = {};
  if (n < kLanes) {
    std::memcpy(padded, src, sizeof(uint16_t) * n * CH);
    src = padded;
  }
  if constexpr (CH == 1) {
    out[0] = ToFloat(src);
  } else {
    const V x0 = ToFloat(src), x1 = ToFloat(src + 8), x2 = ToFloat(src + 16);
    V t = __builtin_shufflevector(x0, x1, 0, 3, 6, 9, 12, 15, 0, 0);
    out[0] = __builtin_shufflevector(t, x2, 0, 1, 2, 3, 4, 5, 10, 13);
    t = __builtin_shufflevector(x0, x1, 1, 4, 7, 10, 13, 0, 0, 0);
    out[1] = __builtin_shufflevector(t, x2, 0, 1, 2, 3, 4, 8, 11, 14);
    t = __builtin_shufflevector(x0, x1, 2, 5, 8, 11, 14, 0, 0, 0);
    out[2] = __builtin_shufflevector(t, x2, 0, 1, 2, 3, 4, 9, 12, 15);
  }
}

// Accumulator rows of sums_ (K floats each): the normal equations and the residual test, then
// (reused) the albedo stage's sums.
enum Sum { kRx, kRy, kRz, kAxx, kAxy, kAxz, kAyy, kAyz, kAzz, kCount, kMaxAbs, kDark, kSolved, kValid, kSums };
enum AlbedoSum { kNum0, kNum1, kNum2, kDen, kRes2, kWsum, kInliers, kAlbedoSums };
static_assert(static_cast<int>(kAlbedoSums) <= static_cast<int>(kSums));

// What the stages read and write for one block: the view's constants, the block's input, and the
// [light][pixel] arrays (g: channel mean, c: per channel, u: usable 1/0, w: weight of the final
// fit (u itself where no pixel needed the robust solve), l and fall: near lights' per-pixel
// directions and fall-off).
struct Arrays {
  const ViewConstants& v;
  const BlockInput& in;
  float *g, *c, *u, *w, *lx, *ly, *lz, *fall;  // w may point at u's array
  float *bx, *by, *bz, *nx, *ny, *nz, *rho;
  float* sums;
};

// Direction toward light i of the chunk's 8 pixels at p.
template <bool kNear>
M23_INLINE void Direction(const Arrays& a, int i, int p, V* x, V* y, V* z) {
  if constexpr (kNear) {
    *x = Load(a.lx + i * K + p);
    *y = Load(a.ly + i * K + p);
    *z = Load(a.lz + i * K + p);
  } else {
    *x = Splat(a.v.lx[i]);
    *y = Splat(a.v.ly[i]);
    *z = Splat(a.v.lz[i]);
  }
}

// Stages 1 and 2 for the chunk at p (n pixels): radiometry of every light's samples (ambient,
// clipping, noise floor, intensity, fall-off, channel mean; unusable samples are 0 in g and c),
// and the normal equations A = sum u l l^T, rhs = sum g l, count = sum u.
template <int CH, bool kAmbient, bool kNear>
M23_INLINE void RadiometryAndNormalEquationsImpl(const Arrays& a, int p, int n) {
  const ViewConstants& v = a.v;
  V rx{}, ry{}, rz{}, axx{}, axy{}, axz{}, ayy{}, ayz{}, azz{}, count{};
  V ambient[CH];
  if constexpr (kAmbient) LoadPixels<CH>(a.in.ambient + p * CH, n, ambient);
  const V one = Splat(1.f);
  for (int i = 0; i < v.lights; ++i) {
    V raw[CH];
    // 32 or more streams, one a light, are more than the hardware prefetcher follows: ask for
    // each light's data a few chunks ahead (a hint; past the row's end it does nothing).
    __builtin_prefetch(a.in.rows[i] + (p + kPrefetchPixels) * CH);
    LoadPixels<CH>(a.in.rows[i] + p * CH, n, raw);
    V brightest = raw[0], sum{};
    for (int k = 1; k < CH; ++k) brightest = Max(brightest, raw[k]);
    for (int k = 0; k < CH; ++k) {
      if constexpr (kAmbient) raw[k] -= ambient[k];
      sum += raw[k];
    }
    const VI usable = ~(brightest >= Splat(v.saturation[i])) & (sum >= Splat(v.floor[i]));
    const V u = Select(usable, one, V{});
    const V scale = kNear ? u * Load(a.fall + i * K + p) : u;
    V mean{};
    for (int k = 0; k < CH; ++k) {
      const V corrected = raw[k] * (scale * v.inv_intensity[i * 3 + k]);
      Store(a.c + (i * CH + k) * K + p, corrected);
      mean += corrected;
    }
    const V g = mean * (1.f / CH);
    Store(a.g + i * K + p, g);
    Store(a.u + i * K + p, u);
    V x, y, z;
    Direction<kNear>(a, i, p, &x, &y, &z);
    rx += x * g;
    ry += y * g;
    rz += z * g;
    const V ux = u * x, uy = u * y;
    axx += ux * x;
    axy += ux * y;
    axz += ux * z;
    ayy += uy * y;
    ayz += uy * z;
    azz += u * z * z;
    count += u;
  }
  float* s = a.sums;
  Store(s + kRx * K + p, rx);
  Store(s + kRy * K + p, ry);
  Store(s + kRz * K + p, rz);
  Store(s + kAxx * K + p, axx);
  Store(s + kAxy * K + p, axy);
  Store(s + kAxz * K + p, axz);
  Store(s + kAyy * K + p, ayy);
  Store(s + kAyz * K + p, ayz);
  Store(s + kAzz * K + p, azz);
  Store(s + kCount * K + p, count);
}

template <int CH, bool kAmbient>
M23_INLINE void RadiometryAndNormalEquationsFor(const Arrays& a, int p, int n) {
  a.v.near_light ? RadiometryAndNormalEquationsImpl<CH, kAmbient, true>(a, p, n)
                 : RadiometryAndNormalEquationsImpl<CH, kAmbient, false>(a, p, n);
}

M23_SIMD_CLONES void RadiometryAndNormalEquations(const Arrays& a, int count) {
  for (int p = 0; p < count; p += kLanes) {
    const int n = std::min(kLanes, count - p);
    if (a.v.channels == 3) {
      a.in.ambient ? RadiometryAndNormalEquationsFor<3, true>(a, p, n)
                   : RadiometryAndNormalEquationsFor<3, false>(a, p, n);
    } else {
      a.in.ambient ? RadiometryAndNormalEquationsFor<1, true>(a, p, n)
                   : RadiometryAndNormalEquationsFor<1, false>(a, p, n);
    }
  }
}

// Stage 3: per pixel, the largest |residual| of the usable samples under the fit b, and whether
// a usable sample is predicted unlit (l . b <= 0).
template <bool kNear>
M23_INLINE void ResidualsImpl(const Arrays& a, int p) {
  const V bx = Load(a.bx + p), by = Load(a.by + p), bz = Load(a.bz + p);
  V max_abs{}, dark{};
  for (int i = 0; i < a.v.lights; ++i) {
    V x, y, z;
    Direction<kNear>(a, i, p, &x, &y, &z);
    const V predicted = x * bx + y * by + z * bz;
    const V u = Load(a.u + i * K + p);
    max_abs = Max(max_abs, Abs(u * (Load(a.g + i * K + p) - predicted)));
    dark = Max(dark, Select(predicted <= V{}, u, V{}));
  }
  Store(a.sums + kMaxAbs * K + p, max_abs);
  Store(a.sums + kDark * K + p, dark);
}

M23_SIMD_CLONES void Residuals(const Arrays& a, int count) {
  for (int p = 0; p < count; p += kLanes) a.v.near_light ? ResidualsImpl<true>(a, p) : ResidualsImpl<false>(a, p);
}

// Stage 4: with the unit normal n and rho = |b|, s_i = l_i . n: num_c = sum w s c_c,
// den = sum w s^2, res2 = sum w (g - rho s)^2, wsum = sum w, inliers = #(w > 0).
template <int CH, bool kNear>
M23_INLINE void AlbedoImpl(const Arrays& a, int p) {
  const V nx = Load(a.nx + p), ny = Load(a.ny + p), nz = Load(a.nz + p), rho = Load(a.rho + p);
  V num[CH] = {}, den{}, res2{}, wsum{}, inliers{};
  const V one = Splat(1.f);
  for (int i = 0; i < a.v.lights; ++i) {
    V x, y, z;
    Direction<kNear>(a, i, p, &x, &y, &z);
    const V s = x * nx + y * ny + z * nz;
    const V w = Load(a.w + i * K + p);
    const V ws = w * s;
    for (int k = 0; k < CH; ++k) num[k] += ws * Load(a.c + (i * CH + k) * K + p);
    den += ws * s;
    const V r = Load(a.g + i * K + p) - rho * s;
    res2 += w * r * r;
    wsum += w;
    inliers += Select(w > V{}, one, V{});
  }
  float* sums = a.sums;
  for (int k = 0; k < CH; ++k) Store(sums + (kNum0 + k) * K + p, num[k]);
  Store(sums + kDen * K + p, den);
  Store(sums + kRes2 * K + p, res2);
  Store(sums + kWsum * K + p, wsum);
  Store(sums + kInliers * K + p, inliers);
}

M23_SIMD_CLONES void Albedo(const Arrays& a, int count) {
  for (int p = 0; p < count; p += kLanes) {
    if (a.v.channels == 3) {
      a.v.near_light ? AlbedoImpl<3, true>(a, p) : AlbedoImpl<3, false>(a, p);
    } else {
      a.v.near_light ? AlbedoImpl<1, true>(a, p) : AlbedoImpl<1, false>(a, p);
    }
  }
}

// Stage 2: b = A^-1 rhs per pixel from the adjugate of the symmetric 3x3 A, in float (A is a sum
// of unit outer products, so its entries are at most the light count and the cofactors lose
// nothing that matters: with a double solve swapped in, the synthetic table is identical). A pixel
// with fewer than `min_count` samples or (nearly) coplanar lights (det < 1e-6 trace^3) gets
// solved = 0 and b = 0.
M23_SIMD_CLONES void SolveNormalEquations(const Arrays& a, float min_count) {
  float* s = a.sums;
  for (int p = 0; p < K; p += kLanes) {
    const V axx = Load(s + kAxx * K + p), axy = Load(s + kAxy * K + p), axz = Load(s + kAxz * K + p);
    const V ayy = Load(s + kAyy * K + p), ayz = Load(s + kAyz * K + p), azz = Load(s + kAzz * K + p);
    const V rx = Load(s + kRx * K + p), ry = Load(s + kRy * K + p), rz = Load(s + kRz * K + p);
    const V c00 = ayy * azz - ayz * ayz, c01 = axz * ayz - axy * azz, c02 = axy * ayz - axz * ayy;
    const V c11 = axx * azz - axz * axz, c12 = axy * axz - axx * ayz, c22 = axx * ayy - axy * axy;
    const V det = axx * c00 + axy * c01 + axz * c02, trace = axx + ayy + azz;
    const V inv = Splat(1.f) / Select(det > V{}, det, Splat(1.f));
    const V bx = (c00 * rx + c01 * ry + c02 * rz) * inv;
    const V by = (c01 * rx + c11 * ry + c12 * rz) * inv;
    const V bz = (c02 * rx + c12 * ry + c22 * rz) * inv;
    const V finite = Splat(3.4e38f);
    const VI solved = (Load(s + kCount * K + p) >= Splat(min_count - 0.5f)) & (trace > V{}) &
                      (det >= Splat(1e-6f) * trace * trace * trace) & (Abs(bx) < finite) & (Abs(by) < finite) &
                      (Abs(bz) < finite);
    Store(a.bx + p, Select(solved, bx, V{}));
    Store(a.by + p, Select(solved, by, V{}));
    Store(a.bz + p, Select(solved, bz, V{}));
    Store(s + kSolved * K + p, Select(solved, Splat(1.f), V{}));
  }
}

// Stage 4's start: rho = |b| and n = b / rho where valid (kValid row 1), else 0.
M23_SIMD_CLONES void Normalize(const Arrays& a) {
  for (int p = 0; p < K; p += kLanes) {
    const V bx = Load(a.bx + p), by = Load(a.by + p), bz = Load(a.bz + p);
    const V squared = bx * bx + by * by + bz * bz;
    V r;
    for (int k = 0; k < kLanes; ++k) r[k] = std::sqrt(squared[k]);  // one vsqrtps (-fno-math-errno)
    const VI valid = (Load(a.sums + kValid * K + p) > V{}) & (r > V{});
    const V inv = Splat(1.f) / Select(valid, r, Splat(1.f));
    Store(a.rho + p, Select(valid, r, V{}));
    Store(a.nx + p, Select(valid, bx * inv, V{}));
    Store(a.ny + p, Select(valid, by * inv, V{}));
    Store(a.nz + p, Select(valid, bz * inv, V{}));
    Store(a.sums + kValid * K + p, Select(valid, Splat(1.f), V{}));
  }
}

// One pixel's samples for the robust solve: directions, values, weights, the usable ones.
struct Samples {
  std::vector<Eigen::Vector3d>& l;
  std::vector<double>& g;
  std::vector<double>& w;
  std::vector<double>& residual;
  std::vector<int>& order;
};

// Weighted least squares of b in g_i = l_i . b; false when the lights are (nearly) coplanar.
bool SolveWeighted(const Samples& s, Eigen::Vector3d* b) {
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  for (int i : s.order) {
    if (s.w[i] <= 0) continue;
    a.noalias() += s.w[i] * s.l[i] * s.l[i].transpose();
    rhs.noalias() += s.w[i] * s.g[i] * s.l[i];
  }
  const double trace = a.trace();
  if (!(trace > 0) || a.determinant() < 1e-6 * trace * trace * trace) return false;
  *b = a.ldlt().solve(rhs);
  return b->allFinite();
}

double Median(std::vector<double>* values) {
  if (values->empty()) return 0;
  auto mid = values->begin() + values->size() / 2;
  std::nth_element(values->begin(), mid, values->end());
  return *mid;
}

// Tukey IRLS from the weights in s.w (Beaton and Tukey 1974); samples the linear model predicts
// dark (l . b <= 0) cannot be fitted and get 0. Returns false when the fit degenerates.
bool Irls(const PsOptions& o, const Samples& s, std::vector<double>& scratch, Eigen::Vector3d* b) {
  if (!SolveWeighted(s, b)) return false;
  for (int iter = 0; iter < o.irls_iterations; ++iter) {
    scratch.clear();
    for (int i : s.order) {
      s.residual[i] = s.g[i] - s.l[i].dot(*b);
      scratch.push_back(std::abs(s.residual[i]));
    }
    const double scale = std::max(1.4826 * Median(&scratch), o.min_scale_fraction * b->norm());
    const double cut = o.tukey_c * scale;
    int inliers = 0;
    for (int i : s.order) {
      const double u = s.residual[i] / cut;
      const double weight = (std::abs(u) < 1 && s.l[i].dot(*b) > 0) ? (1 - u * u) * (1 - u * u) : 0.0;
      s.w[i] = weight;
      inliers += weight > 0;
    }
    if (inliers < std::max(3, o.min_inliers)) return false;
    Eigen::Vector3d next;
    if (!SolveWeighted(s, &next)) return false;
    const double change = (next - *b).norm();
    *b = next;
    if (change < 1e-6 * b->norm()) break;
  }
  return true;
}

// Samples within the cut of the fit b (|g - l . b| < cut and l . b > 0): the consensus, and the
// sum of their squared residuals.
int Consensus(const Samples& s, const Eigen::Vector3d& b, double cut, double* squares) {
  int count = 0;
  *squares = 0;
  for (int i : s.order) {
    const double predicted = s.l[i].dot(b), r = s.g[i] - predicted;
    if (predicted > 0 && std::abs(r) < cut) {
      ++count;
      *squares += r * r;
    }
  }
  return count;
}

// The best-supported fit through three of the samples (a deterministic sample of triples, as in
// RANSAC, Fischler and Bolles 1981), supported at the cut tukey_c * min_scale_fraction * |b|: the
// start that neither the darkest nor the brightest ranks decide.
bool ConsensusStart(const PsOptions& o, const Samples& s, int triples, Eigen::Vector3d* best, int* best_count) {
  const int n = static_cast<int>(s.order.size());
  uint64_t state = 0x9E3779B97F4A7C15ull ^ static_cast<uint64_t>(n);
  auto next = [&](int range) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<int>((state >> 33) % static_cast<uint64_t>(range));
  };
  *best_count = 0;
  double best_squares = 0;
  for (int t = 0; t < triples; ++t) {
    const int a = next(n), b = next(n - 1), c = next(n - 2);
    const int i = s.order[a];
    const int j = s.order[b >= a ? b + 1 : b];
    const int lo = std::min(a, b >= a ? b + 1 : b), hi = std::max(a, b >= a ? b + 1 : b);
    const int k = s.order[c >= lo ? (c + 1 >= hi ? c + 2 : c + 1) : c];
    Eigen::Matrix3d l;
    l << s.l[i].transpose(), s.l[j].transpose(), s.l[k].transpose();
    const double det = l.determinant();
    if (!(std::abs(det) > 1e-3)) continue;  // nearly coplanar lights: an unstable fit
    const Eigen::Vector3d candidate = l.inverse() * Eigen::Vector3d(s.g[i], s.g[j], s.g[k]);
    if (!candidate.allFinite() || !(candidate.norm() > 0)) continue;
    double squares = 0;
    const int count = Consensus(s, candidate, o.tukey_c * o.min_scale_fraction * candidate.norm(), &squares);
    if (count > *best_count || (count == *best_count && count > 0 && squares < best_squares)) {
      *best = candidate;
      *best_count = count;
      best_squares = squares;
    }
  }
  return *best_count >= std::max(3, o.min_inliers);
}

// The robust solve of one pixel whose usable samples are listed in s.order. Two starts: the
// darkest and brightest ranks left out (shadows, highlights; two selections, no sort), and the
// best-supported fit through three samples (ties among triples: the smaller sum of squares); Tukey
// IRLS from each, and the consensus start's fit replaces the ranked one only when its consensus at
// the minimum scale's cut is strictly larger (so it runs only when it may win). Returns false
// when unsolved; s.w holds the final weights of the usable samples.
bool SolveRobust(const PsOptions& o, const Samples& s, std::vector<double>& scratch, std::vector<double>& kept,
                 Eigen::Vector3d* b) {
  const int n = static_cast<int>(s.order.size());
  if (n < o.min_inliers) return false;
  int dark = static_cast<int>(std::floor(n * o.drop_dark_fraction));
  int bright = static_cast<int>(std::floor(n * o.drop_bright_fraction));
  while (n - dark - bright < std::max(3, o.min_inliers) && (dark > 0 || bright > 0)) {
    if (dark >= bright && dark > 0) {
      --dark;
    } else {
      --bright;
    }
  }
  const auto by_value = [&](int a, int c) { return s.g[a] < s.g[c]; };
  if (dark > 0) std::nth_element(s.order.begin(), s.order.begin() + dark, s.order.end(), by_value);
  if (bright > 0) std::nth_element(s.order.begin() + dark, s.order.end() - bright, s.order.end(), by_value);
  for (int k = 0; k < n; ++k) s.w[s.order[k]] = (k >= dark && k < n - bright) ? 1.0 : 0.0;
  bool solved = Irls(o, s, scratch, b);
  if (!solved) {
    for (int i : s.order) s.w[i] = 1.0;  // the kept ranks were degenerate: start from all
    solved = Irls(o, s, scratch, b);
  }
  // The second start, kept when its consensus is larger.
  Eigen::Vector3d start = Eigen::Vector3d::Zero();
  int start_count = 0;
  if (o.consensus_triples > 0 && n > 3 && ConsensusStart(o, s, o.consensus_triples, &start, &start_count)) {
    double ranked_squares = 0, start_squares = 0;
    const int ranked_count =
        solved ? Consensus(s, *b, o.tukey_c * o.min_scale_fraction * b->norm(), &ranked_squares) : 0;
    if (start_count > ranked_count) {
      kept.assign(s.w.begin(), s.w.end());
      const Eigen::Vector3d kept_b = *b;
      const double cut = o.tukey_c * o.min_scale_fraction * start.norm();
      for (int i : s.order) {
        const double predicted = s.l[i].dot(start);
        s.w[i] = (predicted > 0 && std::abs(s.g[i] - predicted) < cut) ? 1.0 : 0.0;
      }
      Eigen::Vector3d refined;
      if (Irls(o, s, scratch, &refined) &&
          Consensus(s, refined, o.tukey_c * o.min_scale_fraction * refined.norm(), &start_squares) > ranked_count) {
        *b = refined;
        solved = true;
      } else {
        std::copy(kept.begin(), kept.end(), s.w.begin());
        *b = kept_b;
      }
    }
  }
  if (!solved) return false;
  int inliers = 0;
  for (int i : s.order) inliers += s.w[i] > 0;
  return inliers >= o.min_inliers;
}

}  // namespace

ViewConstants ViewConstants::Make(const PsOptions& options, const LightSet& lights, const ImageStack& stack) {
  ViewConstants v;
  v.lights = stack.lights();
  v.channels = stack.channels();
  v.robust = options.method == "robust";
  v.near_light = options.near_light;
  v.options = options;
  for (int i = 0; i < v.lights; ++i) {
    const Light& light = lights.lights[i];
    v.lx.push_back(static_cast<float>(light.direction.x()));
    v.ly.push_back(static_cast<float>(light.direction.y()));
    v.lz.push_back(static_cast<float>(light.direction.z()));
    if (options.near_light) v.position.push_back(*light.position);
    const Eigen::Vector3d& rgb = light.intensity_rgb;
    const Eigen::Vector3d inv = v.channels == 3 ? Eigen::Vector3d(1 / rgb[2], 1 / rgb[1], 1 / rgb[0])
                                                : Eigen::Vector3d::Constant(3 / rgb.sum());
    for (int c = 0; c < 3; ++c) v.inv_intensity.push_back(static_cast<float>(inv[c]));
    v.saturation.push_back(static_cast<float>(options.saturation_fraction * stack.saturation_level(i)));
    v.floor.push_back(static_cast<float>(options.noise_floor_fraction * stack.saturation_level(i) * v.channels));
  }
  return v;
}

BlockSolver::BlockSolver(const ViewConstants& view) : v_(view) {
  const size_t per_light = static_cast<size_t>(view.lights) * K;
  g_.resize(per_light);
  u_.resize(per_light);
  w_.resize(per_light);
  c_.resize(per_light * view.channels);
  if (view.near_light) {
    for (std::vector<float>* v : {&lx_, &ly_, &lz_, &fall_}) v->resize(per_light);
  }
  for (std::vector<float>* v : {&bx_, &by_, &bz_, &nx_, &ny_, &nz_, &rho_}) v->resize(K);
  sums_.resize(static_cast<size_t>(kSums) * K);
  pl_.resize(view.lights);
  pg_.resize(view.lights);
  pw_.resize(view.lights);
  presidual_.resize(view.lights);
  porder_.reserve(view.lights);
  pscratch_.reserve(view.lights);
  pkept_.reserve(view.lights);
}

void BlockSolver::Solve(const BlockInput& in, const BlockOutput& out, BlockTotals* totals) {
  const int m = v_.lights, ch = v_.channels, count = in.count;
  const PsOptions& o = v_.options;
  Arrays a{v_,         in,         g_.data(),  c_.data(),    u_.data(),   w_.data(),
           lx_.data(), ly_.data(), lz_.data(), fall_.data(), bx_.data(),  by_.data(),
           bz_.data(), nx_.data(), ny_.data(), nz_.data(),   rho_.data(), sums_.data()};
  // Near lights: per-pixel directions and the inverse-square fall-off (times |P - X|^2).
  if (v_.near_light) {
    for (int i = 0; i < m; ++i) {
      const Eigen::Vector3f position = v_.position[i].cast<float>();
      for (int p = 0; p < K; ++p) {
        const Eigen::Vector3f to_light = position - in.points[std::min(p, count - 1)];
        const float d2 = to_light.squaredNorm();
        const float inv = 1.f / std::sqrt(d2);
        lx_[i * K + p] = to_light.x() * inv;
        ly_[i * K + p] = to_light.y() * inv;
        lz_[i * K + p] = to_light.z() * inv;
        fall_[i * K + p] = d2;
      }
    }
  }
  // 1 and 2: radiometry, the normal equations and their solve.
  RadiometryAndNormalEquations(a, count);
  SolveNormalEquations(a, static_cast<float>(o.min_inliers));
  enum State : uint8_t { kMasked, kRejected, kLeastSquares, kNeedsRobust };
  uint8_t state[K];
  for (int p = 0; p < K; ++p) {
    if (p >= count || (in.mask && in.mask[p] == 0)) {
      state[p] = kMasked;
    } else if (sums_[kSolved * K + p] > 0) {
      state[p] = kLeastSquares;
    } else {
      state[p] = v_.robust ? kNeedsRobust : kRejected;  // robust may still solve it from another start
    }
  }
  // The final weights are the usable flags except where the per-pixel robust solve ran: stage 4
  // reads u itself until the first such pixel, which copies u into w and writes its own column.
  a.w = u_.data();
  // 3: robust only: the pixels the least-squares fit does not explain get the per-pixel solve.
  if (v_.robust) {
    Residuals(a, count);
    const float cut = static_cast<float>(o.tukey_c * o.min_scale_fraction);
    for (int p = 0; p < count; ++p) {
      if (state[p] != kLeastSquares) continue;
      const float rho = std::sqrt(bx_[p] * bx_[p] + by_[p] * by_[p] + bz_[p] * bz_[p]);
      if (!(sums_[kMaxAbs * K + p] < cut * rho) || sums_[kDark * K + p] > 0) state[p] = kNeedsRobust;
    }
    Samples s{pl_, pg_, pw_, presidual_, porder_};
    for (int p = 0; p < count; ++p) {
      if (state[p] != kNeedsRobust) continue;
      if (a.w != w_.data()) {
        std::memcpy(w_.data(), u_.data(), sizeof(float) * m * K);
        a.w = w_.data();
      }
      ++totals->robust_pixels;
      porder_.clear();
      for (int i = 0; i < m; ++i) {
        pl_[i] = v_.near_light ? Eigen::Vector3d(lx_[i * K + p], ly_[i * K + p], lz_[i * K + p])
                               : Eigen::Vector3d(v_.lx[i], v_.ly[i], v_.lz[i]);
        pg_[i] = g_[i * K + p];
        pw_[i] = 0;
        if (u_[i * K + p] > 0) {
          pw_[i] = 1;
          porder_.push_back(i);
        }
      }
      Eigen::Vector3d b;
      if (!SolveRobust(o, s, pscratch_, pkept_, &b)) {
        state[p] = kRejected;
        continue;
      }
      for (int i = 0; i < m; ++i) w_[i * K + p] = static_cast<float>(pw_[i]);
      bx_[p] = static_cast<float>(b.x());
      by_[p] = static_cast<float>(b.y());
      bz_[p] = static_cast<float>(b.z());
    }
  }
  // 4: albedo per channel along the unit normal, with the final weights.
  for (int p = 0; p < K; ++p) {
    sums_[kValid * K + p] = (state[p] == kLeastSquares || state[p] == kNeedsRobust) ? 1.f : 0.f;
  }
  Normalize(a);
  Albedo(a, count);
  int64_t pixels = 0, rejected = 0;
  double inliers_sum = 0, residual_sum = 0;
  for (int p = 0; p < count; ++p) {
    if (state[p] == kMasked) continue;
    const float den = sums_[kDen * K + p];
    if (!(sums_[kValid * K + p] > 0) || !(den > 0)) {
      ++rejected;
      continue;
    }
    out.normals[3 * p] = nx_[p];
    out.normals[3 * p + 1] = ny_[p];
    out.normals[3 * p + 2] = nz_[p];
    out.mask[p] = 255;
    for (int k = 0; k < ch; ++k) out.albedo[ch * p + k] = sums_[(kNum0 + k) * K + p] / den;
    const float inliers = sums_[kInliers * K + p];
    out.confidence[p] = inliers / m;
    ++pixels;
    inliers_sum += inliers;
    residual_sum += std::sqrt(sums_[kRes2 * K + p] / sums_[kWsum * K + p]) / rho_[p];
  }
  totals->pixels += pixels;
  totals->rejected += rejected;
  totals->inliers += inliers_sum;
  totals->residual += residual_sum;
}

}  // namespace m23::ps_internal
