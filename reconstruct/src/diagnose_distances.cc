// Rigid distances: per landmark pair (known length: bias; unknown: position dependence) and the
// pooled relative scale of the known ones (see diagnose_context.h).
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>

#include "diagnose_context.h"
#include "diagnose_internal.h"

namespace kt::reconstruct::internal {
namespace {

// One frame's relative error (distance − expected) / expected of a known pair, at the midpoint.
struct ScaleSample {
  int frame;
  double e;
  Eigen::Vector3d mid;
};

// Per-pair samples over the frames where both landmarks are valid.
struct PairSeries {
  std::vector<double> dist;
  std::vector<Eigen::Vector3d> mids;
  std::vector<int> frames;
};

PairSeries SeriesOf(const MarkerTrajectories& lm, const RigidPair& ps) {
  PairSeries s;
  for (int f = 0; f < static_cast<int>(lm.num_frames()); ++f) {
    if (!lm.valid(f, ps.a) || !lm.valid(f, ps.b)) continue;
    const Eigen::Vector3d& pa = lm.position(f, ps.a);
    const Eigen::Vector3d& pb = lm.position(f, ps.b);
    s.dist.push_back((pa - pb).norm());
    s.mids.push_back(0.5 * (pa + pb));
    s.frames.push_back(f);
  }
  return s;
}

// The series' distances less their mean (in *mean).
std::vector<double> Deviations(const PairSeries& s, double* mean) {
  *mean = 0.0;
  for (double x : s.dist) *mean += x;
  *mean /= static_cast<double>(s.dist.size());
  std::vector<double> d;
  d.reserve(s.dist.size());
  for (double x : s.dist) d.push_back(x - *mean);
  return d;
}

// Lag-1 products of a series over consecutive frames (frames ascending): the correlation of the
// errors of neighbouring frames that compression, tracking and warm-started corner fits give.
struct Lag1 {
  double xy = 0.0, xx = 0.0, yy = 0.0;
  long pairs = 0;
  void Add(const std::vector<int>& frames, const std::vector<double>& r) {
    for (std::size_t i = 0; i + 1 < r.size(); ++i) {
      if (frames[i + 1] != frames[i] + 1) continue;
      xy += r[i] * r[i + 1];
      xx += r[i] * r[i];
      yy += r[i + 1] * r[i + 1];
      ++pairs;
    }
  }
  // The autocorrelation in [0, kMaxLag1] (negative: 0), NaN with fewer than kMinLag1Pairs.
  double Rho() const {
    if (pairs < kMinLag1Pairs || !(xx > 0.0 && yy > 0.0)) return kNaN;
    return std::clamp(xy / std::sqrt(xx * yy), 0.0, kMaxLag1);
  }
  static constexpr long kMinLag1Pairs = 10;
  static constexpr double kMaxLag1 = 0.9;
};

// The variance of a mean of samples with lag-1 autocorrelation rho (AR(1)) over that of as many
// independent ones: n / n_effective = (1 + ρ) / (1 − ρ).
double Inflation(double rho) { return std::isfinite(rho) ? (1.0 + rho) / (1.0 - rho) : 1.0; }

// The larger of the series' own autocorrelation (when it has enough neighbouring frames) and the
// one the known distances show together.
double PairRho(const Lag1& own, double pooled_rho) {
  const double r = own.Rho();
  if (!std::isfinite(r)) return pooled_rho;
  return std::isfinite(pooled_rho) ? std::max(r, pooled_rho) : r;
}

// Distance regressed on the midpoint (> 10 effective samples): slope, and for an unknown length
// the position-dependence verdict, its χ² over the inflation of the known distances' pooled
// autocorrelation — the measurement's; a pair of unknown length has its own residuals move with
// the skin, which is what the test is to find, not noise to discount.
void SlopeTest(const DiagnoseContext& ctx, const RigidPair& ps, const PairSeries& s, double mean,
               const Eigen::Vector3d& mmid, double pooled_rho, DistanceDiagnosis* dd) {
  const long n = static_cast<long>(s.dist.size());
  Eigen::Matrix3d mtm = Eigen::Matrix3d::Zero();
  Eigen::Vector3d mtd = Eigen::Vector3d::Zero();
  for (long i = 0; i < n; ++i) {
    const Eigen::Vector3d m = s.mids[i] - mmid;
    mtm += m * m.transpose();
    mtd += m * (s.dist[i] - mean);
  }
  if (!(std::abs(mtm.determinant()) > 1e-18 && n > 10)) return;
  dd->slope = mtm.ldlt().solve(mtd);
  double rss = 0.0;
  for (long i = 0; i < n; ++i) {
    const double r = s.dist[i] - mean - dd->slope.dot(s.mids[i] - mmid);
    rss += r * r;
  }
  const double inflation = Inflation(pooled_rho);
  if (!(n / inflation > 10.0)) return;
  const double s2 = rss / (n - 4);
  const double chi2 = dd->slope.dot(mtm * dd->slope) / (s2 * inflation);
  const double effect = std::sqrt(dd->slope.dot(mtm * dd->slope) / n) / mean;
  if (!std::isfinite(ps.expected) && chi2 > ctx.th.q3 && effect > ctx.opt.position_scale_floor) {
    dd->systematic = true;
    dd->kind = ErrorKind::kScale;
    dd->reasons.push_back(
        Fmt("rigid distance varies with the position in the volume "
            "(±%.2f %% over ±1 sd, χ²₃ = %.0f)",
            100.0 * effect, chi2));
  }
}

// Pixels per metre of the pair in the image: the mean over its samples and the cameras that
// see both its landmarks of (fx + fy) / 2 over the midpoint's depth; NaN when no camera does.
double PixelsPerMetre(const DiagnoseContext& ctx, const RigidPair& ps, const PairSeries& s) {
  double sum = 0.0;
  long n = 0;
  const int nc = static_cast<int>(ctx.rig.size());
  for (std::size_t i = 0; i < s.frames.size(); ++i) {
    const std::uint64_t both =
        ctx.lm.camera_mask(s.frames[i], ps.a) & ctx.lm.camera_mask(s.frames[i], ps.b);
    for (int c = 0; c < nc && c < 64; ++c) {
      if (!(both & (std::uint64_t{1} << c))) continue;
      const Camera& cam = ctx.rig.camera(c);
      const double z = cam.WorldToCamera(s.mids[i]).z();
      if (!(z > 0.0)) continue;
      sum += 0.5 * (cam.fx() + cam.fy()) / z;
      ++n;
    }
  }
  return n > 0 ? sum / n : kNaN;
}

// One pair's statistics (≥ 5 samples); a known pair's relative errors appended to *pooled. Its
// mean is tested with the samples' lag-1 autocorrelation (its own, at least the pooled one): a
// Student-t test on the effective sample size.
DistanceDiagnosis DiagnosePair(const DiagnoseContext& ctx, const RigidPair& ps, const PairSeries& s,
                               double pooled_rho, std::vector<ScaleSample>* pooled) {
  const std::vector<std::string>& names = ctx.lm.marker_names();
  const DiagnoseOptions& opt = ctx.opt;
  DistanceDiagnosis dd;
  dd.pair = names[ps.a] + "-" + names[ps.b];
  dd.a = ps.a;
  dd.b = ps.b;
  dd.expected_m = ps.expected;
  const long n = static_cast<long>(s.dist.size());
  dd.samples = n;
  if (n < 5) return dd;
  double mean = 0.0;
  const std::vector<double> deviations = Deviations(s, &mean);
  Eigen::Vector3d mmid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& m : s.mids) mmid += m;
  mmid /= static_cast<double>(n);
  double var = 0.0;
  for (double x : deviations) var += x * x;
  dd.mean_m = mean;
  dd.sd_m = std::sqrt(var / (n - 1));
  Lag1 own;
  own.Add(s.frames, deviations);
  dd.effective_samples = n / Inflation(PairRho(own, pooled_rho));
  if (std::isfinite(ps.expected)) {
    dd.bias_m = mean - ps.expected;
    // In the image: a bias the corner detection of one tag can carry is no calibration error.
    const double bias_px = std::abs(dd.bias_m) * PixelsPerMetre(ctx, ps, s);
    const bool practical = std::abs(dd.bias_m) / ps.expected > opt.scale_floor &&
                           std::abs(dd.bias_m) > opt.distance_floor_m &&
                           !(bias_px <= opt.distance_floor_px);
    const double t = std::abs(dd.bias_m) / (dd.sd_m / std::sqrt(dd.effective_samples));
    if (practical &&
        t > StudentTUpperQuantile(ctx.th.alpha, std::max(1.0, dd.effective_samples - 1.0))) {
      dd.systematic = true;
      dd.kind = ErrorKind::kScale;
      dd.reasons.push_back(Fmt("mean %.2f mm differs from the known %.2f mm (%.2f px in the image)",
                               1e3 * mean, 1e3 * ps.expected, bias_px));
    }
    for (long i = 0; i < n; ++i) {
      pooled->push_back({s.frames[i], (s.dist[i] - ps.expected) / ps.expected, s.mids[i]});
    }
  }
  SlopeTest(ctx, ps, s, mean, mmid, pooled_rho, &dd);
  return dd;
}

// The lag-1 autocorrelation of the known distances' errors about each pair's mean, over all
// pairs together (NaN with fewer than Lag1::kMinLag1Pairs neighbouring frames): a bias of one
// pair shifts its mean, not this.
double PooledKnownRho(const std::vector<RigidPair>& pairs, const std::vector<PairSeries>& series) {
  Lag1 all;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    if (!std::isfinite(pairs[k].expected) || series[k].dist.size() < 2) continue;
    double mean = 0.0;
    all.Add(series[k].frames, Deviations(series[k], &mean));
  }
  return all.Rho();
}

