// Every camera's detection-noise model from its own pixel tracks (see diagnose_context.h).
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>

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

// The mean side (px) of each observation's tag in its camera and frame, from the tag's four
// corner landmarks; NaN where a corner is missing or the landmark is no tag's.
std::vector<double> TagSides(const DiagnoseContext& ctx) {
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
  auto key = [&](int i) {
    return std::tuple(obs[i].frame, obs[i].camera, tag_of[obs[i].landmark]);
  };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return key(a) < key(b); });
  std::vector<double> side(obs.size(), kNaN);
  for (std::size_t g = 0; g < order.size();) {
    std::size_t e = g;
    while (e < order.size() && key(order[e]) == key(order[g])) ++e;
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
  return side;
}

int SizeCode(double side_px) {
  if (!(side_px >= 1.0)) return -1;
  return std::min(kMaxSizeCode, static_cast<int>(std::floor(2.0 * std::log2(side_px))));
}

int SpeedCode(const Eigen::Vector2d& velocity_px_s, double fps) {
  const double v = velocity_px_s.norm() / fps;
  if (!std::isfinite(v)) return kUnknownSpeed;
  int k = 0;
  while (k + 1 < kSpeedCodes - 1 && v >= kSpeedEdges[k + 1]) ++k;
  return k;
}

// Lag-1 autocorrelation of camera c's residuals in `in` along its tracks (≥ 3 observations,
// each about its mean, pairs of consecutive frames); NaN without pairs.
std::vector<double> TrackLag1(const DiagnoseContext& ctx, const std::vector<char>& in) {
  std::vector<double> num(ctx.nc, 0.0), den(ctx.nc, 0.0);
  const std::vector<int>& track = ctx.track;
  for (std::size_t a = 0; a < track.size();) {
    std::size_t b = a;
    while (b < track.size() && SameTrack(ctx.obs, track[a], track[b])) ++b;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    int n = 0;
    for (std::size_t k = a; k < b; ++k) {
      if (in[track[k]]) {
        mean += ctx.obs[track[k]].residual;
        ++n;
      }
    }
    if (n >= 3) {
      mean /= n;
      const int c = ctx.obs[track[a]].camera;
      for (std::size_t k = a; k < b; ++k) {
        if (!in[track[k]]) continue;
        const Obs& o = ctx.obs[track[k]];
        den[c] += (o.residual - mean).squaredNorm();
        if (k + 1 < b && in[track[k + 1]] && ctx.obs[track[k + 1]].frame == o.frame + 1)
          num[c] += (o.residual - mean).dot(ctx.obs[track[k + 1]].residual - mean);
      }
    }
    a = b;
  }
  std::vector<double> rho(ctx.nc, kNaN);
  for (int c = 0; c < ctx.nc; ++c) {
    if (den[c] > 0.0) rho[c] = num[c] / den[c];
  }
  return rho;
}

// The high-pass of a track at its middle frame: what a quadratic fit over 5 consecutive frames
// (as good as a cubic: symmetric) leaves, (3, −12, 18, −12, 3)/35 · p. For white noise of σ² per
// coordinate it has variance 18/35 σ² per coordinate; polynomial motion up to degree 3 leaves
// nothing, a 4th derivative p⁗ leaves 3/35 p⁗.
constexpr double kHighPass[5] = {3.0 / 35.0, -12.0 / 35.0, 18.0 / 35.0, -12.0 / 35.0, 3.0 / 35.0};
constexpr double kHighPassGain = 18.0 / 35.0;
// Frames per cluster of the ratio's standard error: high-passes of neighbouring frames overlap.
constexpr int kBlockFrames = 6;
// A high-pass beyond this many times its cell's median square is a gross error, not noise.
constexpr double kGrossFactor = 20.0;

struct Sample {
  int camera, key, frame;
  double q;  // |h|² / (2 · gain): an unbiased σ² for white noise
};

