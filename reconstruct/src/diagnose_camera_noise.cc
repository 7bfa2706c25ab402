// Every camera's detection-noise model from its own pixel tracks (see diagnose_context.h).
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include "diagnose_context.h"

namespace kt::reconstruct::internal {
namespace {

// Image speed cells (px per frame): [0, 0.5), [0.5, 2), [2, 8), [8, ∞); code 4: unknown.
constexpr double kSpeedEdges[] = {0.0, 0.5, 2.0, 8.0, std::numeric_limits<double>::infinity()};
constexpr int kSpeedCodes = 5;
constexpr int kUnknownSpeed = 4;
// Size cells: half octaves of the tag side, code floor(2 log2(side px)) in [0, kMaxSizeCode];
// −1: unknown.
constexpr int kMaxSizeCode = 40;
// The cell key of an observation left out (a tag's centre: the corners' mean, less noisy).
constexpr int kLeftOut = -2;
// The key of a camera's pooled rest.
constexpr int kRest = -1;

// The high-pass of a track at its middle frame: what a quadratic fit over 5 equally spaced
// frames (as good as a cubic: symmetric) leaves, (3, −12, 18, −12, 3)/35 · p. For white noise of
// σ² per coordinate it has variance 18/35 σ² per coordinate; polynomial motion up to degree 3
// leaves nothing, a 4th derivative p⁗ leaves 3/35 p⁗ (times spacing⁴).
constexpr double kHighPass[5] = {3.0 / 35.0, -12.0 / 35.0, 18.0 / 35.0, -12.0 / 35.0, 3.0 / 35.0};
constexpr double kHighPassGain = 18.0 / 35.0;
// Frames per cluster of the ratio's standard error: high-passes of neighbouring frames share
// their frames (a little of that crosses a block's edge at two frames' spacing; the ratio floor,
// not the significance, is what keeps clean cameras unnamed).
constexpr int kBlockFrames = 8;
// A high-pass beyond this many times its cell's median square is a gross error, not noise.
constexpr double kGrossFactor = 20.0;

// Each observation's cell key: (size code + 1) · kSpeedCodes + speed code, from the mean side
// (px) of its tag in its camera and frame (its four corner landmarks) and its image speed;
// kLeftOut for a tag's centre.
std::vector<int> CellKeys(const DiagnoseContext& ctx) {
  const std::vector<Obs>& obs = ctx.obs;
  std::vector<int> tag_of(ctx.nl, -1), corner_of(ctx.nl, -1);
  std::map<std::string, int> tags;
  for (int l = 0; l < ctx.nl; ++l) {
    const TagName t = ParseTagName(ctx.lm.marker_names()[l]);
    if (!t.ok) continue;
    tag_of[l] = tags.emplace(t.tag, static_cast<int>(tags.size())).first->second;
    corner_of[l] = t.corner;
  }
  std::vector<int> order;
  for (int i = 0; i < static_cast<int>(obs.size()); ++i) {
    if (tag_of[obs[i].landmark] >= 0) order.push_back(i);
  }
  auto group = [&](int i) {
    return std::tuple(obs[i].frame, obs[i].camera, tag_of[obs[i].landmark]);
  };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return group(a) < group(b); });
  std::vector<double> side(obs.size(), kNaN);
  for (std::size_t g = 0; g < order.size();) {
    std::size_t e = g;
    while (e < order.size() && group(order[e]) == group(order[g])) ++e;
    std::array<const Eigen::Vector2d*, 4> corner{};
    for (std::size_t k = g; k < e; ++k) {
      const int c = corner_of[obs[order[k]].landmark];
      if (c >= 0 && c < 4) corner[c] = &obs[order[k]].pixel;
    }
    if (std::all_of(corner.begin(), corner.end(), [](const auto* p) { return p != nullptr; })) {
      double s = 0.0;
      for (int k = 0; k < 4; ++k) s += (*corner[k] - *corner[(k + 1) % 4]).norm();
      for (std::size_t k = g; k < e; ++k) side[order[k]] = s / 4.0;
    }
    g = e;
  }
  std::vector<int> keys(obs.size(), kLeftOut);
  for (std::size_t i = 0; i < obs.size(); ++i) {
    const int l = obs[i].landmark;
    if (tag_of[l] >= 0 && corner_of[l] < 0) continue;
    const int size =
        side[i] >= 1.0
            ? std::min(kMaxSizeCode, static_cast<int>(std::floor(2.0 * std::log2(side[i]))))
            : -1;
    const double v = obs[i].velocity.norm() / ctx.fps;
    int speed = kUnknownSpeed;
    if (std::isfinite(v)) {
      speed = 0;
      while (speed + 1 < kUnknownSpeed && v >= kSpeedEdges[speed + 1]) ++speed;
    }
    keys[i] = (size + 1) * kSpeedCodes + speed;
  }
  return keys;
}

struct Sample {
  int camera, landmark, key, frame;
  double q;  // |h|² / (2 · gain): an unbiased σ² for white noise
};