// Pooled relative error regressed on the midpoint with a frame-cluster sandwich: slope into
// d->scale_slope; returns whether it is systematic, with its effect and χ².
bool PooledSlope(const DiagnoseContext& ctx, const std::vector<ScaleSample>& pooled, double mean,
                 double inflation, Diagnosis* d, double* effect, double* chi2) {
  Eigen::Vector3d mmid = Eigen::Vector3d::Zero();
  for (const ScaleSample& s : pooled) mmid += s.mid;
  mmid /= static_cast<double>(pooled.size());
  Eigen::Matrix3d mtm = Eigen::Matrix3d::Zero();
  Eigen::Vector3d mte = Eigen::Vector3d::Zero();
  for (const ScaleSample& s : pooled) {
    mtm += (s.mid - mmid) * (s.mid - mmid).transpose();
    mte += (s.mid - mmid) * (s.e - mean);
  }
  if (!(std::abs(mtm.determinant()) > 1e-18)) return false;
  const Eigen::Matrix3d inv = mtm.inverse();
  d->scale_slope = inv * mte;
  Eigen::Matrix3d meat = Eigen::Matrix3d::Zero();
  Eigen::Vector3d score = Eigen::Vector3d::Zero();
  std::vector<std::size_t> order(pooled.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return pooled[a].frame < pooled[b].frame; });
  int last = -1;
  for (std::size_t i : order) {
    const ScaleSample& s = pooled[i];
    if (s.frame != last) {
      meat += score * score.transpose();
      score.setZero();
      last = s.frame;
    }
    score += (s.mid - mmid) * (s.e - mean - d->scale_slope.dot(s.mid - mmid));
  }
  meat += score * score.transpose();
  const Eigen::Matrix3d vs = inflation * (inv * meat * inv);
  *chi2 = d->scale_slope.dot(vs.ldlt().solve(d->scale_slope));
  *effect = std::sqrt(d->scale_slope.dot(mtm * d->scale_slope) / pooled.size());
  return *chi2 > ctx.th.q3 && *effect > ctx.opt.position_scale_floor;
}