// The high-pass over every `spacing`-th frame (5 frames of the track, `spacing` apart, all
// present).
std::vector<Sample> HighPassSamples(const DiagnoseContext& ctx, const std::vector<int>& keys,
                                    int spacing) {
  std::vector<Sample> out;
  const std::vector<int>& track = ctx.track;
  const long n = static_cast<long>(track.size());
  const long reach = 2L * spacing;
  for (long k = reach; k + reach < n; ++k) {
    const Obs& mid = ctx.obs[track[k]];
    bool ok = true;
    for (int j = -2; j <= 2 && ok; ++j) {
      const int o = track[k + j * spacing];
      ok = SameTrack(ctx.obs, track[k], o) && ctx.obs[o].frame == mid.frame + j * spacing;
    }
    if (!ok) continue;
    Eigen::Vector2d h = Eigen::Vector2d::Zero();
    for (int j = 0; j < 5; ++j) h += kHighPass[j] * ctx.obs[track[k + (j - 2) * spacing]].pixel;
    out.push_back({mid.camera, keys[track[k]], mid.frame, h.squaredNorm() / (2.0 * kHighPassGain)});
  }
  return out;
}

// Each sample's cell: (camera, key) with ≥ min_cell samples, else the camera's rest (key −1);
// and the samples of gross errors dropped (beyond kGrossFactor × their cell's median).
void AssignCells(int min_cell, std::vector<Sample>* samples) {
  std::map<std::pair<int, int>, long> count;
  for (const Sample& s : *samples) ++count[{s.camera, s.key}];
  for (Sample& s : *samples) {
    if (count[{s.camera, s.key}] < min_cell) s.key = -1;
  }
  std::map<std::pair<int, int>, std::vector<double>> qs;
  for (const Sample& s : *samples) qs[{s.camera, s.key}].push_back(s.q);
  std::map<std::pair<int, int>, double> bound;
  for (auto& [cell, v] : qs) bound[cell] = kGrossFactor * Median(v);
  std::erase_if(*samples, [&](const Sample& s) { return s.q > bound[{s.camera, s.key}]; });
}

// Camera c's high-frequency variance over camera o's in the cells both fill (matched), or over
// o's pooled when those cells hold under a fifth of c's samples: (variance ratio, its standard
// error over frame blocks, matched, clusters).
struct PairRatio {
  double r2 = kNaN, se_r2 = kNaN;
  bool matched = false;
  int clusters = 0;
};

PairRatio NoiseRatio(const std::vector<Sample>& samples, int c, int o, int nf) {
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
  const int nb = nf / kBlockFrames + 1;
  std::vector<double> num(nb, 0.0), den(nb, 0.0);
  std::vector<char> seen(nb, 0);
  for (const Sample& s : samples) {
    if (s.camera != c && s.camera != o) continue;
    const int b = s.frame / kBlockFrames;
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

// Camera c against the other cameras: the pair ratio of the median other camera (the lower
// median: the less alarming of two), so that a second noisy camera does not hide the first.
PairRatio MedianRatio(const std::vector<Sample>& samples, int c, int nc, int nf) {
  std::vector<PairRatio> pairs;
  for (int o = 0; o < nc; ++o) {
    if (o == c) continue;
    const PairRatio p = NoiseRatio(samples, c, o, nf);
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
  if (key < 0) {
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
  const std::vector<double> side = TagSides(ctx);
  std::vector<int> keys(ctx.obs.size(), 0);
  std::vector<char> in(ctx.obs.size(), 0);
  for (std::size_t i = 0; i < keys.size(); ++i) {
    keys[i] = (SizeCode(side[i]) + 1) * kSpeedCodes + SpeedCode(ctx.obs[i].velocity, ctx.fps);
    in[i] = ctx.obs[i].used && ctx.obs[i].inlier;
  }
  const std::vector<double> lag1 = TrackLag1(ctx, in);
  std::vector<Sample> samples = HighPassSamples(ctx, keys, 1);
  AssignCells(ctx.opt.min_noise_cell_observations, &samples);
  std::vector<Sample> spaced = HighPassSamples(ctx, keys, 2);
  AssignCells(ctx.opt.min_noise_cell_observations, &spaced);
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
    // alike at both spacings. The smaller ratio of the two.
    const PairRatio p1 = MedianRatio(samples, c, ctx.nc, ctx.nf);
    const PairRatio p2 = MedianRatio(spaced, c, ctx.nc, ctx.nf);
    const PairRatio& p = !std::isfinite(p2.r2) || p1.r2 <= p2.r2 ? p1 : p2;
    if (std::isfinite(p.r2) && p.r2 > 0.0 && std::isfinite(p2.r2)) {
      cn.ratio = std::sqrt(p.r2);
      cn.ratio_se = p.se_r2 / (2.0 * cn.ratio);
      cn.matched = p.matched;
      cn.clusters = p.clusters;
    }
  }
  return out;
}

}  // namespace kt::reconstruct::internal