// The high-pass at every frame of a track whose frames f ± spacing and f ± 2 spacing are in the
// track too (of observations not left out).
std::vector<Sample> HighPassSamples(const DiagnoseContext& ctx, const std::vector<int>& keys,
                                    int spacing) {
  std::vector<Sample> out;
  const std::vector<int>& track = ctx.track;
  std::vector<int> frames;  // of the current track, ascending
  for (std::size_t a = 0; a < track.size();) {
    std::size_t b = a;
    while (b < track.size() && SameTrack(ctx.obs, track[a], track[b])) ++b;
    frames.clear();
    for (std::size_t k = a; k < b; ++k) frames.push_back(ctx.obs[track[k]].frame);
    for (std::size_t k = a; k < b; ++k) {
      const Obs& mid = ctx.obs[track[k]];
      if (keys[track[k]] == kLeftOut) continue;
      Eigen::Vector2d h = Eigen::Vector2d::Zero();
      bool ok = true;
      for (int j = -2; j <= 2 && ok; ++j) {
        const int f = mid.frame + j * spacing;
        const auto it = std::lower_bound(frames.begin(), frames.end(), f);
        ok = it != frames.end() && *it == f;
        if (ok) h += kHighPass[j + 2] * ctx.obs[track[a + (it - frames.begin())]].pixel;
      }
      if (ok) {
        out.push_back({mid.camera, mid.landmark, keys[track[k]], mid.frame,
                       h.squaredNorm() / (2.0 * kHighPassGain)});
      }
    }
    a = b;
  }
  return out;
}

// Each sample's cell: (camera, key) with ≥ min_cell samples, else the camera's rest (kRest).
// Then the gross errors go: a sample beyond kGrossFactor × its cell's median (when that is
// positive), with every sample of its track within ± 2 spacing frames (their windows hold the
// same error at a smaller weight).
void AssignCellsAndTrim(int min_cell, int spacing, std::vector<Sample>* samples) {
  std::map<std::pair<int, int>, long> count;
  for (const Sample& s : *samples) ++count[{s.camera, s.key}];
  for (Sample& s : *samples) {
    if (count[{s.camera, s.key}] < min_cell) s.key = kRest;
  }
  std::map<std::pair<int, int>, std::vector<double>> qs;
  for (const Sample& s : *samples) qs[{s.camera, s.key}].push_back(s.q);
  std::map<std::pair<int, int>, double> bound;
  for (auto& [cell, v] : qs) {
    const double m = Median(v);
    bound[cell] = m > 0.0 ? kGrossFactor * m : std::numeric_limits<double>::infinity();
  }
  // Samples are in track order, frames ascending: a gross one's neighbours are next to it.
  const long n = static_cast<long>(samples->size());
  std::vector<char> drop(n, 0);
  const auto& v = *samples;
  for (long i = 0; i < n; ++i) {
    if (!(v[i].q > bound[{v[i].camera, v[i].key}])) continue;
    for (long j = i; j >= 0 && v[j].camera == v[i].camera && v[j].landmark == v[i].landmark &&
                     v[i].frame - v[j].frame <= 2 * spacing;
         --j)
      drop[j] = 1;
    for (long j = i; j < n && v[j].camera == v[i].camera && v[j].landmark == v[i].landmark &&
                     v[j].frame - v[i].frame <= 2 * spacing;
         ++j)
      drop[j] = 1;
  }
  long k = 0;
  for (long i = 0; i < n; ++i) {
    if (!drop[i]) (*samples)[k++] = v[i];
  }
  samples->resize(k);
}

// Camera c's high-frequency variance over camera o's in the cells both fill (matched), or over
// o's pooled when those cells hold under a fifth of c's samples: the variance ratio, its
// standard error over blocks of frames (the sandwich of N/D), matched, clusters.
struct PairRatio {
  double r2 = kNaN, se_r2 = kNaN;
  bool matched = false;
  int clusters = 0;
};

PairRatio NoiseRatio(const std::vector<Sample>& samples, int c, int o, int nf, int block) {
  PairRatio out;
  std::map<int, long> own, other;
  long own_total = 0, other_total = 0;
  for (const Sample& s : samples) {
    if (s.camera != c && s.camera != o) continue;
    (s.camera == c ? own_total : other_total) += 1;
    if (s.key >= 0) ++(s.camera == c ? own : other)[s.key];
  }
  if (own_total == 0 || other_total == 0) return out;
  long matched = 0;
  for (const auto& [key, n] : own) matched += other.count(key) ? n : 0;
  out.matched = matched * 5 >= own_total;
  // N = Σ q of c's samples, D = the same count's worth of o's (per cell when matched).
  const int nb = nf / block + 1;
  std::vector<double> num(nb, 0.0), den(nb, 0.0);
  std::vector<char> seen(nb, 0);
  for (const Sample& s : samples) {
    if (s.camera != c && s.camera != o) continue;
    const int b = s.frame / block;
    const bool shared = s.key >= 0 && own.count(s.key) && other.count(s.key);
    if (out.matched && !shared) continue;
    if (s.camera == c) {
      num[b] += s.q;
    } else {
      den[b] += s.q * (out.matched ? static_cast<double>(own[s.key]) / other[s.key]
                                   : static_cast<double>(own_total) / other_total);
    }
    seen[b] = 1;
  }
  double n = 0.0, d = 0.0;
  for (int b = 0; b < nb; ++b) {
    n += num[b];
    d += den[b];
  }
  if (!(n > 0.0) || !(d > 0.0)) return out;
  out.r2 = n / d;
  double ss = 0.0;
  for (int b = 0; b < nb; ++b) {
    if (!seen[b]) continue;
    ++out.clusters;
    ss += std::pow((num[b] - out.r2 * den[b]) / d, 2);
  }
  if (out.clusters >= 2) out.se_r2 = std::sqrt(ss * out.clusters / (out.clusters - 1.0));
  return out;
}