// Pooled relative bias with frame clusters, their variance inflated by the lag-1
// autocorrelation of the frames' mean errors (neighbouring frames are not independent either),
// a Student-t test on the effective number of frames; pooled position dependence.
void PooledScale(const DiagnoseContext& ctx, const std::vector<ScaleSample>& pooled, Diagnosis* d) {
  double e_sum = 0.0;
  const long e_n = static_cast<long>(pooled.size());
  std::map<int, std::pair<double, long>> frame_e;  // frame → (Σ e, n)
  for (const ScaleSample& s : pooled) {
    e_sum += s.e;
    auto& fe = frame_e[s.frame];
    fe.first += s.e;
    ++fe.second;
  }
  if (!(frame_e.size() >= 2 && e_n > 0)) return;
  const double mean = e_sum / e_n;
  double v = 0.0;
  for (const auto& [f, se] : frame_e) {
    const double r = se.first - se.second * mean;
    v += r * r;
  }
  std::vector<int> frames;
  std::vector<double> frame_means;
  for (const auto& [f, se] : frame_e) {
    frames.push_back(f);
    frame_means.push_back(se.first / se.second - mean);
  }
  Lag1 lag;
  lag.Add(frames, frame_means);
  const double inflation = Inflation(lag.Rho());
  const double gcount = static_cast<double>(frame_e.size());
  v = v / (static_cast<double>(e_n) * e_n) * gcount / (gcount - 1.0) * inflation;
  d->scale_bias = mean;
  d->scale_bias_se = std::sqrt(v);
  double effect = 0.0, chi2 = 0.0;
  const bool slope_systematic = PooledSlope(ctx, pooled, mean, inflation, d, &effect, &chi2);
  const double t = std::abs(mean) / d->scale_bias_se;
  const double critical =
      StudentTUpperQuantile(ctx.th.alpha, std::max(1.0, gcount / inflation - 1.0));
  if (t > critical && std::abs(mean) > ctx.opt.scale_floor) {
    d->kinds.push_back(ErrorKind::kScale);
    d->findings.push_back(Fmt("scale: known distances are %+.2f %% off (± %.2f %%)", 100.0 * mean,
                              100.0 * d->scale_bias_se));
  }
  if (slope_systematic) {
    if (std::find(d->kinds.begin(), d->kinds.end(), ErrorKind::kScale) == d->kinds.end())
      d->kinds.push_back(ErrorKind::kScale);
    d->findings.push_back(
        Fmt("scale: known distances vary with the position in the volume "
            "(±%.2f %% over ±1 sd, χ²₃ = %.0f)",
            100.0 * effect, chi2));
  }
}

// Soft tissue: a pair of unknown length (tags of one segment) whose distance varies with the
// position while every camera and every landmark's residuals are random (the cameras agree on
// where the tags are) and the known distances (every tag's own edges) show no scale error and
// vary at most a third as much (relative slope): the markers move against each other on the
// skin, not the measurement. The pair is then reported as kSoftTissue, not systematic.
void ReclassifySoftTissue(const std::vector<ScaleSample>& pooled, Diagnosis* d) {
  if (pooled.empty() ||
      std::find(d->kinds.begin(), d->kinds.end(), ErrorKind::kScale) != d->kinds.end()) {
    return;
  }
  for (const CameraDiagnosis& c : d->cameras) {
    if (c.systematic) return;
  }
  for (const LandmarkDiagnosis& l : d->landmarks) {
    if (l.systematic) return;
  }
  for (const DistanceDiagnosis& dd : d->distances) {
    if (std::isfinite(dd.expected_m) && dd.systematic) return;  // a known length is off
  }
  const double known_slope = d->scale_slope.norm();
  int moved = 0;
  double largest = 0.0;
  for (DistanceDiagnosis& dd : d->distances) {
    if (!dd.systematic || dd.kind != ErrorKind::kScale || std::isfinite(dd.expected_m)) continue;
    const double relative_slope = dd.slope.norm() / dd.mean_m;
    if (!(relative_slope > 3.0 * known_slope)) continue;
    dd.systematic = false;
    dd.kind = ErrorKind::kSoftTissue;
    dd.reasons.push_back(
        "while every tag keeps its size: markers moving on the skin (soft-tissue artefact), not "
        "a camera or scale error");
    ++moved;
    largest = std::max(largest, dd.sd_m);
  }
  if (moved > 0) {
    d->findings.push_back("soft tissue: " + std::to_string(moved) +
                          " distance(s) between tags of one segment change with the motion" +
                          Fmt(" (sd up to %.1f mm)", 1e3 * largest) +
                          " while every tag keeps its size — markers moving on the skin, not a "
                          "measurement error");
  }
}

}  // namespace

void DiagnoseDistances(const DiagnoseContext& ctx, Diagnosis* d) {
  std::vector<ScaleSample> pooled;
  std::vector<PairSeries> series;
  series.reserve(ctx.pairs.size());
  for (const RigidPair& ps : ctx.pairs) series.push_back(SeriesOf(ctx.lm, ps));
  const double pooled_rho = PooledKnownRho(ctx.pairs, series);
  for (std::size_t k = 0; k < ctx.pairs.size(); ++k) {
    d->distances.push_back(DiagnosePair(ctx, ctx.pairs[k], series[k], pooled_rho, &pooled));
  }
  PooledScale(ctx, pooled, d);
  ReclassifySoftTissue(pooled, d);
}

}  // namespace kt::reconstruct::internal