// Camera c against the other cameras: the pair ratio of the lower-median other camera (of two,
// the less alarming), so that with ≥ 3 others a second noisy camera does not hide the first.
PairRatio MedianRatio(const std::vector<Sample>& samples, int c, int nc, int nf, int block) {
  std::vector<PairRatio> pairs;
  for (int o = 0; o < nc; ++o) {
    if (o == c) continue;
    const PairRatio p = NoiseRatio(samples, c, o, nf, block);
    if (std::isfinite(p.r2)) pairs.push_back(p);
  }
  if (pairs.empty()) return {};
  std::stable_sort(pairs.begin(), pairs.end(),
                   [](const PairRatio& a, const PairRatio& b) { return a.r2 < b.r2; });
  return pairs[(pairs.size() - 1) / 2];
}

NoiseCell CellOf(int key, long count, double variance) {
  NoiseCell cell;
  cell.observations = count;
  cell.sigma_px = std::sqrt(std::max(0.0, variance));
  if (key == kRest) {
    cell.pooled = true;
    return cell;
  }
  const int size = key / kSpeedCodes - 1, speed = key % kSpeedCodes;
  if (size >= 0) {
    cell.tag_px_min = std::exp2(size / 2.0);
    cell.tag_px_max =
        size < kMaxSizeCode ? std::exp2((size + 1) / 2.0) : std::numeric_limits<double>::infinity();
  }
  if (speed != kUnknownSpeed) {
    cell.speed_min = kSpeedEdges[speed];
    cell.speed_max = kSpeedEdges[speed + 1];
  }
  return cell;
}

}  // namespace

std::vector<CameraNoise> EstimateCameraNoise(const DiagnoseContext& ctx) {
  std::vector<CameraNoise> out(ctx.nc);
  const std::vector<double> lag1 = CameraResidualLag1(ctx);
  const std::vector<int> keys = CellKeys(ctx);
  // At one and at two frames' spacing.
  std::vector<Sample> samples = HighPassSamples(ctx, keys, 1);
  AssignCellsAndTrim(ctx.opt.min_noise_cell_observations, 1, &samples);
  std::vector<Sample> spaced = HighPassSamples(ctx, keys, 2);
  AssignCellsAndTrim(ctx.opt.min_noise_cell_observations, 2, &spaced);
  std::map<std::pair<int, int>, std::pair<double, long>> cells;  // Σ q, count
  for (const Sample& s : samples) {
    auto& [sum, n] = cells[{s.camera, s.key}];
    sum += s.q;
    ++n;
  }
  for (int c = 0; c < ctx.nc; ++c) {
    CameraNoise& cn = out[c];
    cn.lag1 = lag1[c];
    double sum = 0.0;
    long n = 0;
    for (const auto& [cell, v] : cells) {
      if (cell.first != c) continue;
      cn.cells.push_back(CellOf(cell.second, v.second, v.first / v.second));
      sum += v.first;
      n += v.second;
    }
    // The camera's rest last.
    std::stable_partition(cn.cells.begin(), cn.cells.end(),
                          [](const NoiseCell& x) { return !x.pooled; });
    if (n > 0) cn.sigma_px = std::sqrt(sum / n);
    // Interpolated detections (a camera re-timed or resampled onto the reference frames) scatter
    // far less from one frame to the next than from one frame to the next but one; white noise
    // alike at both spacings. Both are needed, and the smaller ratio decides.
    const PairRatio p1 = MedianRatio(samples, c, ctx.nc, ctx.nf, kBlockFrames);
    const PairRatio p2 = MedianRatio(spaced, c, ctx.nc, ctx.nf, kBlockFrames);
    if (!std::isfinite(p1.r2) || !std::isfinite(p2.r2)) continue;
    const PairRatio& p = p1.r2 <= p2.r2 ? p1 : p2;
    cn.ratio = std::sqrt(p.r2);
    cn.ratio_se = p.se_r2 / (2.0 * cn.ratio);
    cn.matched = p.matched;
    cn.clusters = p.clusters;
  }
  return out;
}

}  // namespace kt::reconstruct::internal
